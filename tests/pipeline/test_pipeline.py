"""The staged pipeline on a reduced demo case, with the real solvers: both stages, the hand-over between
them, and kill-and-resume against an uninterrupted run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from orchestrator.case.config import load_case
from orchestrator.coupling.particles import ParticleState
from orchestrator.coupling.porosity import PorosityField
from orchestrator.flow.kinematics import Kinematics
from orchestrator.runtime.runfolder import FAULT_VARIABLE
from tests.case.test_config import write_case

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[2]
FINAL = "constant/stage-2/dem/final.npz"


def reduced_demo() -> dict:
    """A small regular-wave case (tests/data/regular.toml) with a coarse mesh, a short flume and a second of DEM per
    stage."""
    data = tomllib.loads((ROOT / "tests" / "data" / "regular.toml").read_text())
    data["name"] = "demo-reduced"
    # 65 cells per wavelength: the chain's plumbing, not a wave to trust (the propagation check would refuse it)
    data["flume"].update(length=4.0, dx=0.05, sponge_length=1.0, check_propagation=False)
    data["mound"].update(toe=1.6, height=0.1, crest_width=0.2, bed_count=80, bed_layers=1,
                         gradation=[{"radius": 0.02, "count": 10}, {"radius": 0.015, "count": 10}])
    data["monte_carlo"].update(enabled=False, shared_mound=False)
    # the shortest wave run whose record holds a period of full waves over the mound: ramp + travel + T
    data["waves"]["ramp_time"] = 0.5
    data["stages"].update(duration=0.6, wave_duration=4.0, export_interval=0.04, output_interval=0.2)
    return data


@pytest.fixture(scope="module")
def case_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_case(tmp_path_factory.mktemp("case"), reduced_demo())


def vofdem_run(case: Path, out: Path, env: dict[str, str] | None = None,
               options: tuple[str, ...] = ()) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "orchestrator", "run", str(case), "--out", str(out), *options],
                            cwd=ROOT, env={**os.environ, **(env or {})}, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)


def finish(proc: subprocess.Popen) -> str:
    out, _ = proc.communicate(timeout=900)
    assert proc.returncode == 0, out[-3000:]
    return out


@pytest.fixture(scope="module")
def uninterrupted(case_file: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    # A space in the folder: OpenFOAM refuses one in its case's path, the solvers are given a link without it.
    out = tmp_path_factory.mktemp("runs") / "whole run"
    (out.parent / "whole.log").write_text(finish(vofdem_run(case_file, out)))
    return out


def test_stage_two_starts_from_stage_one(uninterrupted: Path) -> None:
    stage1 = ParticleState.load(uninterrupted / "constant/stage-1/dem/final.npz")
    stage2_start = ParticleState.load(uninterrupted / "constant/stage-2/dem/initial.npz")
    assert np.array_equal(stage1.id, stage2_start.id)
    assert np.allclose(stage1.x, stage2_start.x, rtol=0, atol=1e-12)
    stage2 = ParticleState.load(uninterrupted / FINAL)
    assert stage2.count == stage1.count, "particles lost in stage 2"
    case = load_case(uninterrupted / "case.toml")
    # each stage's clock starts at zero and ends within one coupling interval of its duration
    step = case.stages.coupling_interval * case.dem_timestep
    assert abs(stage2.t - 0.6) <= step and abs(stage1.t - 0.6) <= step


def test_stage_two_waves_run_over_stage_one_porosity(uninterrupted: Path) -> None:
    rebuilt = PorosityField.load(uninterrupted / "constant/stage-1/porosity/porosity.npz")
    written = np.load(uninterrupted / "constant/stage-2/waves/openfoam/porosity.npy")
    assert np.allclose(written, rebuilt.porosity, atol=1e-6)
    incipient = PorosityField.load(uninterrupted / "constant/mound-porosity/porosity.npz")
    assert not np.allclose(incipient.porosity, rebuilt.porosity), "the DEM stage changed nothing"
    assert incipient.mean_porosity == pytest.approx(0.38, abs=1e-6)
    kin = Kinematics.load(uninterrupted / "constant/stage-2/waves/kinematics.npz")
    assert kin.velocity == "pore" and np.isfinite(kin.U).all()


PICTURE_SIZES = {"incipient": (1600, 600), "sections": (1600, 1000), "profiles": (1400, 800),
                 "damage": (1400, 500), "porosity": (1600, 600), "gauges": (1400, 800), "envelope": (1400, 500)}


def test_report_renders_every_picture_kind_from_the_real_run(uninterrupted: Path) -> None:
    pngs = sorted((uninterrupted / "report").glob("*.png"))
    kinds = {p.stem.split("-")[0] for p in pngs}
    assert kinds == set(PICTURE_SIZES)
    for png in pngs:
        with Image.open(png) as image:
            assert image.format == "PNG"
            assert image.size == PICTURE_SIZES[png.stem.split("-")[0]], png.name
            colours = image.convert("RGB").getcolors(maxcolors=1_000_000)
            assert colours is None or len(colours) > 10, f"{png.name} is (nearly) one colour"
    page = (uninterrupted / "report" / "report.html").read_text()
    assert page.count("data:image/png;base64,") == len(pngs)
    for text in ("crest_settlement", "Built mound against its design", "N_s* = N_s s_op^(-1/3)", "commit "):
        assert text in page, text


PROBE = """<script>
window.addEventListener("load", () => {
  const broken = [...document.images].filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.alt);
  const body = document.body;
  body.setAttribute("data-images", document.images.length);
  body.setAttribute("data-broken", JSON.stringify(broken));
  body.setAttribute("data-headline-rows", document.querySelectorAll("#headline tr").length);
});
</script>"""
"""Appended to a copy of a page: once it has loaded, what the browser made of it, as attributes of its body."""


def in_browser(page: Path, tmp_path: Path) -> dict[str, str]:
    """The body's PROBE attributes of ``page`` opened in headless Chromium (Debian's, from the set-up)."""
    from html.parser import HTMLParser

    probed = tmp_path / f"probed-{page.name}"
    probed.write_text(page.read_text().replace("</body>", PROBE + "</body>"))
    profile = tmp_path / "chromium-profile"
    profile.mkdir(exist_ok=True)
    proc = subprocess.run(["chromium", "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                           "--disable-component-update", "--disable-sync", "--no-first-run",
                           f"--user-data-dir={profile}", "--virtual-time-budget=10000", "--dump-dom",
                           probed.as_uri()], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    found: dict[str, str] = {}

    class Body(HTMLParser):
        def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
            if tag == "body":
                found.update({k: v or "" for k, v in attrs})

    Body().feed(proc.stdout)
    return found


def test_the_report_opens_in_a_browser_with_its_headline_first_and_every_picture(uninterrupted: Path,
                                                                                tmp_path: Path) -> None:
    page = uninterrupted / "report" / "report.html"
    shown = in_browser(page, tmp_path)
    assert json.loads(shown["data-broken"]) == [] and int(shown["data-images"]) >= len(PICTURE_SIZES)
    assert int(shown["data-headline-rows"]) == 3  # the heads, stages 1 and 2
    text = page.read_text()
    assert text.index('id="headline"') < text.index("<img") < text.index('id="metrics"')
    # the probe sees a picture that does not load
    broken = tmp_path / "broken.html"
    broken.write_text('<html><body><img alt="bad" src="data:image/png;base64,AAAA"></body></html>')
    assert json.loads(in_browser(broken, tmp_path)["data-broken"]) == ["bad"]


def _no_constants(name: str) -> None:
    raise AssertionError(f"metrics.json holds {name}: not strict JSON")


def test_metrics_are_strict_json_with_units_metadata_and_increments(uninterrupted: Path) -> None:
    document = json.loads((uninterrupted / "report" / "metrics.json").read_text(), parse_constant=_no_constants)
    meta, units, rows = document["metadata"], document["units"], document["rows"]
    assert meta["git_commit"] != "unknown" and meta["vofdem_version"]
    assert meta["stability_number"] == pytest.approx(reduced_demo()["waves"]["height"] / (1.65 * meta["dn50"]))
    assert meta["stability_number_spectral"] > meta["stability_number"]
    assert meta["design"]["constant"]["target_height"] == 0.1
    assert units["damage_level"] == "-" and units["waves"] == "-"
    assert [r["stage"] for r in rows] == ["stage 0", "stage 1", "stage 2"]
    case = load_case(uninterrupted / "case.toml")
    for k, row in enumerate(rows):
        assert row["waves_cumulative"] == pytest.approx(k * 0.6 / case.waves.period, abs=0.01)
        segments = sum(row[f"damage_level_{r}"] for r in ("offshore", "crest", "onshore"))
        assert segments == pytest.approx(row["damage_level"], rel=1e-9, abs=1e-12)
        assert row["displaced_over_0.5_dn50"] >= row["displaced_over_1_dn50"] >= 0
    assert rows[1]["damage_level_increment"] == pytest.approx(rows[1]["damage_level"])
    assert rows[2]["damage_level_increment"] is not None and rows[2]["wave_theory"]
    assert rows[1]["reflection"] is None or 0 <= rows[1]["reflection"] < 1
    assert set(units) == set(document["meanings"]) == {k for row in rows for k in row} - {"variant", "stage"}
    # S(N) through each stage from the DEM's frames, ending where the stage's row does
    series = document["damage_series"]["constant"]
    assert [p["stage"] for p in series] == sorted(p["stage"] for p in series) and len(series) > 4
    for row in rows[1:]:
        last = [p for p in series if p["stage"] == int(row["stage"].removeprefix("stage "))][-1]
        assert last["waves"] == pytest.approx(row["waves_cumulative"])
        assert last["damage_level"] == pytest.approx(row["damage_level"], rel=1e-9, abs=1e-12)


def test_the_built_mound_is_measured_against_its_design_and_run_warns_when_it_misses(uninterrupted: Path) -> None:
    report = json.loads((uninterrupted / "constant/mound/mound_report.json").read_text(),
                        parse_constant=_no_constants)
    assert report["within_design"] == (report["design_misses"] == [])
    assert report["target_height"] == 0.1 and report["crest_height"] > 0
    output = (uninterrupted.parent / "whole.log").read_text()
    assert ("misses its design" in output) == (not report["within_design"])


def _wait_for(path: Path, proc: subprocess.Popen, timeout: float = 600) -> None:
    start = time.time()
    while not path.exists():
        assert proc.poll() is None, f"run ended before {path} appeared"
        assert time.time() - start < timeout
        time.sleep(0.2)


def test_killed_during_solver_and_rebuild_resumes_to_the_same_state(
    case_file: Path, uninterrupted: Path, tmp_path: Path
) -> None:
    out = tmp_path / "killed run"
    proc = vofdem_run(case_file, out)
    # kill -9 the whole run while interFoam of stage 2 is running
    _wait_for(out / "constant/stage-2/waves.partial/openfoam/log.interFoam", proc)
    time.sleep(2.0)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (out / "constant/stage-2/waves").exists()
    # resume, and be killed again inside the porosity rebuild of stage 2
    proc = vofdem_run(case_file, out, {FAULT_VARIABLE: "constant/stage-2/porosity"})
    proc.communicate(timeout=900)
    assert proc.returncode == -signal.SIGKILL
    assert (out / "constant/stage-2/porosity.partial").exists()
    assert not (out / "constant/stage-2/porosity").exists()
    text = finish(vofdem_run(case_file, out))
    assert "computing time of all steps" in text
    resumed, whole = ParticleState.load(out / FINAL), ParticleState.load(uninterrupted / FINAL)
    assert np.array_equal(resumed.id, whole.id)
    assert np.array_equal(resumed.x, whole.x), "resumed run ended in another state"
    assert np.array_equal(PorosityField.load(out / "constant/stage-2/porosity/porosity.npz").porosity,
                          PorosityField.load(uninterrupted / "constant/stage-2/porosity/porosity.npz").porosity)
