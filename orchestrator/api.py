"""The Python API of vofdem (what the ``vofdem`` commands do, for scripts and notebooks).

    from orchestrator import Case, Run

    case = Case.from_toml("cases/demo")
    run = Run.start(case, "runs/demo")           # make the run folder (or reopen it to resume)
    run.run(progress=False)                      # every step not yet complete, under the folder's lock
    run.metrics()                                # pandas DataFrame, one row per variant and stage
    run.particles("constant", 2).x               # the particles after stage 2 (stage 0: incipient mound)

Nothing here switches matplotlib's backend or starts a solver at import.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from orchestrator.case.config import Case
from orchestrator.runtime.runfolder import RunFolder, RunFolderError, RunLayout, Variant

if TYPE_CHECKING:
    import pandas as pd

    from orchestrator.coupling.particles import ParticleState
    from orchestrator.coupling.porosity import PorosityField
    from orchestrator.flow.kinematics import Kinematics
    from orchestrator.pipeline.cluster import Cluster
    from orchestrator.pipeline.steps import StageOutputs
    from orchestrator.post.report import RunResults

RUNS = Path("runs")
"""Run folders go to ``runs/<case name>`` by default (the name is a safe folder name: case.config.NAME_PATTERN)."""


class Run:
    """A run folder: run or resume its case, read its results. ``Run(root)`` reads an existing one."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.layout = RunLayout(self.root)
        self.deleted: list[str] = []
        """What :meth:`start` with ``force`` deleted of an older run in this folder."""

    @staticmethod
    def default_root(case: Case) -> Path:
        return RUNS / case.name

    @classmethod
    def start(cls, case: Case | str | Path, root: str | Path | None = None, force: bool = False) -> Run:
        """The run folder of ``case`` (a :class:`Case` or a case file/folder), made or reopened for resuming.

        A folder made from another case is refused naming the changes; ``force`` deletes it first (only a
        vofdem run folder, only while holding its lock; :attr:`deleted` says what went).
        """
        given = case if isinstance(case, Case) else Path(case)
        model = given if isinstance(given, Case) else Case.from_toml(given)
        with RunFolder.open(Path(root) if root is not None else cls.default_root(model), given, force=force) as folder:
            run = cls(folder.root)
            run.deleted = folder.deleted
        return run

    @classmethod
    def open(cls, root: str | Path) -> Run:
        """An existing run folder (refused unless its start-up is complete)."""
        run = cls(root)
        if not run.layout.started:
            raise RunFolderError(f"{run.root} is not a vofdem run folder (no {RunLayout.RESOLVED})")
        return run

    def run(self, variants: Sequence[Variant] | None = None, progress: bool = False,
            cluster: Cluster | None = None) -> list[StageOutputs]:
        """Compute every step not yet complete (each variant's stages, then the report); resumable. ``variants``:
        some of the case's (default: all); a random-coefficient one needs ``monte_carlo.enabled``. ``cluster``:
        the wave runs as tasks on a dask :class:`~orchestrator.pipeline.cluster.Cluster`, whose workers must see
        the run folder at the same path (``vofdem run --workers/--scheduler/--slurm``:
        :func:`orchestrator.pipeline.wave_tasks.storm_cluster`); by default the run's own cores."""
        from orchestrator.pipeline.stages import run_case

        if variants and "random" in variants:
            self.case.monte_carlo.variants("random")  # a ValueError naming monte_carlo.enabled where it is off
        _, outputs = run_case(self.root / RunLayout.CASE, self.root, tuple(variants) if variants else None,
                              show_progress=progress, cluster=cluster)
        return outputs

    # -- results ---------------------------------------------------------------------------------

    @property
    def results(self) -> RunResults:
        from orchestrator.post.report import RunResults

        return RunResults(self.root)

    @property
    def case(self) -> Case:
        return self.results.case

    @property
    def variants(self) -> list[str]:
        return self.layout.variants()

    def stages(self, variant: str) -> list[int]:
        """The complete stages of ``variant`` (1-based)."""
        return self.results.stages(variant)

    def particles(self, variant: str, stage: int = 0) -> ParticleState:
        """The particles at the end of ``stage`` (0: the incipient mound)."""
        return self.results.incipient(variant) if stage == 0 else self.results.final(variant, stage)

    def kinematics(self, variant: str, stage: int) -> Kinematics:
        return self.results.kinematics(variant, stage)

    def porosity(self, variant: str, stage: int = 0) -> PorosityField:
        return self.results.porosity(variant, stage)

    @property
    def journal(self) -> dict[str, dict[str, Any]]:
        """Every completed step's record (seconds, finish time, figures)."""
        path = self.root / RunLayout.JOURNAL
        return json.loads(path.read_text()) if path.is_file() else {}

    def metrics(self) -> pd.DataFrame:
        """One row per variant and stage (stage 0: incipient), cumulative from the incipient mound: the
        report's table when the report is complete, computed from the stages otherwise."""
        import pandas as pd

        from orchestrator.post.report import run_metrics

        saved = self.layout.report / "metrics.json"
        rows = (json.loads(saved.read_text())["rows"] if self.layout.done(RunLayout.REPORT)
                else run_metrics(self.results))
        return pd.DataFrame(rows)

    def report(self, force: bool = False) -> Path:
        """Metrics, pictures and ``report.html`` in ``report/``; ``force`` builds a new one beside the old
        and swaps them (a report killed midway never replaces a complete one)."""
        from orchestrator.pipeline.stages import write_report

        self._require_results()
        if self.layout.done(RunLayout.REPORT) and not force:
            raise RunFolderError(f"{self.layout.report} exists; pass --force (force=True) to replace it")
        with RunFolder.open(self.root, self.root / RunLayout.CASE) as folder:
            return write_report(folder, replace=force) / "report.html"

    def pictures(self, out: str | Path | None = None, kinds: Sequence[str] | None = None) -> list[tuple[str, Path]]:
        """Render pictures (all kinds by default) into ``out`` (default: ``plots/`` in the run folder)."""
        from orchestrator.post.report import PICTURE_KINDS, run_pictures

        unknown = sorted(set(kinds or ()) - set(PICTURE_KINDS))
        if unknown:
            raise RunFolderError(f"--what {', '.join(unknown)}: unknown picture kind; allowed: {', '.join(PICTURE_KINDS)}")
        self._require_results()
        return run_pictures(self.results, Path(out) if out is not None else self.root / RunLayout.PLOTS,
                            kinds if kinds is not None else PICTURE_KINDS)

    def _require_results(self) -> None:
        if not self.variants:
            raise RunFolderError(f"{self.root}: no completed mound in this run folder yet (run `vofdem run` first)")
