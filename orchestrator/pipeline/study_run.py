"""Running a study (:mod:`orchestrator.pipeline.studies`) on dask.distributed: ``vofdem study``.

Execution: one dask task per member, each a ``vofdem run`` child process (a LIGGGHTS error exits its
process; the worker survives). A worker runs one member at a time with ``workers.cores`` cores; the
members' OpenFOAM and LIGGGHTS ranks are capped at that share. Clusters: a ``LocalCluster`` (default),
an existing scheduler, or ``dask_jobqueue.SLURMCluster`` (settings from ``[slurm]`` over
``~/.config/dask/jobqueue.yaml``): :mod:`orchestrator.pipeline.cluster`. Each member records where it ran
(``members/<id>.json``: host, worker, ``SLURM_JOB_ID``, seconds, exit status, log tail on failure).
"""

from __future__ import annotations

import json
import os
import socket
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from orchestrator.case.config import Case
from orchestrator.pipeline.cluster import SLURM_LOGS, Cluster, cluster_client
from orchestrator.pipeline.studies import MEMBER_CASES, MEMBERS, Member, Study, StudyError, load_study, members_of
from orchestrator.pipeline.study_tables import write_tables
from orchestrator.runtime.environment import SolverError, run_logged
from orchestrator.runtime.runfolder import RunLayout, _write_json, compare

# ---------------------------------------------------------------------------------------------
# one member: a `vofdem run` child process inside a dask task


def member_record(root: Path) -> Path:
    """Where the member with run folder ``root`` records its run (beside the run folder, which holds
    nothing but its run: ``vofdem run`` refuses a folder with other files)."""
    return root.with_name(root.name + ".json")


def member_log(root: Path) -> Path:
    """The member's ``vofdem run`` output, beside its run folder."""
    return root.with_name(root.name + ".log")


def member_complete(root: Path, case: Case) -> bool:
    """Whether the run folder holds the finished run (report included) of exactly this case."""
    layout = RunLayout(root)
    return layout.started and layout.done(RunLayout.REPORT) and compare(root, case) == ([], None)


def run_member(root: str, case_file: str, coefficients: str, force: bool) -> dict[str, Any]:
    """The dask task: ``vofdem run`` of one member into ``root``; returns (and writes) its record.

    The child dies with its worker (a cancelled study leaves no run writing into a member folder) and
    gets the solver environment (one thread per rank: a member uses its worker's cores, no more).
    """
    folder = Path(root)
    command = [sys.executable, "-m", "orchestrator", "run", case_file, "--out", root, "--coefficients", coefficients,
               *(["--force"] if force else [])]
    start = time.time()
    try:
        run_logged(command, folder.parent, member_log(folder), fail_patterns=())
        error = ""
    except SolverError as exc:
        error = str(exc)
    try:
        from distributed import get_worker

        worker = get_worker().address
    except ValueError:
        worker = ""
    record = {"ok": not error, "seconds": round(time.time() - start, 3), "host": socket.gethostname(),
              "worker": worker, "slurm_job_id": os.environ.get("SLURM_JOB_ID", ""),
              "finished": time.strftime("%Y-%m-%dT%H:%M:%S"), "error": error}
    _write_json(member_record(folder), record)
    return record


def current_step(root: Path) -> str:
    """The step a running member is computing (its ``*.partial`` folder), '' before the first."""
    partial = sorted(p for depth in ("*", "*/*", "*/*/*") for p in root.glob(depth + ".partial"))
    return str(partial[-1].relative_to(root)).removesuffix(".partial") if partial else ""


# ---------------------------------------------------------------------------------------------
# clusters


def study_cluster(study: Study, workers: int | None, scheduler: str | None, slurm: bool) -> Cluster:
    """The study's cluster: ``workers`` (default ``workers.count``, else cores // ``workers.cores``) workers of
    ``workers.cores`` cores, Slurm jobs with the study's ``[slurm]`` settings."""
    count = workers or study.workers.count or max(1, (os.cpu_count() or 1) // study.workers.cores)
    return Cluster(count, study.workers.cores, scheduler, study.slurm.model_dump() if slurm else None)


# ---------------------------------------------------------------------------------------------
# running a study


@dataclass
class StudyRun:
    """Outcome of :func:`run_study`."""

    root: Path
    members: list[Member]
    records: dict[str, dict[str, Any]]
    skipped: list[str]
    seconds: float

    @property
    def failed(self) -> list[str]:
        return [m for m, r in self.records.items() if not r.get("ok")]


def prepare(study: Study, members: Sequence[Member], out: Path) -> None:
    """Write the study's files: study.json, members.json and the members' case files."""
    (out / MEMBER_CASES).mkdir(parents=True, exist_ok=True)
    (out / MEMBERS).mkdir(exist_ok=True)
    _write_json(out / "study.json", study.model_dump(mode="json"))
    index = []
    for m in members:
        case_file = out / MEMBER_CASES / f"{m.id}.toml"
        tmp = case_file.with_suffix(".toml.tmp")
        tmp.write_text(m.case.to_toml())
        tmp.replace(case_file)
        index.append({"id": m.id, "point": m.point, "values": m.values, "replica": m.replica, "seed": m.seed,
                      "coefficients": m.coefficients})
    _write_json(out / "members.json", index)


def run_study(study_file: Path, out: Path, workers: int | None = None, scheduler: str | None = None,
              slurm: bool = False, force: bool = False, console: Any = None) -> StudyRun:
    """``vofdem study``: validate, run the members that are not complete, collect the tables."""
    from rich.console import Console

    console = console or Console()
    study = load_study(study_file)
    members = members_of(study, study_file)
    out = Path(out).resolve()
    cluster = study_cluster(study, workers, scheduler, slurm)
    if not force:
        _check_member_folders(out, members)
    start = time.time()
    todo = [m for m in members if force or not member_complete(out / MEMBERS / m.id, m.case)]
    skipped = [m.id for m in members if m not in todo]
    records: dict[str, dict[str, Any]] = {}
    if todo:
        with cluster_client(cluster, out / SLURM_LOGS) as client:
            prepare(study, members, out)
            records = _execute(client, out, todo, force, console)
    else:
        prepare(study, members, out)
    for m in members:
        path = member_record(out / MEMBERS / m.id)
        if m.id not in records and path.exists():
            records[m.id] = json.loads(path.read_text())
    write_tables(out, members, study)
    return StudyRun(out, members, records, skipped, time.time() - start)


def _check_member_folders(out: Path, members: Sequence[Member]) -> None:
    """Refuse member folders made from another case (other than by added stages), before anything runs."""
    problems = []
    for m in members:
        root = out / MEMBERS / m.id
        if RunLayout(root).started:
            changed = compare(root, m.case)[0]
            if changed:
                problems.append(f"member {m.id} {m.values}: {root} was made from another case; changed: "
                                + "; ".join(changed))
    if problems:
        raise StudyError("\n".join(problems) + "\nuse another --out folder, or --force to recompute every member")


def _execute(client: Any, out: Path, todo: list[Member], force: bool, console: Any) -> dict[str, dict[str, Any]]:
    """Submit one task per member and show progress until all have ended; a failure stops no other member."""
    from distributed import wait
    from rich.live import Live

    futures = {
        client.submit(run_member, str(out / MEMBERS / m.id), str(out / MEMBER_CASES / f"{m.id}.toml"),
                      m.coefficients, force, key=f"member-{m.id}", pure=False): m for m in todo
    }
    records: dict[str, dict[str, Any]] = {}
    pending = set(futures)
    with Live(_progress(client, out, todo, records), console=console, refresh_per_second=1) as live:
        while pending:
            try:
                done, pending = wait(list(pending), timeout=1.0, return_when="FIRST_COMPLETED")
            except TimeoutError:
                done = set()
            for future in done:
                member = futures[future]
                try:
                    records[member.id] = future.result()
                except Exception as exc:  # noqa: BLE001 - a lost worker is one member's failure
                    records[member.id] = {"ok": False, "error": f"dask task failed: {exc!r}"}
                state = "done" if records[member.id]["ok"] else "[red]FAILED[/]"
                live.console.print(f"member {member.id} {member.values or ''}: {state}", highlight=False)
            live.update(_progress(client, out, todo, records))
    console.print()
    return records


def _progress(client: Any, out: Path, todo: list[Member], records: dict[str, dict[str, Any]]) -> Any:
    from rich.console import Group
    from rich.table import Table

    try:
        busy = {key for keys in client.processing().values() for key in keys}
    except Exception:  # noqa: BLE001 - the display must not end the study
        busy = set()
    failed = sum(1 for r in records.values() if not r.get("ok"))
    running = [m for m in todo if m.id not in records and f"member-{m.id}" in busy]
    counts = (f"members: {len(records) - failed} done, {len(running)} running, {failed} failed, "
              f"{len(todo) - len(records) - len(running)} waiting")
    table = Table("running member", "values", "step")
    for m in running:
        table.add_row(m.id, json.dumps(m.values), current_step(out / MEMBERS / m.id) or "starting")
    return Group(counts, table) if running else Group(counts)
