"""Studies with the real solvers: a 2-member study through a real single-node Slurm
(scripts/slurm-local.sh), the same study on a LocalCluster with one member killed (-9) and resumed,
and a member run folder extended by a stage with its own waves."""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest
import tomli_w
from foamlib import FoamFile

from orchestrator.case.config import load_case
from orchestrator.pipeline.cluster import SLURM_LOGS
from orchestrator.runtime.runfolder import RunLayout

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[2]
HEIGHTS = [0.08, 0.1]


def tiny_case() -> dict:
    """cases/tiny: 30 x 45 cells, 3.8 s of waves, 100 particles, 0.3 s of DEM, one stage."""
    return tomllib.loads((ROOT / "cases" / "tiny" / "case.toml").read_text())


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def slurm(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """A real Slurm (munged, slurmctld, slurmd) on localhost for this module; its environment for sbatch."""
    folder = tmp_path_factory.mktemp("slurm")
    script = str(ROOT / "scripts" / "slurm-local.sh")
    env = {**os.environ, "SLURMCTLD_PORT": str(_free_port()), "SLURMD_PORT": str(_free_port()), "CPUS": "2"}
    started = subprocess.run([script, "start", str(folder)], env=env, capture_output=True, text=True)
    assert started.returncode == 0, started.stdout + started.stderr
    yield {"SLURM_CONF": str(folder / "slurm.conf"), "folder": str(folder)}
    subprocess.run([script, "stop", str(folder)], env=env, check=True)


def write_study(folder: Path, **extra) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "case.toml").write_text(tomli_w.dumps(tiny_case()))
    data = {"name": "tiny-study", "case": "case.toml", "axis": [{"key": "waves.height", "values": HEIGHTS}],
            "workers": {"count": 2, "cores": 1}, "slurm": {"queue": "debug", "memory": "1GB", "walltime": "00:20:00"},
            **extra}
    path = folder / "study.toml"
    path.write_text(tomli_w.dumps(data))
    return path


def vofdem(*args: str, env: dict[str, str] | None = None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "orchestrator", *args], cwd=ROOT, env={**os.environ, **(env or {})},
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)


def output(proc: subprocess.Popen, status: int = 0) -> str:
    out, _ = proc.communicate(timeout=900)
    assert proc.returncode == status, out[-4000:]
    return out


def records(study_dir: Path) -> dict[str, dict]:
    return {p.stem: json.loads(p.read_text()) for p in sorted((study_dir / "members").glob("*.json"))}


@pytest.fixture(scope="module")
def slurm_study(slurm: dict[str, str], tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("slurm-study")
    out = folder / "out"
    output(vofdem("study", str(write_study(folder)), "--out", str(out), "--slurm", env={"SLURM_CONF": slurm["SLURM_CONF"]}))
    return out


def test_members_ran_as_slurm_jobs(slurm: dict[str, str], slurm_study: Path) -> None:
    found = records(slurm_study)
    assert len(found) == 2 and all(r["ok"] for r in found.values())
    job_ids = {r["slurm_job_id"] for r in found.values()}
    assert all(job_ids), "a member ran outside a Slurm job"
    log = (Path(slurm["folder"]) / "slurmctld.log").read_text()
    env = {**os.environ, "SLURM_CONF": slurm["SLURM_CONF"]}
    for job in job_ids:
        assert f"Allocate JobId={job} " in log
        shown = subprocess.run(["scontrol", "show", "job", job], env=env, capture_output=True, text=True, check=True)
        assert "JobName=dask-worker" in shown.stdout and "NumCPUs=1" in shown.stdout
    # each member is an ordinary, complete run folder with its own case
    for member in found:
        root = slurm_study / "members" / member
        assert load_case(root / "case.toml").waves.height in HEIGHTS
        assert (root / "report" / "report.html").exists()
    table = (slurm_study / "study.csv").read_text().splitlines()
    assert table[0].startswith("member,point,waves.height,replica,seed,variant,stage,")
    assert len(table) == 1 + 2 * 2  # members x (incipient, stage 1)


def test_a_storms_seas_run_as_slurm_jobs(slurm: dict[str, str], tmp_path: Path) -> None:
    """``vofdem run --slurm``: each sea's wave run of a storm is a task on a worker in a Slurm job (queue, memory
    and walltime from dask's jobqueue settings, here in the environment)."""
    from tests.pipeline.test_storms import tiny_storm

    case_file = tmp_path / "case.toml"
    case_file.write_text(tomli_w.dumps(tiny_storm()))
    out = tmp_path / "run"
    env = {"SLURM_CONF": slurm["SLURM_CONF"], "DASK_JOBQUEUE__SLURM__QUEUE": "debug",
           "DASK_JOBQUEUE__SLURM__MEMORY": "1GB", "DASK_JOBQUEUE__SLURM__WALLTIME": "00:20:00"}
    output(vofdem("run", str(case_file), "--out", str(out), "--slurm", "--workers", "2", env=env))
    waves = [RunLayout(out).record(RunLayout.stage("constant", k, "waves")) for k in (1, 2)]
    job_ids = {w.get("slurm_job_id") for w in waves}
    assert all(job_ids), "a sea's wave run ran outside a Slurm job"
    slurm_env = {**os.environ, "SLURM_CONF": slurm["SLURM_CONF"]}
    for job in job_ids:
        shown = subprocess.run(["scontrol", "show", "job", job], env=slurm_env, capture_output=True, text=True,
                               check=True)
        assert "JobName=dask-worker" in shown.stdout
    assert (out / SLURM_LOGS).is_dir() and (out / "report" / "report.html").exists()


def _member_pid(member_dir: Path) -> int | None:
    """The `vofdem run` process of one member, found by its --out folder."""
    for proc in Path("/proc").iterdir():
        try:
            args = (proc / "cmdline").read_bytes().split(b"\0")
        except (OSError, ValueError):
            continue
        if b"run" in args and str(member_dir).encode() in args and b"orchestrator" in args:
            return int(proc.name)
    return None


def test_local_study_survives_a_killed_member_and_resumes_to_the_same_table(slurm_study: Path,
                                                                            tmp_path: Path) -> None:
    out = tmp_path / "out"
    study = write_study(tmp_path)
    proc = vofdem("study", str(study), "--out", str(out), "--workers", "2")
    # kill -9 the first member's `vofdem run` while its wave run is going
    victim = sorted(records(slurm_study))[0]
    log = out / "members" / victim / "constant" / "stage-1" / "waves.partial" / "openfoam" / "log.interFoam"
    start = time.time()
    while not log.exists():
        assert proc.poll() is None and time.time() - start < 600
        time.sleep(0.2)
    os.kill(_member_pid(out / "members" / victim), signal.SIGKILL)
    text = output(proc, status=1)
    assert f"member {victim} failed" in text and "1 of 2 members failed" in text
    first = records(out)
    assert not first[victim]["ok"] and f"exit status {-signal.SIGKILL}" in first[victim]["error"]
    assert "last lines of" in first[victim]["error"]
    survivor = next(m for m in first if m != victim)
    assert first[survivor]["ok"] and not first[survivor]["slurm_job_id"]
    mound = json.loads((out / "members" / victim / "journal.json").read_text())["constant/mound"]
    # again: the complete member is skipped, the killed one resumes after its last complete step
    text = output(vofdem("study", str(study), "--out", str(out), "--workers", "2"))
    assert "2 members (1 already complete)" in text
    assert json.loads((out / "members" / victim / "journal.json").read_text())["constant/mound"] == mound
    assert records(out)[survivor] == first[survivor]
    # the same members on another cluster give the same table, byte for byte
    assert (out / "study.csv").read_bytes() == (slurm_study / "study.csv").read_bytes()


def test_member_extended_by_a_stage_with_its_own_waves(slurm_study: Path, tmp_path: Path) -> None:
    member = sorted(records(slurm_study))[0]
    root = tmp_path / "member"
    shutil.copytree(slurm_study / "members" / member, root)
    before = json.loads((root / "journal.json").read_text())
    data = load_case(root / "case.toml").model_dump(mode="json", exclude_none=True)
    data["stages"].update(count=2, waves=[{}, {"height": 0.09}])
    case = tmp_path / "case.toml"
    case.write_text(tomli_w.dumps(data))
    output(vofdem("run", str(case), "--out", str(root)))
    after = json.loads((root / "journal.json").read_text())
    assert {k: after[k] for k in before if k != "report"} == {k: v for k, v in before.items() if k != "report"}
    assert {"constant/stage-2/waves", "constant/stage-2/dem", "constant/stage-2/porosity", "report"} <= set(after)
    assert (root / "extended" / "stages-1" / "report" / "report.html").exists()
    for stage, height in ((1, load_case(root / "extended/stages-1/case.toml").waves.height), (2, 0.09)):
        properties = FoamFile(root / f"constant/stage-{stage}/waves/openfoam/constant/waveProperties")
        assert properties["inlet"]["waveHeight"] == pytest.approx(height)
    metrics = json.loads((root / "report" / "metrics.json").read_text())
    assert [row["stage"] for row in metrics["rows"]] == ["stage 0", "stage 1", "stage 2"]


def test_study_table_api_and_report(slurm_study: Path) -> None:
    import pyarrow.parquet as pq

    from orchestrator.pipeline.study_tables import read_statistics, read_study

    table = read_study(slurm_study)
    assert sorted(table["waves.height"].unique()) == HEIGHTS and set(table["stage"]) == {0, 1}
    assert table.attrs["units"]["waves.height"] == "m" and table.attrs["units"]["eroded_area"] == "m^2/m"
    assert pq.read_schema(slurm_study / "study.parquet").field("crest_settlement").metadata[b"unit"] == b"m"
    stats = read_statistics(slurm_study)
    metrics = [c for c in table.columns[7:] if c != "wave_theory"]  # the numeric metrics
    assert set(stats["metric"]) == set(metrics) and len(stats) == len(table) * len(metrics)  # one member each
    assert ((stats["members"] == 1) == stats["mean"].notna()).all()  # members with the metric defined
    text = output(vofdem("report", str(slurm_study)))  # a study folder: the study report
    assert "study.html" in text
    page = (slurm_study / "report" / "study.html").read_text()
    assert page.count("data:image/png;base64,") == 1 and "damage_level" in page
