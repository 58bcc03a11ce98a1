"""The steps a variant's chain is made of (:mod:`orchestrator.pipeline.stages`): the cores they share, the wave
run, the DEM run and the porosity rebuild of a stage, each written into the run-folder step's folder it is given.
"""

from __future__ import annotations

import os
import shutil
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console

from orchestrator.case.config import Case
from orchestrator.coupling.particles import ParticleState
from orchestrator.coupling.bodies import Bodies
from orchestrator.coupling.porosity import case_porosity
from orchestrator.dem.job import Join, MoundCheck, run_dem_stage
from orchestrator.flow.case_writing import write_wave_case
from orchestrator.flow.field_export import export_kinematics, record_continuity
from orchestrator.flow.wave_run import run_wave_case
from orchestrator.runtime.runfolder import RunFolder, RunLayout, Variant

console = Console()

SHARED_FROM: Variant = "constant"
"""The variant whose incipient mound and stage-1 wave run the other shares (``monte_carlo.shared_mound``)."""
CHECK_CASE = "case.json"
"""The variant's case, in an adaptive stage's DEM folder: what its DEM child rebuilds the porosity on."""
CONTINUITY_WARNING = 0.05
"""Largest jump between the wave record's last and first frames (of its largest speed) taken as steady."""


class CoreBudget:
    """The cores the steps of a run share (``resources.cores``): a solver step holds as many as it has
    ranks while it runs, so side-by-side chains never oversubscribe the machine and a step never runs
    on fewer ranks than the case asks (its result does not depend on what ran beside it)."""

    def __init__(self, cores: int) -> None:
        self._free = cores
        self._changed = threading.Condition()

    def step(self, ranks: int, work: Callable[[Path], dict[str, Any]],
             label: str | None = None) -> Callable[[Path], dict[str, Any]]:
        """``work`` as a run-folder step that first holds ``ranks`` cores; its figures add ``waited``. With a
        ``label``, a line when it starts and one when it ends (side-by-side chains, which have no bars)."""
        def held(folder: Path) -> dict[str, Any]:
            with self.hold(ranks) as waited:
                started = time.perf_counter()
                if label:
                    console.print(f"{label} on {ranks} core{'s' if ranks > 1 else ''} ...", highlight=False)
                figures = work(folder)
                if label:
                    console.print(f"{label} done in {time.perf_counter() - started:.0f} s", highlight=False)
                return {"waited": waited, **figures}
        return held

    @contextmanager
    def hold(self, ranks: int) -> Iterator[float]:
        """Hold ``ranks`` cores, waiting until they are free; gives the seconds it waited."""
        start = time.perf_counter()
        with self._changed:
            self._changed.wait_for(lambda: self._free >= ranks)
            self._free -= ranks
        try:
            yield round(time.perf_counter() - start, 3)
        finally:
            with self._changed:
                self._free += ranks
                self._changed.notify_all()


def variants_of(case: Case) -> tuple[Variant, ...]:
    """The paper's comparison when Monte Carlo is on: constant and random coefficients."""
    return ("constant", "random") if case.monte_carlo.enabled else ("constant",)


def variant_case(case: Case, variant: Variant) -> Case:
    monte_carlo = case.monte_carlo.model_copy(update={"enabled": variant == "random"})
    return case.model_copy(update={"monte_carlo": monte_carlo})


@dataclass(frozen=True)
class StageOutputs:
    """The folders of one completed stage of one variant."""

    variant: Variant
    stage: int
    waves: Path
    dem: Path
    porosity: Path


def porosity_from_particles(case: Case, particles: Path, folder: Path, kappa: float | None) -> dict[str, float]:
    """Rebuild the per-cell porosity (orchestrator.coupling.porosity) from a particle state into ``folder``."""
    field = case_porosity(case, ParticleState.load(particles), kappa, Bodies.beside(particles))
    field.save(folder / RunLayout.POROSITY)
    return {"mean_porosity": field.mean_porosity, "kappa": field.kappa}


def wave_step(case: Case, porosity: np.ndarray, folder: Path, ranks: int, show_progress: bool = True,
              label: str = "", cancel: threading.Event | None = None) -> dict[str, float | str]:
    """A stage's ``waves`` step into ``folder``: the OpenFOAM case over ``porosity``, its run on ``ranks`` and the
    kinematics record (RunLayout.KINEMATICS); warns (naming ``label``) when the record is not yet steady.

    Once the record is written, the probes' raw output (``openfoam/postProcessing``, text files of every probed
    time: 0.5-1 GB for an 80 s sea) is removed: the record holds what the run sampled. ``cancel``
    set stops the run (:func:`orchestrator.runtime.environment.run_logged`)."""
    info = write_wave_case(case, folder / "openfoam", porosity)
    run_wave_case(folder / "openfoam", ranks=ranks, progress=show_progress, cancel=cancel)
    kin = export_kinematics(folder / "openfoam", case, folder / RunLayout.KINEMATICS)
    shutil.rmtree(folder / "openfoam" / "postProcessing")
    if kin.drift > CONTINUITY_WARNING:
        span = "averaged wave periods" if case.waves.spectrum == "regular" else f"{case.waves.record_period:g} s sea"
        named = f" ({label})" if label else ""
        console.print(f"[yellow]warning{named}:[/] over the {span} the flow over the mound still changed by "
                      f"{kin.drift:.1%} of its largest speed (> {CONTINUITY_WARNING:.0%}; removed linearly from the "
                      "record): the waves are not yet steady, a longer stages.wave_duration helps")
    return {"theory": info.theory, "ranks": ranks, "frames": int(kin.t.size), "record_start": float(kin.t[0]),
            "record_drift": kin.drift, "record_continuity": record_continuity(kin.U, kin.alpha)}


def dem_step(case: Case, kinematics: Path, start: Path, stage: int, folder: Path, show_progress: bool = True,
             duration: float | None = None, check: MoundCheck | None = None,
             join: Join | None = None) -> dict[str, object]:
    """A stage's ``dem`` step into ``folder``: LIGGGHTS from the particles ``start`` under the record ``kinematics``
    (resuming from its last checkpoint), for the stage's length or ``duration``; ``join``: a storm's realisation
    taking over from the one before."""
    result = run_dem_stage(case, kinematics, start, folder, stage=stage, show_progress=show_progress,
                           duration=duration, check=check, resume=True, join=join)
    return {"particle_steps_per_second": result.particle_steps_per_second, "steps": result.steps,
            "waves": result.steps * case.dem_timestep / case.waves.mean_period, "resumed_at_step": result.resumed_at_step,
            "rebuild": result.rebuild, "checks": len(result.checks)}


def mound_check(case: Case, kappa: float, porosity: Path, start: Path, folder: Path) -> MoundCheck:
    """The adaptive stage's watch on the mound: against the porosity ``porosity`` the stage's waves ran
    over and the particles ``start`` it was rebuilt from, every ``stages.check_interval`` waves (in
    whole output intervals). The variant's case is written into ``folder`` for the DEM child."""
    stages = case.stages
    folder.mkdir(parents=True, exist_ok=True)
    (folder / CHECK_CASE).write_text(case.model_dump_json())
    every = max(1, round(stages.check_interval * case.waves.mean_period / stages.output_interval))
    return MoundCheck(case=str((folder / CHECK_CASE).resolve()), kappa=kappa, reference_porosity=str(porosity.resolve()),
                      reference_state=str(start.resolve()), every=every, porosity_tolerance=stages.porosity_tolerance,
                      profile_tolerance=stages.profile_tolerance)


def shared_step(run: RunFolder, source: str, folder: Path, name: str) -> dict[str, object]:
    """A step that is step ``source`` of the other variant: its file ``name`` hard-linked (no second copy
    on disk; copied where links are not possible), its figures, and where they come from."""
    try:
        os.link(run.path(source) / name, folder / name)
    except OSError:
        shutil.copyfile(run.path(source) / name, folder / name)
    figures = {k: v for k, v in run.record(source).items() if k not in ("seconds", "finished")}
    return {**figures, "shared_with": source}
