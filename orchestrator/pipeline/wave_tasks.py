"""A storm's wave runs as dask tasks (``vofdem run --workers N``, ``--scheduler``, ``--slurm``).

The run stays where it was started: its DEM steps, porosity rebuilds and run folder are the run's own. Only each
planned stage's wave run (case writing, OpenFOAM, the kinematics export) is a task on the cluster: it writes into
the run-folder step's partial folder, which the workers must see at the same path (as a study's members do), and
returns the step's figures with the host and worker it ran on (and its Slurm job). A run-ahead that a rebuild
makes stale is stopped as a local one is: the run leaves :data:`CANCEL_MARK` in its folder and the task stops its
solver. The adaptive stages of a regular wave, decided as the run goes, run their wave runs on the run's cores.
"""

from __future__ import annotations

import os
import socket
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from orchestrator.case.config import Case
from orchestrator.case.storm import plan
from orchestrator.coupling.porosity import PorosityField
from orchestrator.pipeline.cluster import Cluster
from orchestrator.pipeline.steps import wave_step

CANCEL_MARK = "cancel"
"""The file a run leaves in a remote wave run's folder to stop it."""
POLL_SECONDS = 0.5
"""How often a remote wave run looks for its cancel mark, and the run for the task's end."""


@dataclass(frozen=True)
class WaveTasks:
    """Where a run's storm wave runs go: ``client``, a dask Client on ``cluster``."""

    client: Any
    cluster: Cluster

    def at_once(self, cores: int, ranks: int) -> int:
        """Wave runs of ``ranks`` ranks that may run at once: one per worker, and on a local cluster no more than
        the run's ``cores`` hold (its workers share them with the run's DEM)."""
        return min(self.cluster.workers, cores // ranks) if self.cluster.local else self.cluster.workers

    def held(self, ranks: int) -> int:
        """The run's own cores a wave run of ``ranks`` ranks holds while it runs: on a local cluster its ranks."""
        return ranks if self.cluster.local else 0


def storm_cluster(case: Case, workers: int | None, scheduler: str | None, slurm: bool) -> Cluster | None:
    """The cluster ``vofdem run --workers/--scheduler/--slurm`` asks for, or None (the run's own cores): by default
    as many workers as a case stage has sea realisations (all of a fixed stage's can run at once), each of the
    cores of the case's widest wave run."""
    if workers is None and scheduler is None and not slurm:
        return None
    stages = () if case.stages_decided_as_run_goes else plan(case)
    count = workers or max((s.realisations for s in stages), default=1)
    ranks = max((case.wave_ranks(s.number) for s in stages), default=case.resources.openfoam_ranks)
    return Cluster(count, ranks, scheduler, {} if slurm else None)


def wave_task(case_json: str, porosity_file: str, folder: str, ranks: int, label: str) -> dict[str, Any]:
    """On a dask worker: the wave step (:func:`orchestrator.pipeline.steps.wave_step`) of the case ``case_json``
    over the porosity in ``porosity_file``, into ``folder``, on ``ranks`` MPI ranks; stopped (raising
    :class:`~orchestrator.runtime.environment.Cancelled`) when :data:`CANCEL_MARK` appears in ``folder``."""
    from distributed import get_worker

    where, cancel, ended = Path(folder), threading.Event(), threading.Event()

    def watch() -> None:
        while not ended.wait(POLL_SECONDS):
            if (where / CANCEL_MARK).exists():
                cancel.set()
                return

    watcher = threading.Thread(target=watch, name="vofdem-wave-cancel", daemon=True)
    watcher.start()
    try:
        figures = wave_step(Case.model_validate_json(case_json), PorosityField.load(Path(porosity_file)).porosity,
                            where, ranks, show_progress=False, label=label, cancel=cancel)
    finally:
        ended.set()
        watcher.join()
    job = os.environ.get("SLURM_JOB_ID")
    return {**figures, "host": socket.gethostname(), "worker": get_worker().address,
            **({"slurm_job_id": job} if job else {})}


def remote_wave_step(client: Any, case: Case, porosity_file: Path, folder: Path, ranks: int, label: str,
                     cancel: threading.Event | None = None) -> dict[str, Any]:
    """The wave step into ``folder`` as a task on ``client``'s cluster (:func:`wave_task`), waited for; ``cancel``
    set stops it (raising :class:`~orchestrator.runtime.environment.Cancelled`)."""
    from distributed import wait

    future = client.submit(wave_task, case.model_dump_json(), str(Path(porosity_file).resolve()),
                           str(Path(folder).resolve()), ranks, label, pure=False)
    marked = False
    while True:
        if not marked and cancel is not None and cancel.is_set():
            # the task stops its solver and ends (Cancelled): waited for, so nothing writes into the folder after
            (Path(folder) / CANCEL_MARK).touch()
            marked = True
        try:
            wait(future, timeout=POLL_SECONDS)
        except TimeoutError:
            continue
        return future.result()
