"""A careless or hostile user's case files: each is refused by `vofdem run` before anything starts.

Every row of the table edits a small regular-wave case (tests/data/regular.toml); `run` must exit 2 with the field and the value named, no
traceback, no process started (subprocess is disabled for the whole table) and no run folder made.
A few rows also go through the real `vofdem` process.
"""

from __future__ import annotations

import copy
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
import tomli_w
from typer.testing import CliRunner

from orchestrator.cli import app

ROOT = Path(__file__).resolve().parents[1]
BASE = tomllib.loads((ROOT / "tests" / "data" / "regular.toml").read_text())
DELETE = object()
runner = CliRunner()

# (id, {"section.key" or "key": value or DELETE}, fragments the message must hold)
BAD: list[tuple[str, dict, tuple[str, ...]]] = [
    # names: they become folders and reach solver inputs
    ("name-traversal", {"name": "../../x"}, ("name = '../../x'", "letters, digits")),
    ("name-absolute", {"name": "/tmp/x"}, ("name = '/tmp/x'",)),
    ("name-empty", {"name": ""}, ("name = ''",)),
    ("name-dollar", {"name": "x$y"}, ("name = 'x$y'",)),
    ("name-hash", {"name": "a#b"}, ("name = 'a#b'",)),
    ("name-newline", {"name": "a\nshell id"}, ("name = 'a\\nshell id'",)),
    ("name-space", {"name": "my run"}, ("name = 'my run'",)),
    ("name-long", {"name": "n" * 300}, ("name = 'nnnn",)),
    ("name-number", {"name": 5}, ("name = 5", "valid string")),
    ("name-missing", {"name": DELETE}, ("name: missing",)),
    ("unknown-top-key", {"flavour": "x"}, ("flavour: unknown key",)),
    ("description-huge", {"description": "d" * 3000}, ("description = 'dddd", "at most 2000")),
    # flume
    ("flume-length-negative", {"flume.length": -1.0}, ("flume.length = -1.0", "greater than 0")),
    ("flume-length-inf", {"flume.length": float("inf")}, ("flume.length = inf", "finite")),
    ("flume-length-nan", {"flume.length": float("nan")}, ("flume.length = nan", "finite")),
    ("flume-length-string", {"flume.length": "7.0"}, ("flume.length = '7.0'", "valid number")),
    ("flume-length-huge", {"flume.length": 1e9}, ("flume.length = 1000000000.0", "less than or equal to 1000")),
    ("flume-height-zero", {"flume.height": 0.0}, ("flume.height = 0.0",)),
    ("flume-depth-above-top", {"flume.depth": 0.5}, ("depth = 0.5 m must be < flume.height",)),
    ("flume-dx-tiny", {"flume.dx": 1e-6}, ("flume.dx = 1e-06", "resources.", "_limit")),
    ("flume-dx-string", {"flume.dx": "0.05"}, ("flume.dx = '0.05'", "valid number")),
    ("flume-dx-bool", {"flume.dx": True}, ("flume.dx = True",)),
    ("flume-dx-longer-than-flume", {"flume.dx": 5.0}, ("dx = 5.0 m", "2 cells")),
    ("flume-dx-loses-the-wave", {"flume.dx": 0.06}, ("flume.dx = 0.06 m is too coarse", "cells per wavelength",
                                                     "need dx <= L / 80")),
    ("flume-dx-auto-bad-waves", {"flume.dx": "auto", "waves.period": -2.0}, ("waves.period = -2.0",)),
    ("flume-dz-tiny", {"flume.dz": 1e-7}, ("flume.dz = 1e-07", "_limit")),
    ("flume-dz-coarse", {"flume.dz": 0.03}, ("flume.dz = 0.03 m is too coarse",)),
    ("flume-z-grading-finer-at-the-bed", {"flume.z_grading": 0.5}, ("flume.z_grading = 0.5", "greater than or equal to 1")),
    ("flume-z-grading-huge", {"flume.z_grading": 100.0}, ("flume.z_grading = 100.0",)),
    ("flume-thickness-huge", {"flume.thickness": 1.0}, ("flume.thickness = 1.0",)),
    ("flume-sponge-whole-flume", {"flume.sponge_length": 7.5}, ("sponge_length = 7.5 m must be < flume.length",)),
    ("flume-porosity-model", {"flume.porosity_model": "porous"}, ("flume.porosity_model = 'porous'",)),
    # waves
    ("waves-height-zero", {"waves.height": 0.0}, ("waves.height = 0.0",)),
    ("waves-breaking", {"waves.height": 0.25, "flume.dz": 0.005}, ("waves.height = 0.25 m breaks",)),
    ("waves-period-negative", {"waves.period": -1.4}, ("waves.period = -1.4",)),
    ("waves-period-string", {"waves.period": "1.4"}, ("waves.period = '1.4'",)),
    ("waves-theory-unknown", {"waves.theory": "Airy"}, ("waves.theory = 'Airy'",)),
    ("waves-theory-out-of-range", {"waves.theory": "StokesI"}, ("waves.theory = 'StokesI' is outside",)),
    ("waves-ramp-negative", {"waves.ramp_time": -1.0}, ("waves.ramp_time = -1.0",)),
    ("waves-ramp-inf", {"waves.ramp_time": float("inf")}, ("waves.ramp_time = inf",)),
    ("waves-typo", {"waves.heigth": 0.1}, ("waves.heigth: unknown key",)),
    ("waves-spectrum-unknown", {"waves.spectrum": "pm"}, ("waves.spectrum = 'pm'", "'regular' or 'jonswap'")),
    ("waves-jonswap-no-record", {"waves.spectrum": "jonswap"}, ("needs waves.record_length",)),
    ("waves-jonswap-theory", {"waves.spectrum": "jonswap", "waves.record_length": 40.0, "waves.theory": "cnoidal"},
     ("waves.theory = 'cnoidal'", "leave waves.theory = 'auto'")),
    ("waves-jonswap-record-short", {"waves.spectrum": "jonswap", "waves.record_length": 1.0},
     ("waves.record_length = 1.0 s", "fewer than two spectral components")),
    ("waves-jonswap-record-frames", {"waves.spectrum": "jonswap", "waves.record_length": 40.01,
                                     "stages.wave_duration": 60.0},
     ("must divide waves.record_length = 40.01 s",)),
    ("waves-jonswap-wave-run-short", {"waves.spectrum": "jonswap", "waves.record_length": 40.0},
     ("stages.wave_duration = 8.6 s is too short", "record_length T_R = 40.0 s", "wave_duration >=")),
    ("waves-gamma-low", {"waves.peak_enhancement": 0.5}, ("waves.peak_enhancement = 0.5", "greater than or equal to 1")),
    # mound
    ("mound-toe-negative", {"mound.toe": -1.0}, ("mound.toe = -1.0",)),
    ("mound-does-not-fit", {"mound.toe": 4.5}, ("mound.toe = 4.5 m", "sponge", "must lie in [0.060", "3.6] m")),
    ("mound-toe-at-the-wave-maker", {"mound.toe": 0.0}, ("mound.toe = 0.0 m", "wave maker", "must lie in [0.060")),
    ("mound-toe-minus-zero", {"mound.toe": -0.0}, ("mound.toe = -0.0 m", "wave maker", "must lie in [0.060")),
    ("mound-formwork-in-the-inlet-cells", {"mound.toe": 0.05}, ("mound.toe = 0.05 m", "must lie in [0.060")),
    ("mound-formwork-in-the-sponge", {"mound.toe": 3.62}, ("mound.toe = 3.62 m", "sponge", "3.6] m")),
    ("mound-not-submerged", {"mound.height": 0.28}, ("mound.height = 0.28 m is not submerged",)),
    ("mound-crest-negative", {"mound.crest_width": -0.1}, ("mound.crest_width = -0.1",)),
    ("mound-slope-zero", {"mound.offshore_slope": 0.0}, ("mound.offshore_slope = 0.0",)),
    ("mound-gradation-empty", {"mound.gradation": []}, ("mound.gradation = []",)),
    ("mound-stone-huge", {"mound.gradation": [{"radius": 0.3, "count": 40}]}, ("mound.gradation.0.radius = 0.3",)),
    ("mound-stone-tiny", {"mound.gradation": [{"radius": 1e-4, "count": 40}]},
     ("mound.gradation.0.radius = 0.0001", "too small")),
    ("mound-count-zero", {"mound.gradation": [{"radius": 0.02, "count": 0}]}, ("mound.gradation.0.count = 0",)),
    ("mound-count-float", {"mound.gradation": [{"radius": 0.02, "count": 2.5}]}, ("mound.gradation.0.count = 2.5",)),
    ("mound-count-string", {"mound.gradation": [{"radius": 0.02, "count": "40"}]},
     ("mound.gradation.0.count = '40'",)),
    ("mound-count-billion", {"mound.gradation": [{"radius": 0.02, "count": 10**9}]},
     ("mound.gradation.0.count = 1000000000",)),
    ("mound-20000-stones", {"mound.gradation": [{"radius": 0.02, "count": 10000}, {"radius": 0.015, "count": 10000}]},
     ("mound.gradation", "more than 10.0 x the mound's trapezoid")),
    ("mound-bed-radius-negative", {"mound.bed_radius": -0.01}, ("mound.bed_radius = -0.01",)),
    ("mound-bed-count-2-63", {"mound.bed_count": 2**63 - 1}, ("mound.bed_count = 9223372036854775807",)),
    ("mound-bed-longer-than-flume", {"mound.bed_count": 800}, ("mound.bed_count = 800", "longer than flume.length")),
    ("mound-bed-layers-zero", {"mound.bed_layers": 0}, ("mound.bed_layers = 0",)),
    ("mound-bed-layers-bool", {"mound.bed_layers": True}, ("mound.bed_layers = True", "valid integer")),
    ("mound-density-floats", {"mound.density": 900.0}, ("mound.density = 900.0", "float")),
    ("mound-density-inf", {"mound.density": float("inf")}, ("mound.density = inf",)),
    ("mound-porosity-zero", {"mound.porosity": 0.0}, ("mound.porosity = 0.0",)),
    ("mound-porosity-above-one", {"mound.porosity": 1.3}, ("mound.porosity = 1.3",)),
    ("mound-porosity-string", {"mound.porosity": "0.38"}, ("mound.porosity = '0.38'",)),
    # fluid, morison, porous
    ("fluid-density-huge", {"fluid.density": 1e6}, ("fluid.density = 1000000.0",)),
    ("fluid-density-zero", {"fluid.density": 0.0}, ("fluid.density = 0.0",)),
    ("fluid-viscosity-negative", {"fluid.viscosity": -1e-6}, ("fluid.viscosity = -1e-06",)),
    ("fluid-air-density-huge", {"fluid.air_density": 2000.0}, ("fluid.air_density = 2000.0",)),
    ("morison-drag-zero", {"morison.drag": 0.0}, ("morison.drag = 0.0",)),
    ("morison-drag-inf", {"morison.drag": float("inf")}, ("morison.drag = inf",)),
    ("morison-inertia-negative", {"morison.inertia": -1.0}, ("morison.inertia = -1.0",)),
    ("morison-lift-string", {"morison.lift": "0"}, ("morison.lift = '0'",)),
    ("porous-law-unknown", {"porous.law": "darcy"}, ("porous.law = 'darcy'",)),
    ("porous-a-zero", {"porous.a": 0.0}, ("porous.a = 0.0",)),
    ("porous-d50-negative", {"porous.d50": -0.01}, ("porous.d50 = -0.01",)),
    # contact
    ("contact-stiffness-inf", {"contact.stiffness": float("inf")}, ("contact.stiffness = inf", "finite")),
    ("contact-stiffness-zero", {"contact.stiffness": 0.0}, ("contact.stiffness = 0.0",)),
    ("contact-stiffness-string", {"contact.stiffness": "1e4"}, ("contact.stiffness = '1e4'",)),
    ("contact-ratio-zero", {"contact.stiffness_ratio": 0.0}, ("contact.stiffness_ratio = 0.0",)),
    ("contact-restitution-zero", {"contact.restitution": 0.0}, ("contact.restitution = 0.0",)),
    ("contact-restitution-above-one", {"contact.restitution": 1.5}, ("contact.restitution = 1.5",)),
    ("contact-friction-90", {"contact.friction_angle": 90.0}, ("contact.friction_angle = 90.0",)),
    ("contact-rolling-negative", {"contact.rolling_friction": -0.1}, ("contact.rolling_friction = -0.1",)),
    ("contact-timestep-unstable", {"contact.timestep": 1e-3}, ("contact.timestep = 0.001 s is above the stable",)),
    ("contact-timestep-word", {"contact.timestep": "fast"}, ("contact.timestep = 'fast'",)),
    ("contact-timestep-tiny", {"contact.timestep": 1e-9}, ("estimated hours", "resources.hours_limit")),
    # monte carlo
    ("mc-enabled-yes", {"monte_carlo.enabled": "yes"}, ("monte_carlo.enabled = 'yes'", "valid boolean")),
    ("mc-enabled-one", {"monte_carlo.enabled": 1}, ("monte_carlo.enabled = 1", "valid boolean")),
    ("mc-spread-large", {"monte_carlo.stiffness_spread": 0.4}, ("monte_carlo.stiffness_spread = 0.4",)),
    ("mc-classes-300", {"monte_carlo.classes": 300}, ("monte_carlo.classes = 300",)),
    ("mc-classes-zero", {"monte_carlo.classes": 0}, ("monte_carlo.classes = 0",)),
    ("mc-seed-negative", {"monte_carlo.seed": -1}, ("monte_carlo.seed = -1",)),
    # stages
    ("stages-count-true", {"stages.count": True}, ("stages.count = True", "valid integer")),
    ("stages-count-zero", {"stages.count": 0}, ("stages.count = 0",)),
    ("stages-count-million", {"stages.count": 10**6}, ("stages.count = 1000000",)),
    ("stages-count-float", {"stages.count": 2.0}, ("stages.count = 2.0", "valid integer")),
    ("stages-duration-negative", {"stages.duration": -4.0}, ("stages.duration = -4.0",)),
    ("stages-duration-list", {"stages.duration": [1.0, 2.0, 3.0]}, ("duration has 3 values but count = 2",)),
    ("stages-duration-inf", {"stages.duration": float("inf")}, ("stages.duration = inf",)),
    ("stages-wave-duration-zero", {"stages.wave_duration": 0.0}, ("stages.wave_duration = 0.0",)),
    ("stages-export-tiny", {"stages.export_interval": 1e-7}, ("stages.export_interval = 1e-07", "_limit")),
    ("stages-export-long", {"stages.export_interval": 100.0}, ("stages.export_interval = 100.0 s must be <= half",)),
    ("stages-output-zero", {"stages.output_interval": 0.0}, ("stages.output_interval = 0.0",)),
    ("stages-output-tiny", {"stages.output_interval": 1e-6}, ("stages.output_interval = 1e-06", "_limit")),
    ("stages-coupling-zero", {"stages.coupling_interval": 0}, ("stages.coupling_interval = 0",)),
    # storms of distinct waves
    ("storm-zero-waves", {"stages.duration": DELETE, "stages.number_of_waves": 0}, ("stages.number_of_waves = 0",)),
    ("storm-ten-million-waves", {"stages.duration": DELETE, "stages.number_of_waves": 10**7},
     ("stages.number_of_waves = 10000000", "less than or equal to 100000")),
    ("storm-too-long-for-the-machine", {"waves.spectrum": "jonswap", "waves.record_length": 40.0,
                                        "stages.duration": DELETE, "stages.wave_duration": DELETE,
                                        "stages.number_of_waves": 90000},
     ("estimated disk", "15628 wave runs", "resources.disk_limit")),
    ("storm-sea-not-whole-frames", {"waves.spectrum": "jonswap", "waves.record_length": 40.01,
                                    "stages.wave_duration": DELETE},
     ("must divide waves.record_length = 40.01 s",)),
    ("storm-wave-run-short-of-a-sea", {"waves.spectrum": "jonswap", "waves.record_length": 40.0,
                                       "stages.wave_duration": 40.0},
     ("stages.wave_duration = 40 s is too short", "record_length T_R = 40.0 s", "wave_duration >=")),
    ("stages-coupling-float", {"stages.coupling_interval": 1.5}, ("stages.coupling_interval = 1.5",)),
    # resources
    ("ranks-beyond-cores", {"resources.openfoam_ranks": 64}, ("openfoam_ranks = 64 is more than the",)),
    ("ranks-zero", {"resources.liggghts_ranks": 0}, ("resources.liggghts_ranks = 0",)),
    ("paired-ranks-beyond-cores", {"resources.paired_openfoam_ranks": 64}, ("paired_openfoam_ranks = 64 is more than the",)),
    ("paired-ranks-zero", {"resources.paired_openfoam_ranks": 0}, ("resources.paired_openfoam_ranks = 0",)),
    ("ranks-string", {"resources.openfoam_ranks": "2"}, ("resources.openfoam_ranks = '2'",)),
    ("ranks-beyond-run-cores", {"resources.cores": 1, "resources.openfoam_ranks": 2},
     ("openfoam_ranks = 2 is more than resources.cores = 1",)),
    ("cores-beyond-machine", {"resources.cores": 4096}, ("resources.cores = 4096",)),
    ("memory-limit-zero", {"resources.memory_limit": 0.0}, ("resources.memory_limit = 0.0",)),
    ("memory-limit-low", {"resources.memory_limit": 0.001}, ("estimated memory", "resources.memory_limit = 0.001")),
]


STARTS = ()
"""The outcome of a command line that runs: past every check, to its first solver process."""
# (id, case changes, `vofdem run` options after CASE (RUN: the run folder), fragments the message must hold, or STARTS)
COMMANDS: list[tuple[str, dict, list[str], tuple[str, ...]]] = [
    ("coefficients-random-without-monte-carlo", {"monte_carlo.enabled": False, "monte_carlo.shared_mound": False},
     ["--out", "RUN", "--coefficients", "random"], ("--coefficients random", "monte_carlo.enabled = false")),
    ("coefficients-unknown", {}, ["--out", "RUN", "--coefficients", "all"], ("--coefficients = 'all'", "allowed are")),
    ("scheduler-and-slurm", {}, ["--out", "RUN", "--scheduler", "tcp://127.0.0.1:1", "--slurm"],
     ("--scheduler and --slurm exclude each other",)),
    ("workers-zero", {}, ["--out", "RUN", "--workers", "0"], ("--workers", "greater than or equal to 1")),
    # OpenFOAM refuses a space in its case's path: the solvers get a link without one (the whole chain runs into
    # such a folder in tests/pipeline/test_pipeline.py)
    ("out-with-a-space", {}, ["--out", "my runs/RUN"], STARTS),
]


def write_case(path: Path, changes: dict) -> Path:
    data = copy.deepcopy(BASE)
    for name, value in changes.items():
        *section, key = name.split(".")
        target = data.setdefault(section[0], {}) if section else data
        if value is DELETE:
            del target[key]
        else:
            target[key] = value
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(tomli_w.dumps(data))
    return path


def test_the_table_is_large() -> None:
    assert len(BAD) >= 60
    assert len({row[0] for row in BAD}) == len(BAD)


def test_the_base_case_is_accepted(tmp_path: Path) -> None:
    result = runner.invoke(app, ["validate", str(write_case(tmp_path / "case.toml", {}))])
    assert result.exit_code == 0, result.output


@pytest.mark.parametrize(("changes", "fragments"), [row[1:] for row in BAD], ids=[row[0] for row in BAD])
def test_bad_input_is_refused_before_anything_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                   changes: dict, fragments: tuple[str, ...]) -> None:
    def no_process(*args, **kwargs):
        raise AssertionError(f"a process was started: {args[:1]}")

    monkeypatch.setattr(subprocess, "Popen", no_process)
    monkeypatch.chdir(tmp_path)
    case = write_case(tmp_path / "case" / "case.toml", changes)
    result = runner.invoke(app, ["run", str(case), "--out", str(tmp_path / "run")])
    text = " ".join(result.output.split())
    assert result.exit_code == 2, text
    assert "Traceback" not in text
    for fragment in fragments:
        assert " ".join(fragment.split()) in text, text
    assert not (tmp_path / "run").exists() and not (tmp_path / "runs").exists()


@pytest.mark.parametrize(("changes", "options", "outcome"), [row[1:] for row in COMMANDS], ids=[row[0] for row in COMMANDS])
def test_bad_command_lines_are_refused_before_anything_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                            changes: dict, options: list[str],
                                                            outcome: tuple[str, ...]) -> None:
    class Started(Exception):
        pass

    def first_process(*args, **kwargs):
        raise Started

    monkeypatch.setattr(subprocess, "Popen", first_process)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))  # the log of the first process's "crash"
    monkeypatch.chdir(tmp_path)
    case = write_case(tmp_path / "case" / "case.toml", changes)
    run = tmp_path / "run"
    result = runner.invoke(app, ["run", str(case), *(o.replace("RUN", str(run)) for o in options)])
    text = " ".join(result.output.split())
    assert "Traceback" not in text
    if outcome is STARTS:
        assert isinstance(result.exception, SystemExit) and "unexpected Started" in text, text
        return
    assert result.exit_code == 2, text
    for fragment in outcome:
        assert fragment in text, text
    assert not run.exists() and not (tmp_path / "runs").exists()


@pytest.mark.parametrize("row", ["name-traversal", "contact-stiffness-inf", "mc-enabled-yes", "flume-dx-tiny"])
def test_real_process_refuses_without_traceback(tmp_path: Path, row: str) -> None:
    changes, fragments = next(r[1:] for r in BAD if r[0] == row)
    case = write_case(tmp_path / "case" / "case.toml", changes)
    proc = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(case), "--out", str(tmp_path / "run")],
                          capture_output=True, text=True, cwd=tmp_path, timeout=120)
    text = " ".join((proc.stdout + proc.stderr).split())
    assert proc.returncode == 2, text
    assert "Traceback" not in text and fragments[0] in text
    assert not (tmp_path / "run").exists()
