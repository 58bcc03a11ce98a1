"""A storm of distinct waves on the real solvers: an irregular stage runs one wave run per sea realisation, the DEM
carrying on from one to the next; killed between two realisations or inside one, it resumes to the same state."""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from orchestrator.case.config import load_case
from orchestrator.case.storm import plan
from orchestrator.coupling.particles import ParticleState
from orchestrator.runtime.runfolder import FAULT_VARIABLE, RunLayout
from tests.case.test_config import write_case
from tests.pipeline.test_pipeline import finish, vofdem_run
from tests.pipeline.test_study_runs import tiny_case

pytestmark = pytest.mark.slow
LAST = "constant/stage-2/dem/final.npz"


def tiny_storm(**stages: object) -> dict:
    """cases/tiny under an irregular sea of 5.6 s seas: a storm of 7.2 s of DEM is two realisations, the second
    1.6 s long."""
    data = tiny_case()
    data["name"] = "tiny-storm"
    data["waves"].update(spectrum="jonswap", record_length=5.6)
    data["stages"].update(duration=7.2, wave_duration=10.0, restart_interval=1, **stages)
    return data


@pytest.fixture(scope="module")
def case_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_case(tmp_path_factory.mktemp("storm-case"), tiny_storm())


@pytest.fixture(scope="module")
def whole(case_file: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("storm-runs") / "whole"
    finish(vofdem_run(case_file, out))
    return out


def test_each_sea_is_run_once_and_the_dem_carries_on_from_one_to_the_next(whole: Path) -> None:
    case, layout = load_case(whole / "case.toml"), RunLayout(whole)
    stages = plan(case)
    assert len(stages) == 2
    waves = [layout.record(layout.stage("constant", s.number, "waves")) for s in stages]
    assert [w["phase_seed"] for w in waves] == [s.phase_seed for s in stages]
    assert waves[0]["phase_seed"] != waves[1]["phase_seed"]
    assert [w["over"] for w in waves] == [0, 0], "a fixed stage's seas run over the mound the stage began with"
    assert not (whole / "constant" / "stage-1" / "waves" / "openfoam" / "postProcessing").exists()
    first, second = (np.load(whole / "constant" / f"stage-{k}" / "dem" / "states.npz") for k in (1, 2))
    # the second realisation starts where the first ended, to the bit, and no record is run past its end
    assert np.array_equal(second["x"][0], first["x"][-1]) and np.array_equal(second["v"][0], first["v"][-1])
    step = case.stages.coupling_interval * case.dem_timestep
    assert first["t"][-1] == pytest.approx(5.6, abs=step) and second["t"][-1] == pytest.approx(1.6, abs=step)
    dem2 = layout.record(layout.stage("constant", 2, "dem"))
    assert dem2["joined"] == 1 and "joined" not in layout.record(layout.stage("constant", 1, "dem"))
    metrics = json.loads((whole / "report" / "metrics.json").read_text())["rows"]
    assert [r["stage"] for r in metrics] == ["stage 0", "stage 1", "stage 2"]


def test_a_storm_killed_between_two_seas_resumes_to_the_same_state(case_file: Path, whole: Path,
                                                                     tmp_path: Path) -> None:
    out = tmp_path / "killed"
    proc = vofdem_run(case_file, out, env={FAULT_VARIABLE: "constant/stage-1/porosity"})
    proc.communicate(timeout=900)
    assert proc.returncode == -signal.SIGKILL
    assert (out / "constant" / "stage-1" / "dem").is_dir() and not (out / "constant" / "stage-2" / "dem").exists()
    finish(vofdem_run(case_file, out))
    assert_same_final(out, whole)


def test_a_storm_killed_inside_a_sea_resumes_to_the_same_state(whole: Path, tmp_path: Path) -> None:
    # on one core nothing runs ahead: the second sea's wave run starts once the first sea is done, and the
    # result is the same as with its wave run ahead on the second core
    data = tiny_storm()
    data["resources"]["cores"] = 1
    case_file = write_case(tmp_path, data)
    out = tmp_path / "killed"
    proc = vofdem_run(case_file, out)
    log = out / "constant" / "stage-2" / "waves.partial" / "openfoam" / "log.interFoam"
    start = time.time()
    while not (out / "constant" / "stage-1" / "porosity").is_dir() or not log.is_file() \
            or log.read_text().count("\nTime =") < 50:
        assert proc.poll() is None, "the run ended before its second sea could be killed"
        assert time.time() - start < 600
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (out / "constant" / "stage-2" / "waves").exists()
    finish(vofdem_run(case_file, out))
    assert_same_final(out, whole)


def assert_same_final(out: Path, whole: Path) -> None:
    a, b = ParticleState.load(out / LAST), ParticleState.load(whole / LAST)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.v, b.v) and np.array_equal(a.omega, b.omega)


def test_an_adaptive_storm_runs_its_next_sea_over_the_rebuilt_mound(tmp_path: Path) -> None:
    # any change at all passes this porosity tolerance: the mound is rebuilt after the first sea
    case_file = write_case(tmp_path, tiny_storm(rebuild="adaptive", porosity_tolerance=1e-9))
    out = tmp_path / "run"
    finish(vofdem_run(case_file, out))
    layout = RunLayout(out)
    porosity = layout.record(layout.stage("constant", 1, "porosity"))
    assert porosity["rebuild"] and porosity["change"]["porosity"] > 1e-9
    assert layout.record(layout.stage("constant", 2, "waves"))["over"] == 1
    # the second sea's wave run, started ahead over the incipient mound, was stopped or set aside, never used
    for record in (out / RunLayout.DISCARDED).rglob(RunLayout.STEP_RECORD):
        assert json.loads(record.read_text())["over"] == 0


def test_the_seas_run_as_tasks_on_a_dask_cluster_give_the_same_records(case_file: Path, whole: Path,
                                                                       tmp_path: Path) -> None:
    """``vofdem run --workers 2``: each sea's wave run is a task on a LocalCluster of two workers, the fixed
    stage's two seas at once; the records, and so the stones, are those of the run on its own cores."""
    out = tmp_path / "on-dask"
    finish(vofdem_run(case_file, out, options=("--workers", "2")))
    layout = RunLayout(out)
    records = [layout.record(layout.stage("constant", k, "waves")) for k in (1, 2)]
    assert all(r["worker"].startswith("tcp://") and r["host"] for r in records)
    assert records[0]["worker"] != records[1]["worker"], "the two seas ran at once, on a worker each"
    for k in (1, 2):
        ours, local = (np.load(root / "constant" / f"stage-{k}" / "waves" / RunLayout.KINEMATICS)
                       for root in (out, whole))
        assert ours.files == local.files and all(np.array_equal(ours[key], local[key]) for key in ours.files)
    assert_same_final(out, whole)


def test_an_adaptive_storm_on_a_dask_cluster_stops_the_stale_sea_run_ahead(tmp_path: Path) -> None:
    case_file = write_case(tmp_path, tiny_storm(rebuild="adaptive", porosity_tolerance=1e-9))
    out = tmp_path / "run"
    finish(vofdem_run(case_file, out, options=("--workers", "2")))
    layout = RunLayout(out)
    assert layout.record(layout.stage("constant", 1, "porosity"))["rebuild"]
    assert layout.record(layout.stage("constant", 2, "waves"))["over"] == 1
    for record in (out / RunLayout.DISCARDED).rglob(RunLayout.STEP_RECORD):
        assert json.loads(record.read_text())["over"] == 0
    assert not list(out.rglob("*.partial")), "nothing of the stopped task is left behind"


def test_a_wave_run_on_a_dask_worker_stops_when_the_run_no_longer_wants_it(whole: Path, case_file: Path,
                                                                         tmp_path: Path) -> None:
    from orchestrator.pipeline.cluster import Cluster, cluster_client
    from orchestrator.pipeline.wave_tasks import remote_wave_step
    from orchestrator.runtime.environment import Cancelled

    folder = tmp_path / "waves"
    folder.mkdir()
    log = folder / "openfoam" / "log.interFoam"
    cancel = threading.Event()

    def cancel_once_it_runs() -> None:
        while not (log.is_file() and log.read_text().count("\nTime =") > 20):
            time.sleep(0.05)
        cancel.set()

    threading.Thread(target=cancel_once_it_runs, daemon=True).start()
    with cluster_client(Cluster(1), tmp_path, fork=False) as client:
        with pytest.raises(Cancelled):
            remote_wave_step(client, load_case(case_file), RunLayout(whole).porosity("constant", 0), folder, 1,
                             "a stale run ahead", cancel)
        assert client.submit(sum, [1, 2]).result() == 3, "the worker is free for the next task"
    assert "(cancelled)" in log.read_text()
    assert not (folder / RunLayout.KINEMATICS).exists()
