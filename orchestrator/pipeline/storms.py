"""A variant's planned run stages (:func:`orchestrator.case.storm.plan`): for each, a wave run over the mound as
it then stands, the DEM under its record, and the porosity rebuilt from the particles.

A regular stage is one run stage: its wave run's periodic record, repeated by the DEM for the whole stage. A
storm of distinct waves (an irregular sea) runs its sea realisations one after another, the DEM carrying on from
one to the next: each realisation's DEM continues the previous one's LIGGGHTS restart (contacts and their history
go on as in one unbroken run), and the two seas' flows are joined over JOIN_PERIODS mean wave periods
(:func:`orchestrator.coupling.forces.blend_records`) so that the stones feel no jump where one sea gives way to
the next.

Which mound a run stage's waves run over:

- ``stages.rebuild = "fixed"``: the mound as its case stage began (the porosity after the previous case stage),
  as the paper's stages; every realisation of a storm stage is then independent of the others.
- ``"adaptive"``: the mound as it stood after the last realisation whose change passed the tolerances: max |dn|
  of the rebuilt porosity above ``porosity_tolerance``, or max |dz| of the profile above ``profile_tolerance``
  D_n50, against the mound the records were computed on (checked at the end of every realisation).

Realisations over the same mound do not depend on each other, so while the chain runs one, the wave runs of the
following ones start over the current mound on the cores left free (:class:`WavesAhead`), or on a dask
cluster's free workers (``vofdem run --workers/--scheduler/--slurm``: :mod:`orchestrator.pipeline.wave_tasks`),
where a fixed stage's realisations all run at once and the storm costs its longest chain. An adaptive rebuild makes
those stale: a running one is stopped, a finished one moved to ``discarded/``, and the realisation is run again
over the rebuilt mound. Each wave step records the run stage whose porosity it ran over (``over``), its case stage,
realisation and phase seed; each porosity step its change against the reference and whether it became the new one
(``rebuild``). A resumed run therefore decides exactly as an unbroken one.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

from orchestrator.case.config import Case
from orchestrator.case.storm import RunStage, plan, run_stage_case
from orchestrator.coupling.particles import ParticleState
from orchestrator.coupling.porosity import PorosityField, case_porosity
from orchestrator.coupling.bodies import Bodies
from orchestrator.coupling.profile import mound_change, mound_dn50, profile_grid, state_profile
from orchestrator.dem.job import Join
from orchestrator.runtime.environment import Cancelled
from orchestrator.runtime.runfolder import RunFolder, RunLayout, Variant
from orchestrator.pipeline.steps import (
    SHARED_FROM, CoreBudget, StageOutputs, console, dem_step, shared_step, wave_step,
)
from orchestrator.pipeline.wave_tasks import WaveTasks, remote_wave_step

JOIN_PERIODS = 1.0
"""Mean wave periods over which a storm's realisation takes over from the one before."""

Label = Callable[[str], "str | None"]


def porosity_step(case: Case, particles: Path, folder: Path, kappa: float, reference: Path, reference_state: Path,
                  rebuilds: Callable[[dict[str, float]], bool]) -> dict[str, object]:
    """A run stage's ``porosity`` step into ``folder``: the porosity rebuilt from ``particles``, its change against
    the mound the stage's waves ran over (the porosity ``reference``, the profile of ``reference_state``:
    :func:`orchestrator.coupling.profile.mound_change`) and whether the next waves run over it (``rebuilds``)."""
    state, before, bodies = ParticleState.load(particles), ParticleState.load(reference_state), Bodies.beside(particles)
    field = case_porosity(case, state, kappa, bodies)
    field.save(folder / RunLayout.POROSITY)
    assert case.mound is not None
    trapezoid, x_grid = case.mound.trapezoid, profile_grid(case.mound)
    change = mound_change(PorosityField.load(reference).porosity, field.porosity,
                          state_profile(before, trapezoid, x_grid, bodies), state_profile(state, trapezoid, x_grid, bodies),
                          mound_dn50(before, bodies))
    return {"mean_porosity": field.mean_porosity, "kappa": field.kappa, "change": change, "rebuild": rebuilds(change)}


def rebuild_rule(case: Case, stage: RunStage) -> Callable[[dict[str, float]], bool]:
    """Whether the mound after ``stage`` is what the following waves run over (see the module docstring)."""
    stages = case.stages
    if stages.rebuild == "fixed" or stage.phase_seed is None:
        last = stage.realisation == stage.realisations
        return lambda change: last
    return lambda change: (change["porosity"] > stages.porosity_tolerance
                           or change["profile"] > stages.profile_tolerance)


class WavesAhead:
    """Wave runs of a chain's later run stages, started over the mound the chain's waves now run over while the
    chain goes on, each holding its cores in the run's :class:`CoreBudget`; at most ``limit`` at a time (the
    cores the chain's own next solver step does not need). With ``tasks`` every wave run of the chain, its own
    included, is a task on their cluster (:mod:`orchestrator.pipeline.wave_tasks`)."""

    def __init__(self, run: RunFolder, variant: Variant, case: Case, budget: CoreBudget, limit: int,
                 porosity_of: Callable[[int], Path], label: Label, tasks: WaveTasks | None = None) -> None:
        self.run, self.variant, self.case, self.budget, self.limit = run, variant, case, budget, limit
        self.porosity_of, self.label, self.tasks = porosity_of, label, tasks
        self.pool = ThreadPoolExecutor(max_workers=max(1, limit), thread_name_prefix=f"vofdem-{variant}-ahead")
        self.running: dict[int, tuple[Future[Path], threading.Event, int]] = {}

    def name(self, stage: RunStage) -> str:
        return self.run.layout.stage(self.variant, stage.number, "waves")

    def work(self, stage: RunStage, over: int, show_progress: bool,
             cancel: threading.Event | None = None) -> Callable[[Path], dict[str, object]]:
        seen, ranks = run_stage_case(self.case, stage), self.run.case.wave_ranks(stage.number)
        where = f"{self.variant} coefficients, stage {stage.number}"

        def compute(folder: Path) -> dict[str, object]:
            if self.tasks is None:
                porosity = PorosityField.load(self.porosity_of(over)).porosity
                figures = wave_step(seen, porosity, folder, ranks, show_progress, where, cancel)
            else:
                if show_progress:
                    console.print(f"{where}: wave run as a dask task ...", highlight=False)
                figures = remote_wave_step(self.tasks.client, seen, self.porosity_of(over), folder, ranks, where,
                                           cancel)
            return {**figures, "over": over, "case_stage": stage.case_stage, "realisation": stage.realisation,
                    "phase_seed": stage.phase_seed}

        held = ranks if self.tasks is None else self.tasks.held(ranks)
        return self.budget.step(held, compute, self.label(f"{where}: wave run"))

    def launch(self, stages: list[RunStage], over: int) -> None:
        """Start the wave runs of ``stages`` over run stage ``over``'s porosity, as far as the limit allows."""
        for stage in stages:
            if len(self.running) >= self.limit:
                return
            if stage.number in self.running or self.run.done(self.name(stage)):
                continue
            cancel = threading.Event()
            future = self.pool.submit(self.run.step, self.name(stage), self.work(stage, over, False, cancel))
            self.running[stage.number] = (future, cancel, over)

    def take(self, stage: RunStage, over: int, show_progress: bool) -> Path:
        """The wave step of ``stage`` over run stage ``over``'s porosity: run ahead, already complete, or run now."""
        if stage.number in self.running:
            future, cancel, assumed = self.running.pop(stage.number)
            if assumed == over:
                return future.result()
            cancel.set()
            _settle(future)
        name = self.name(stage)
        # A step without "over" is of a run folder from before storms: its waves ran over the previous stage's mound.
        ran_over = self.run.record(name).get("over", over) if self.run.done(name) else over
        if ran_over != over:
            self.run.discard(name, f"run over the porosity of stage {ran_over}; the mound was rebuilt after stage {over}")
        return self.run.step(name, self.work(stage, over, show_progress))

    def close(self) -> None:
        """Stop every wave run still going ahead and wait for it: their partial steps are redone when needed."""
        for future, cancel, _ in self.running.values():
            cancel.set()
            _settle(future)
        self.running.clear()
        self.pool.shutdown(wait=True)


def _settle(future: Future[Path]) -> None:
    """Wait for a wave run that is no longer wanted; its own failure does not matter any more."""
    try:
        future.result()
    except (Cancelled, Exception):  # noqa: BLE001 - the run is redone over the right mound, where errors count
        pass


def planned_stages(run: RunFolder, variant: Variant, case: Case, budget: CoreBudget, kappa: float, shared: bool,
                   show_progress: bool, label: Label, tasks: WaveTasks | None = None) -> Iterator[StageOutputs]:
    """Every planned run stage of ``variant`` (see the module docstring), yielding each as it completes.
    ``shared``: run stage 1's waves are the :data:`SHARED_FROM` variant's (``monte_carlo.shared_mound``);
    ``tasks``: the wave runs are tasks on a cluster."""
    layout, stages = run.layout, list(plan(case))
    adaptive = case.stages.rebuild == "adaptive"
    liggghts = case.resources.liggghts_ranks
    ranks = max(run.case.wave_ranks(s.number) for s in stages)

    def porosity_of(number: int) -> Path:
        return layout.porosity(variant, number)

    cores = case.resources.core_budget
    at_once = cores // ranks if tasks is None else tasks.at_once(cores, ranks)
    ahead = WavesAhead(run, variant, case, budget, max(0, at_once - 1), porosity_of, label, tasks)
    reference, reference_state = 0, layout.incipient(variant)
    particles, previous = reference_state, None
    try:
        for stage in stages:
            seen = run_stage_case(case, stage)
            where = f"{variant} coefficients, stage {stage.number}"
            if show_progress:
                console.rule(f"{where} of {len(stages)}" + (f" (sea {stage.realisation} of {stage.realisations})"
                                                             if stage.realisations > 1 else ""))
            if shared and stage.number == 1:
                waves = run.step(layout.stage(variant, 1, "waves"),
                                 lambda folder: {**shared_step(run, layout.stage(SHARED_FROM, 1, "waves"), folder,
                                                               RunLayout.KINEMATICS), "over": 0})
            else:
                # Those of the following realisations whose waves run over this same mound, if nothing is rebuilt.
                later = [s for s in stages[stage.number:]
                         if (adaptive and s.phase_seed is not None) or s.case_stage == stage.case_stage]
                ahead.launch(later, reference)
                waves = ahead.take(stage, reference, show_progress)
            join = None
            if previous is not None and previous.phase_seed is not None and stage.phase_seed is not None:
                ended = int(run.record(layout.stage(variant, previous.number, "dem"))["steps"]) * case.dem_timestep
                join = Join(layout.kinematics(variant, previous.number), ended, JOIN_PERIODS * seen.waves.mean_period)
            start = particles

            def dem_work(folder: Path, stage: RunStage = stage, seen: Case = seen, start: Path = start,
                         join: Join | None = join) -> dict[str, object]:
                figures = dem_step(seen, layout.kinematics(variant, stage.number), start, stage.number - 1, folder,
                                   show_progress, duration=stage.duration, join=join)
                return {**figures, **({"joined": stage.number - 1} if join is not None else {})}

            dem = run.step(layout.stage(variant, stage.number, "dem"),
                           budget.step(liggghts, dem_work, label(f"{where}: DEM")), resumable=True)
            particles = layout.final_state(variant, stage.number)
            rebuilds = rebuild_rule(case, stage)
            porosity_dir = run.step(layout.stage(variant, stage.number, "porosity"),
                                    lambda folder: porosity_step(case, particles, folder, kappa, porosity_of(reference),
                                                                 reference_state, rebuilds))
            if run.record(layout.stage(variant, stage.number, "porosity"))["rebuild"]:
                reference, reference_state = stage.number, particles
            previous = stage
            yield StageOutputs(variant, stage.number, waves, dem, porosity_dir)
    finally:
        ahead.close()
