"""The ``vofdem`` command line: a thin shell over the Python API (:mod:`orchestrator.api`).

A user's mistake (a bad case, a folder that cannot be used) ends with exit status 2 and the rule it broke;
a solver that fails, a full or read-only disk, with exit status 1 and the cause; anything unexpected with
its cause and the path of a log holding the traceback. No command shows a traceback.
"""

from __future__ import annotations

import errno
import functools
import json
import os
import shlex
import sys
import tempfile
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from orchestrator.api import Run
from orchestrator.case.config import Case, CaseError
from orchestrator.runtime.environment import SolverError
from orchestrator.runtime.runfolder import RunLayout, computing_seconds

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Staged VOF-DEM analysis of submerged rubble mounds (OpenFOAM + LIGGGHTS).")
# Piped output (logs, CI) gets a width that fits the summary table instead of rich's 80 columns.
console = Console(width=None if sys.stdout.isatty() else 120)
err = Console(stderr=True)
F = TypeVar("F", bound=Callable[..., Any])
DISK_ERRORS = {errno.ENOSPC: "the disk is full", errno.EDQUOT: "the disk quota is exceeded",
               errno.EROFS: "the file system is read-only", errno.EACCES: "permission denied",
               errno.EPERM: "permission denied", errno.ENAMETOOLONG: "the path is too long",
               errno.ENOTDIR: "a part of the path is a file, not a folder"}


def _fail(message: str, code: int = 2) -> None:
    err.print(f"[bold red]error:[/] {escape(message)}", highlight=False, soft_wrap=True)
    raise typer.Exit(code)


def _crash_log(exc: BaseException) -> Path | None:
    """Write the traceback of an unexpected error to a log file (user cache, else temp); its path."""
    text = "".join(traceback.format_exception(exc))
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "vofdem" / "logs"
    for folder in (cache, Path(tempfile.gettempdir())):
        try:
            folder.mkdir(parents=True, exist_ok=True)
            path = folder / f"vofdem-error-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}.log"
            path.write_text(f"$ {' '.join(sys.argv)}\n{text}")
            return path
        except OSError:
            continue
    return None


def guarded(command: F) -> F:
    """Turn every failure of ``command`` into a message and an exit status (see the module docstring)."""

    @functools.wraps(command)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return command(*args, **kwargs)
        except (typer.Exit, typer.Abort, SystemExit):
            raise
        except CaseError as exc:
            _fail(str(exc))
        except SolverError as exc:
            _fail(str(exc), 1)
        except KeyboardInterrupt:
            _fail("interrupted; run the same command again to resume", 130)
        except OSError as exc:
            if exc.errno in DISK_ERRORS:
                where = f" {exc.filename}" if exc.filename else ""
                _fail(f"cannot write{where}: {DISK_ERRORS[exc.errno]} ({exc.strerror}); nothing complete was lost, "
                      "run the same command again once it is fixed", 1)
            _fail_unexpected(exc)
        except Exception as exc:  # noqa: BLE001 -- reported with its cause and a log, never as a traceback
            _fail_unexpected(exc)

    return wrapper  # type: ignore[return-value]


def _fail_unexpected(exc: BaseException) -> None:
    log = _crash_log(exc)
    where = f"; the traceback is in {log}" if log else ""
    _fail(f"unexpected {type(exc).__name__}: {exc}{where}", 1)


@app.command()
@guarded
def doctor() -> None:
    """Check OpenFOAM, LIGGGHTS, MPI and off-screen rendering; print how to fix what is missing."""
    from orchestrator.doctor import run_checks

    checks = run_checks()
    table = Table("component", "status", "version / fix")
    for c in checks:
        table.add_row(c.name, "[green]ok[/]" if c.ok else "[red]missing[/]", c.version if c.ok else
                      f"{c.version}\nfix: {c.fix}")
    console.print(table)
    if not all(c.ok for c in checks):
        raise typer.Exit(1)


@app.command()
@guarded
def validate(case: Annotated[Path, typer.Argument(help="case.toml or its folder")]) -> None:
    """Check a case file and print its resolved parameters."""
    model = Case.from_toml(case)
    console.print_json(json.dumps(model.resolved()))
    console.print(f"[green]{case}: valid[/]")


@app.command()
@guarded
def verify(
    name: Annotated[str, typer.Argument(help="a verification's name; 'all': every one; 'list': their names (with "
                                             "--report: the page written again from its records, nothing run)")],
    workdir: Annotated[Path | None, typer.Option(help="folder for the verification's runs (with 'all': one "
                                                      "folder per verification in it; default runs/verify)")] = None,
    quick: Annotated[bool, typer.Option(help="with 'all': leave out the verifications that take hours")] = False,
    report: Annotated[Path | None, typer.Option(help="keep each result, stamped (machine, date, commit), beside "
                                                     "this Markdown page and write the page (docs/validation.md)")] = None,
) -> None:
    """Run validations against measured data or closed forms; the last line of each is `NAME: VALUE UNIT`."""
    from orchestrator.verify import ABOUT, registry
    from orchestrator.verify.records import run_verification, selected, validation_page

    checks = registry()
    if name == "list" or (name != "all" and name not in checks):
        if name != "list":
            err.print(f"unknown verification {name!r}; known: all, {', '.join(checks)}")
        for known in checks:
            console.print(f"{known}{'  (hours)' if ABOUT[known].slow else ''}", highlight=False)
        if name == "list" and report is not None:
            _write_page(report, validation_page(report))
        raise typer.Exit(0 if name == "list" else 2)
    names = selected(quick) if name == "all" else [name]
    root = workdir or Path("runs") / "verify"
    failed = []
    for check in names:
        folder = root / check if name == "all" or workdir is None else root
        if name == "all":
            console.rule(check)
        try:
            figure, record = run_verification(check, folder, report)
        except (SolverError, CaseError, ValueError, OSError) as exc:
            if name != "all":
                raise
            err.print(f"[bold red]{check} failed:[/] {escape(str(exc))}", highlight=False)
            failed.append(check)
            continue
        assert figure is not None
        if figure.details:
            console.print(figure.details, highlight=False)
        console.print(f"bound: {figure.bound} -> {'passed' if figure.passed else 'FAILED'} "
                      f"({record.wall_seconds:.0f} s)", highlight=False)
        print(figure.line)
        if not figure.passed:
            failed.append(check)
    if report is not None:
        _write_page(report, validation_page(report))
    if name == "all":
        console.print(f"{len(names) - len(failed)} of {len(names)} verifications passed"
                      + (f"; failed: {', '.join(failed)}" if failed else ""), highlight=False)
    if failed:
        raise typer.Exit(1)


def _write_page(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    console.print(f"written: {path}", highlight=False)


@app.command()
@guarded
def benchmark(
    names: Annotated[list[str] | None, typer.Argument(help="benchmarks/NAME.py to run (default: every one)")] = None,
    options: Annotated[str, typer.Option(help="options for a single benchmark, e.g. '--shared-mound'")] = "",
    report: Annotated[Path | None, typer.Option(help="keep each result, stamped (machine, date, commit), beside "
                                                     "this Markdown page and write the page (docs/benchmarks.md)")] = None,
    list_: Annotated[bool, typer.Option("--list", help="the benchmarks and what each measures (with --report: the "
                                                       "page written again from its records, nothing run)")] = False,
    workdir: Annotated[Path, typer.Option(help="folder for the benchmarks' logs")] = Path("runs") / "benchmarks",
) -> None:
    """Run the benchmarks of a source checkout (each prints its figure on its last line), one after another."""
    from orchestrator.verify.records import benchmark_page, benchmarks, run_benchmark

    try:
        found = benchmarks()
    except FileNotFoundError as exc:
        _fail(str(exc))
    if list_:
        for bench in found.values():
            console.print(f"{bench.name}: {bench.measures} (target {bench.target})", highlight=False)
        if report is not None:
            _write_page(report, benchmark_page(report, found))
        return
    unknown = sorted(set(names or ()) - set(found))
    if unknown:
        _fail(f"unknown benchmark(s) {', '.join(unknown)}; known: {', '.join(found)}")
    chosen, args = names or list(found), shlex.split(options)
    if args and len(chosen) != 1:
        _fail(f"--options {options!r} need exactly one benchmark named")
    failed = []
    for bench_name in chosen:
        console.rule(bench_name)
        record = run_benchmark(found[bench_name], args, workdir / f"{bench_name}.log", report,
                               on_line=lambda line: console.print(line.rstrip("\n"), highlight=False, markup=False))
        console.print(f"{record.figure} ({record.wall_seconds / 60:.1f} min)", highlight=False, markup=False)
        if not record.passed:
            failed.append(bench_name)
    if report is not None:
        _write_page(report, benchmark_page(report, found))
    if failed:
        _fail(f"benchmark(s) failed: {', '.join(failed)} (logs in {workdir})", 1)


@app.command()
@guarded
def run(
    case: Annotated[Path, typer.Argument(help="case folder or case.toml")],
    out: Annotated[Path | None, typer.Option(help="run folder (default runs/<case name>)")] = None,
    coefficients: Annotated[str, typer.Option(
        help="'case' (constant, plus random when monte_carlo.enabled), 'constant', 'random' or 'both'")] = "case",
    force: Annotated[bool, typer.Option(
        help="delete an existing run folder made from a different case (only a vofdem run folder)")] = False,
    workers: Annotated[int | None, typer.Option(
        min=1, help="run the wave runs as tasks on this many dask workers (default with --scheduler or "
        "--slurm: a case stage's sea realisations)")] = None,
    scheduler: Annotated[str | None, typer.Option(
        help="address of a running dask scheduler to run the wave runs on")] = None,
    slurm: Annotated[bool, typer.Option(
        help="run the wave runs on dask workers in Slurm jobs (dask_jobqueue.SLURMCluster)")] = False,
) -> None:
    """Run the staged VOF-DEM pipeline; running it again resumes after the last complete step."""
    from orchestrator.pipeline.wave_tasks import storm_cluster

    try:
        model = Case.from_toml(case)
        variants = model.monte_carlo.variants(coefficients)
        cluster = storm_cluster(model, workers, scheduler, slurm)
    except ValueError as exc:
        _fail(str(exc))
    started = Run.start(case, out, force=force)
    if started.deleted:
        err.print(f"--force: deleted the old run in {started.root}: {', '.join(started.deleted)}", highlight=False)
    started.run(variants, progress=True, cluster=cluster)
    _print_summary(started)


SUMMARY = {"waves_cumulative": "N", "mean_porosity": "porosity", "crest_settlement": "settle m",
           "damage_level": "S", "displaced_over_1_dn50": "> 1 Dn50", "mean_displacement_offshore": "off. m",
           "mean_displacement_onshore": "on. m", "onshore_to_offshore": "on/off"}
"""Columns: waves so far, mean mound porosity, crest settlement, damage level, stones displaced by more
than one D_n50, mean displacement of the offshore and onshore slopes' stones, and their ratio (the
paper: the onshore side moved more)."""


def _print_summary(result: Run) -> None:
    """The paper's observations per variant and stage, from the run's metrics, and its wall time."""
    table = Table("variant", "stage", *SUMMARY.values(), title=str(result.root))
    for row in result.metrics().to_dict("records"):
        table.add_row(row["variant"], row["stage"].removeprefix("stage "),
                      *("–" if row.get(key) is None or row[key] != row[key] else f"{row[key]:.4g}" for key in SUMMARY))
    console.print(table)
    seconds = sum(computing_seconds(r) for r in result.journal.values())
    console.print(f"computing time of all steps: {seconds / 60:.1f} min; "
                  f"report: {result.layout.report / 'report.html'}")


@app.command()
@guarded
def calibrate(
    case: Annotated[Path, typer.Argument(help="case folder or case.toml")],
    out: Annotated[Path | None, typer.Option(help="new case file (default CASE/calibrated.toml); never overwritten")] = None,
    angle: Annotated[float, typer.Option(help="target angle of repose, deg (quarry stone ~40)")] = 40.0,
    friction: Annotated[bool, typer.Option(help="also vary the friction angle (needed above ~30 deg with round stones)")] = False,
    packing: Annotated[float | None, typer.Option(
        help="with --friction: also hit this areal solid fraction of the pile core")] = None,
    trials: Annotated[int, typer.Option(help="most piles to pour")] = 12,
    workdir: Annotated[Path | None, typer.Option(help="keep the trials' DEM folders here (default: temporary)")] = None,
    threshold: Annotated[float | None, typer.Option(
        help="set the rolling resistance from the threshold of motion instead: a surface stone rolls at "
             "C sqrt(2 g Delta D_n50), C an Izbash coefficient (0.86 exposed ... 1.20 embedded, centre 1.02); "
             "--friction then fits the friction angle alone. With mound.shape = 'clump': fit the rolling resistance "
             "and the friction angle to the angle and this C at once")] = None,
) -> None:
    """Fit rolling resistance (and friction) to an angle of repose with short DEM piles; write a new case file."""
    from orchestrator.dem import calibrate as cal

    try:
        model = Case.from_toml(case)
        target = out or cal.default_output(case)
        if target.exists():
            _fail(f"{target} exists: choose another --out (a case file is never overwritten)")
        if workdir is not None and workdir.exists() and any(workdir.iterdir()):
            _fail(f"--workdir {workdir} is not empty")
        table = Table("trial", "rolling resistance", "friction deg", "angle deg", "packing", "threshold C",
                      title="piles")

        def show(t: cal.Trial) -> None:
            c = "-" if t.threshold is None else f"{t.threshold:.3f}"
            table.add_row(str(table.row_count + 1), f"{t.rolling_friction:.4f}", f"{t.friction_angle:.2f}",
                          f"{t.angle:.2f}", f"{t.packing:.4f}", c)
            console.print(f"trial {table.row_count}: rolling {t.rolling_friction:.4f}, friction "
                          f"{t.friction_angle:.2f} deg -> angle {t.angle:.2f} deg, packing {t.packing:.4f}"
                          + ("" if t.threshold is None else f", threshold C {c}"), highlight=False)

        result = cal.calibrate(model, angle, friction, packing, trials, workdir, on_trial=show, threshold=threshold)
        written = cal.write_calibrated_case(case, target, result)
    except (CaseError, SolverError, ValueError) as exc:
        _fail(str(exc))
    console.print(table)
    best = result.best
    console.print(f"written: {written}", highlight=False)
    if threshold is not None and best.threshold is None:
        console.print(f"rolling resistance {best.rolling_friction:.4f} from the threshold of motion: a surface stone "
                      f"rolls at {threshold:g} sqrt(2 g Delta D_n50)", highlight=False)
    if abs(result.angle_error) > cal.ANGLE_TOLERANCE:
        err.print(f"[yellow]warning:[/] the best pile stands at {best.angle:.2f} deg, {result.angle_error:+.2f} deg "
                  f"from the target" + ("" if friction or best.threshold is not None else " (try --friction)"))
    outside = result.threshold_outside_band
    if outside:
        err.print(f"[yellow]warning:[/] the best trial's clump moves at C = {best.threshold:.3f}, outside Izbash's "
                  f"band {cal.IZBASH_BAND[0]} ... {cal.IZBASH_BAND[1]}")
    print(f"calibrate: angle {best.angle:.2f} deg (target {angle:g}), rolling_friction {best.rolling_friction:.4f}, "
          f"friction_angle {best.friction_angle:.2f} deg, packing {best.packing:.4f}"
          + ("" if best.threshold is None else f", threshold C {best.threshold:.3f} (target {threshold:g})"))
    if abs(result.angle_error) > cal.ANGLE_TOLERANCE or outside:
        raise typer.Exit(1)


@app.command()
@guarded
def report(
    run_dir: Annotated[Path, typer.Argument(help="a run folder of `vofdem run`")],
    force: Annotated[bool, typer.Option(help="replace an existing report (the old one stays until the new one is "
                                             "complete)")] = False,
) -> None:
    """Metrics, pictures and one self-contained HTML page of a run (RUN/report/report.html); of a study
    folder, its study report (as `vofdem study-report`)."""
    from orchestrator.pipeline.study_tables import is_study

    if is_study(run_dir):
        study_report(run_dir, force)
        return
    result = Run.open(run_dir)
    result.report(force=force)
    _print_summary(result)


@app.command()
@guarded
def plot(
    run_dir: Annotated[Path, typer.Argument(help="a run folder of `vofdem run`")],
    what: Annotated[list[str], typer.Option(help="incipient, sections, profiles, damage, porosity, gauges, envelope")],
    out: Annotated[Path | None, typer.Option(help=f"folder for the PNGs (default RUN/{RunLayout.PLOTS})")] = None,
) -> None:
    """Single pictures of a run."""
    for caption, path in Run.open(run_dir).pictures(out, what):
        console.print(f"{path}  {caption}", highlight=False)


@app.command()
@guarded
def study(
    study_file: Annotated[Path, typer.Argument(help="a study file (TOML)")],
    out: Annotated[Path | None, typer.Option(help="study folder (default studies-runs/<study name>)")] = None,
    workers: Annotated[int | None, typer.Option(
        min=1, help="dask workers (default: workers.count, else cores // workers.cores)")] = None,
    scheduler: Annotated[str | None, typer.Option(help="address of a running dask scheduler")] = None,
    slurm: Annotated[bool, typer.Option(help="run the workers as Slurm jobs (dask_jobqueue.SLURMCluster)")] = False,
    force: Annotated[bool, typer.Option(help="delete every member folder and compute it again")] = False,
) -> None:
    """Run a parameter study / ensemble of a base case on dask; running it again resumes."""
    from orchestrator.pipeline.studies import load_study
    from orchestrator.pipeline.study_run import run_study

    folder = out or Path("studies-runs") / load_study(study_file).name
    result = run_study(study_file, folder, workers=workers, scheduler=scheduler, slurm=slurm, force=force,
                       console=console)
    console.print(f"{len(result.members)} members ({len(result.skipped)} already complete) in "
                  f"{result.seconds:.1f} s; table: {folder / 'study.csv'}", highlight=False)
    if result.failed:
        for member in result.failed:
            record = result.records[member]
            err.print(f"[bold red]member {member} failed:[/] {record.get('error', '')}", highlight=False)
        err.print(f"[bold red]{len(result.failed)} of {len(result.members)} members failed[/]", highlight=False)
        raise typer.Exit(1)


@app.command("study-report")
@guarded
def study_report(
    study_dir: Annotated[Path, typer.Argument(help="a study folder of `vofdem study`")],
    force: Annotated[bool, typer.Option(help="replace an existing report")] = False,
) -> None:
    """Each metric against each axis with ensemble bands, and an HTML page (DIR/report/study.html)."""
    import shutil

    from orchestrator.pipeline.study_tables import study_report as write_study_report

    out = study_dir / "report"
    if out.exists() and not force:
        _fail(f"{out} exists; pass --force to replace it")
    if out.exists():
        shutil.rmtree(out)
    try:
        page = write_study_report(study_dir, out)
    except (FileNotFoundError, ValueError) as exc:
        _fail(str(exc))
    console.print(f"study report: {page}", highlight=False)
