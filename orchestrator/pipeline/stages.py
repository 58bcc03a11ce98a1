"""The staged pipeline (paper §4.2-4.3, extended to N stages and a per-cell porosity).

    mound -> mound-porosity -> for each stage k: waves -> dem -> porosity

Each arrow is one step of a :class:`~orchestrator.runtime.runfolder.RunFolder`, recorded when complete, so
running the same command again resumes after the last complete step. Stage k > 1 starts from the
particles (LIGGGHTS restart) of stage k - 1 and runs its waves over the porosity rebuilt from them.

A stage lasts ``stages.duration`` or ``stages.number_of_waves``. Under regular waves its DEM repeats the wave
record (one phase-averaged period), so a thousand regular waves cost one wave run per stage; an irregular sea
is a storm of distinct waves, one run stage per sea realisation (:mod:`orchestrator.pipeline.storms`). A DEM
step is resumable (a killed stage goes on from its last LIGGGHTS checkpoint). With ``stages.rebuild =
"adaptive"`` a regular wave's stages are not fixed: a stage's DEM ends, and the next wave run starts, when the
mound has changed more than a tolerance since its record was computed (its DEM step records why); a storm's
realisations then run over the mound as it stood after the last one whose change passed the tolerances.

The constant- and random-coefficient variants of a case are two chains in one run folder
(``constant/``, ``random/``), each with its own incipient mound: the contact properties of the
stones are assigned when the mound is built, and the mound settles under them. With
``monte_carlo.shared_mound`` the random variant takes the constant variant's mound instead, re-settled
under its own contacts (orchestrator.dem.mound.share_mound), with its porosity and stage-1 wave run (the
paper's one incipient mound for both): its steps then name the step they share (``shared_with``).
With ``resources.side_by_side`` the two chains run at once, their solver steps sharing the run's cores.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from contextlib import nullcontext
from pathlib import Path
from typing import Any

from orchestrator.case.config import Case, CaseError
from orchestrator.coupling.porosity import PorosityField
from orchestrator.dem.mound import build_mound, share_mound
from orchestrator.pipeline.steps import (
    SHARED_FROM, CoreBudget, StageOutputs, console, dem_step, mound_check, porosity_from_particles, shared_step,
    variant_case, variants_of, wave_step,
)
from orchestrator.pipeline.cluster import SLURM_LOGS, Cluster, cluster_client
from orchestrator.pipeline.storms import planned_stages
from orchestrator.pipeline.wave_tasks import WaveTasks
from orchestrator.post.report import report_run
from orchestrator.runtime.runfolder import RunFolder, RunLayout, Variant


def run_variant(run: RunFolder, variant: Variant, show_progress: bool = True,
                budget: CoreBudget | None = None, narrate: bool = False,
                tasks: WaveTasks | None = None) -> Iterator[StageOutputs]:
    """Run (or resume) every stage of one variant, yielding each stage as it completes.

    The incipient mound and its porosity, then the planned run stages (:func:`orchestrator.pipeline.storms.
    planned_stages`: ``stages.count`` stages of their given lengths, a storm's in one run stage per sea
    realisation), or for a regular wave with ``stages.rebuild = "adaptive"`` the storm (the stages' lengths
    summed) in as many stages as the mound's change asks for (:class:`~orchestrator.dem.job.MoundCheck`).
    ``narrate``: a line as each solver step starts and ends; ``tasks``: a storm's wave runs are tasks on a
    cluster (:mod:`orchestrator.pipeline.wave_tasks`).
    """
    case, layout = variant_case(run.case, variant), run.layout
    budget = budget or CoreBudget(case.resources.core_budget)

    # monte_carlo.shared_mound: the random variant takes the constant variant's incipient mound (under its
    # own contacts, orchestrator.dem.mound.share_mound), that mound's porosity and its stage-1 wave run.
    shared = variant == "random" and case.monte_carlo.shared_mound
    if shared and not (run.done(layout.mound(SHARED_FROM)) and run.done(layout.stage(SHARED_FROM, 1, "waves"))):
        raise CaseError(f"monte_carlo.shared_mound = true: the random variant starts from the {SHARED_FROM} "
                        f"variant's mound and stage-1 wave run; run the {SHARED_FROM} variant first")

    def mound_step(folder: Path) -> dict[str, Any]:
        if shared:
            final, report = share_mound(case, layout.incipient(SHARED_FROM), folder, show_progress=show_progress)
        else:
            final, report = build_mound(case, folder, show_progress=show_progress)
        return {"particles": str(final.relative_to(folder)), "crest_error": report.crest_error,
                "lost": report.lost, "within_design": report.within_design, "design_misses": report.design_misses(),
                **({"shared_with": layout.mound(SHARED_FROM)} if shared else {})}

    def label(step: str) -> str | None:
        return step if narrate else None

    run.step(layout.mound(variant), budget.step(case.resources.liggghts_ranks, mound_step,
                                                label(f"{variant} coefficients, mound")))
    misses = run.record(layout.mound(variant)).get("design_misses", [])
    if misses:
        console.print(f"[bold yellow]warning:[/] the {variant} incipient mound misses its design: "
                      + "; ".join(misses) + " (mound_report.json; `vofdem calibrate` fits the rolling resistance "
                      "and friction to an angle of repose)", highlight=False)
    particles = layout.incipient(variant)
    if shared:
        run.step(layout.mound_porosity(variant),
                 lambda folder: shared_step(run, layout.mound_porosity(SHARED_FROM), folder, RunLayout.POROSITY))
    else:
        run.step(layout.mound_porosity(variant),
                 lambda folder: porosity_from_particles(case, particles, folder, kappa=None))
    kappa = PorosityField.load(layout.porosity(variant, 0)).kappa
    if case.stages_decided_as_run_goes:
        yield from _adaptive_stages(run, variant, case, budget, kappa, shared, show_progress, label)
    else:
        yield from planned_stages(run, variant, case, budget, kappa, shared, show_progress, label, tasks)


def _adaptive_stages(run: RunFolder, variant: Variant, case: Case, budget: CoreBudget, kappa: float, shared: bool,
                     show_progress: bool, label: Callable[[str], str | None]) -> Iterator[StageOutputs]:
    """The adaptive stages of a regular wave: the storm (the stages' lengths summed) in as many stages as the
    mound's change asks for, each stage's DEM ending when the change exceeds a tolerance (its DEM step records
    which, when and by how much) or with the storm, and a new wave run starting over the rebuilt mound."""
    layout, liggghts = run.layout, case.resources.liggghts_ranks
    particles, porosity_file = layout.incipient(variant), layout.porosity(variant, 0)
    storm, elapsed = sum(case.stage_durations), 0.0
    shortest = case.stages.coupling_interval * case.dem_timestep
    stage = 0
    while storm - elapsed > shortest / 2:
        stage += 1
        porosity = PorosityField.load(porosity_file).porosity
        if show_progress:
            console.rule(f"{variant} coefficients, stage {stage}, storm wave {elapsed / case.waves.mean_period:.4g} "
                         f"of {storm / case.waves.mean_period:.4g}")
        where = f"{variant} coefficients, stage {stage}"
        if shared and stage == 1:
            waves = run.step(layout.stage(variant, stage, "waves"),
                             lambda folder: shared_step(run, layout.stage(SHARED_FROM, 1, "waves"), folder,
                                                        RunLayout.KINEMATICS))
        else:
            ranks = run.case.wave_ranks(stage)
            waves = run.step(layout.stage(variant, stage, "waves"),
                             budget.step(ranks, lambda folder: wave_step(case, porosity, folder, ranks, show_progress,
                                                                         where),
                                         label(f"{where}: wave run")))
        start, reference, remaining = particles, porosity_file, storm - elapsed

        def dem_work(folder: Path) -> dict[str, object]:
            return dem_step(case, layout.kinematics(variant, stage), start, stage - 1, folder, show_progress,
                            duration=remaining, check=mound_check(case, kappa, reference, start, folder))

        dem = run.step(layout.stage(variant, stage, "dem"), budget.step(liggghts, dem_work, label(f"{where}: DEM")),
                       resumable=True)
        elapsed += int(run.record(layout.stage(variant, stage, "dem"))["steps"]) * case.dem_timestep
        particles = layout.final_state(variant, stage)
        porosity_dir = run.step(layout.stage(variant, stage, "porosity"),
                                lambda folder: porosity_from_particles(case, particles, folder, kappa))
        porosity_file = layout.porosity(variant, stage)
        yield StageOutputs(variant, stage, waves, dem, porosity_dir)


def run_case(case_path: Path, out: Path, variants: tuple[Variant, ...] | None = None,
             force: bool = False, show_progress: bool = True,
             cluster: Cluster | None = None) -> tuple[RunFolder, list[StageOutputs]]:
    """``vofdem run``: every stage of every variant of the case, resumable in ``out``, under its lock; with a
    ``cluster``, the storms' wave runs as tasks on it."""
    with RunFolder.open(out, case_path, force=force) as run:
        if (why := run.case.unjudged_propagation) is not None:
            console.print(f"[yellow]warning:[/] what the flume loses of the wave before the mound is not judged: "
                          f"{why} (README, The resolution a case gets)", highlight=False)
        chains = variants or variants_of(run.case)
        # fork=False: a forked worker would hold the run folder's lock open and could outlive a killed run
        with cluster_client(cluster, run.root / SLURM_LOGS, fork=False) if cluster else nullcontext() as client:
            tasks = WaveTasks(client, cluster) if cluster else None
            if run.case.resources.side_by_side and len(chains) == 2:
                outputs = _side_by_side(run, chains, tasks)
            else:
                outputs = [stage for variant in chains for stage in run_variant(run, variant, show_progress,
                                                                                   tasks=tasks)]
        write_report(run)
    return run, outputs


def _side_by_side(run: RunFolder, chains: tuple[Variant, ...], tasks: WaveTasks | None) -> list[StageOutputs]:
    """``resources.side_by_side``: the variants' chains at once, one thread each (a thread only waits on
    its solver processes), their solver steps sharing the run's :class:`CoreBudget`: a step starts when
    its ranks are free. A chain that shares the other's steps (``monte_carlo.shared_mound``) starts when
    they are complete. A failing chain stops neither the other nor what it has computed: its error is
    raised once both have ended. No progress bars (two would interleave): a line as each solver step starts and ends.
    """
    shared = run.case.monte_carlo.shared_mound
    budget = CoreBudget(run.case.resources.core_budget)
    source_ended = threading.Event()
    results: dict[Variant, list[StageOutputs] | BaseException] = {}

    def chain(variant: Variant) -> None:
        try:
            if shared and variant != SHARED_FROM:
                needed = (run.layout.mound(SHARED_FROM), run.layout.stage(SHARED_FROM, 1, "waves"))
                while not all(run.done(name) for name in needed) and not source_ended.wait(1.0):
                    pass
            results[variant] = list(run_variant(run, variant, show_progress=False, budget=budget, narrate=True,
                                                tasks=tasks))
        except BaseException as exc:  # noqa: BLE001 - handed to the main thread
            results[variant] = exc
        finally:
            if variant == SHARED_FROM:
                source_ended.set()

    threads = [threading.Thread(target=chain, args=(v,), name=f"vofdem-{v}", daemon=True) for v in chains]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    for variant in chains:
        if isinstance(results[variant], BaseException):
            raise results[variant]
    return [stage for variant in chains for stage in results[variant]]


def write_report(run: RunFolder, replace: bool = False) -> Path:
    """The run's report step (``report/``); ``replace`` builds a new one beside the old and swaps them."""
    return run.step(RunLayout.REPORT, lambda folder: {"page": str(report_run(run.root, folder).relative_to(folder))},
                    replace=replace)
