"""The dask clusters that run a study's members (:mod:`orchestrator.pipeline.study_run`) and a storm's wave runs
(:mod:`orchestrator.pipeline.storms`): a ``LocalCluster`` (default), an existing scheduler, or
``dask_jobqueue.SLURMCluster`` (its settings over ``~/.config/dask/jobqueue.yaml``).
"""

from __future__ import annotations

import shutil
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from orchestrator.case.config import CaseError

QUIET_WORKERS = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "500ms",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.admin.system-monitor.gil.enabled": False,
    "distributed.worker.memory.monitor-interval": "5s",
}
"""Dask settings for workers whose tasks only wait on a solver process. Dask's defaults sample each
worker's threads every 10 ms (the profiler) and wake its event loop every 20 ms (the tick watchdog):
measured here, two idle workers of a LocalCluster took 4.0 CPU-seconds in 20 s with the defaults (a
fifth of a core, taken from the members' solvers), 0.39 s with these."""


SLURM_LOGS = "slurm-logs"
"""The folder (in a study's folder, or a run folder) where Slurm jobs write their logs."""


class ClusterError(CaseError):
    """A cluster that cannot be used; the message names the option."""


@dataclass(frozen=True)
class Cluster:
    """Where dask tasks run: ``workers`` workers of ``cores`` cores each (one task at a time per worker) on a
    LocalCluster, on the running scheduler at ``scheduler``, or as Slurm jobs (``slurm``: SLURMCluster
    settings, those left out from dask's ``jobqueue.slurm`` configuration)."""

    workers: int
    cores: int = 1
    scheduler: str | None = None
    slurm: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        if self.workers < 1 or self.cores < 1:
            raise ClusterError(f"workers = {self.workers} and cores = {self.cores} must each be at least 1")
        if self.scheduler and self.slurm is not None:
            raise ClusterError("--scheduler and --slurm exclude each other")
        if self.slurm is not None and shutil.which("sbatch") is None:
            raise ClusterError("--slurm: no sbatch on PATH (install Slurm's client tools or run without --slurm)")

    @property
    def local(self) -> bool:
        """Whether the workers are processes of this machine, sharing its cores with the run."""
        return self.scheduler is None and self.slurm is None


def quiet_worker_env() -> dict[str, str]:
    """:data:`QUIET_WORKERS` as the ``DASK_*`` environment variables a worker started elsewhere reads."""
    return {"DASK_" + key.upper().replace(".", "__").replace("-", "_"): str(value)
            for key, value in QUIET_WORKERS.items()}


@contextmanager
def cluster_client(cluster: Cluster, logs: Path, fork: bool = True) -> Iterator[Any]:
    """A dask Client on ``cluster``, closed (with the cluster it started) on leaving; refuses what cannot start.
    Slurm jobs write their logs into ``logs``. ``fork``: a LocalCluster's workers are forked copies of this
    process (below), which inherit its open files; ``False`` starts fresh interpreters instead."""
    import dask
    from distributed import Client, LocalCluster

    if cluster.scheduler:
        try:
            client = Client(cluster.scheduler, timeout="5s")
        except (OSError, TimeoutError) as exc:
            raise ClusterError(f"--scheduler {cluster.scheduler}: cannot reach the dask scheduler ({exc})") from None
        with client:
            yield client
        return
    if cluster.slurm is not None:
        from dask_jobqueue import SLURMCluster

        options = {k: v for k, v in cluster.slurm.items() if v not in (None, [])}
        options.setdefault("memory", dask.config.get("jobqueue.slurm.memory") or "2GB")
        logs.mkdir(parents=True, exist_ok=True)
        # One task at a time per job (one dask thread) on `cores` reserved CPUs.
        quiet = [f"export {name}={value}" for name, value in quiet_worker_env().items()]
        jobs = SLURMCluster(cores=1, processes=1, job_cpu=cluster.cores, python=sys.executable,
                            log_directory=str(logs), job_script_prologue=quiet, **options)
        jobs.scale(jobs=cluster.workers)
        with jobs, Client(jobs) as client:
            yield client
        return
    # A worker only waits on solver processes, so a forked copy of this process serves as well as dask's
    # default spawned interpreter, which re-imports Python and the libraries: measured (loaded machine),
    # 1.5-1.9 s to start two spawned workers and 0.7-1.3 s to close them, against 0.3 and 0.1 s forked -- on
    # 15 s members that is the difference benchmarks/study_throughput.py sees.
    method = {"distributed.worker.multiprocessing-method": "fork"} if fork else {}
    with dask.config.set({**method, **QUIET_WORKERS}):
        workers = LocalCluster(n_workers=cluster.workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=40)
        with workers, Client(workers) as client:
            yield client
