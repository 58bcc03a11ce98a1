"""Every bad-input rule of the case file: exit status and message text of `vofdem validate`."""

from __future__ import annotations

import copy
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
import tomli_w
from typer.testing import CliRunner

from orchestrator.case.config import CaseError, load_case
from orchestrator.cli import app

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = sorted(p.parent for p in (ROOT / "cases").glob("*/case.toml"))
BASE = tomllib.loads((ROOT / "tests" / "data" / "regular.toml").read_text())
runner = CliRunner()


def write_case(tmp_path: Path, data: dict) -> Path:
    path = tmp_path / "case.toml"
    path.write_text(tomli_w.dumps(data))
    return path


def edited(**changes) -> dict:
    """BASE with `section__key=value` changes; value None deletes the key."""
    data = copy.deepcopy(BASE)
    for name, value in changes.items():
        section, key = name.split("__")
        if value is None:
            del data[section][key]
        else:
            data[section][key] = value
    return data


def refused(tmp_path: Path, data: dict, *fragments: str) -> str:
    result = runner.invoke(app, ["validate", str(write_case(tmp_path, data))])
    text = " ".join(result.output.split())
    assert result.exit_code == 2, text
    assert "Traceback" not in text
    for fragment in fragments:
        assert fragment in text, text
    return text


@pytest.mark.parametrize("case_dir", SHIPPED, ids=[p.name for p in SHIPPED])
def test_shipped_cases_validate(case_dir: Path) -> None:
    result = runner.invoke(app, ["validate", str(case_dir / "case.toml")])
    assert result.exit_code == 0, result.output
    assert "valid" in result.output


def test_round_trip_of_the_base_case(tmp_path: Path) -> None:
    assert load_case(write_case(tmp_path, BASE)) == load_case(ROOT / "tests" / "data" / "regular.toml")


def test_auto_resolution_follows_the_shortest_and_lowest_stage_waves() -> None:
    from orchestrator.case.config import parse_case
    from orchestrator.case.limits import CELLS_PER_WAVE_HEIGHT, CELLS_PER_WAVELENGTH
    from orchestrator.physics import relations

    data = edited(flume__dx=None, flume__dz="auto")
    data["stages"]["waves"] = [{}, {"height": 0.15, "period": 1.8}]
    case = parse_case(data)
    depth = case.flume.depth
    assert case.flume.dx == pytest.approx(relations.wavelength(1.8, depth) / CELLS_PER_WAVELENGTH)
    assert case.flume.dz == pytest.approx(0.15 / CELLS_PER_WAVE_HEIGHT)
    assert parse_case(case.model_dump(mode="json")) == case             # resolved.json reads back as the same case
    assert parse_case(edited(flume__dz="auto")).flume.dx == BASE["flume"]["dx"]   # a value given is kept


def test_auto_courant_number_is_the_smaller_one_for_a_stage_above_the_ursell_limit() -> None:
    from orchestrator.case.config import parse_case
    from orchestrator.case.limits import COURANT, COURANT_NONLINEAR, COURANT_URSELL
    from orchestrator.physics import relations

    depth = BASE["flume"]["depth"]
    low, high = {"height": 0.1, "period": 1.2}, {"height": 0.2, "period": 2.0}
    assert relations.ursell(low["height"], low["period"], depth) < COURANT_URSELL
    assert relations.ursell(high["height"], high["period"], depth) > COURANT_URSELL

    def courant(*stages: dict, **flume: object) -> float:
        data = edited(flume__dx="auto", flume__dz="auto", **{f"flume__{k}": v for k, v in flume.items()})
        data["waves"].update(stages[0])
        data["stages"]["waves"] = [{}, *stages[1:]]
        case = parse_case(data)
        assert parse_case(case.model_dump(mode="json")) == case          # resolved.json holds the number
        return case.flume.courant

    assert courant(low, low, courant="auto") == COURANT
    assert courant(low, high, courant="auto") == COURANT_NONLINEAR       # any stage above the limit
    assert courant(low, high, courant=None) == COURANT_NONLINEAR         # absent is "auto"
    assert courant(low, high, courant=0.3) == 0.3                        # a value given is kept


def test_the_propagation_check_judges_a_wave_by_the_matrix_rows_either_side_of_its_kh() -> None:
    from orchestrator.case.limits import PROPAGATION_LOSS, propagation_loss

    for setting, tables in PROPAGATION_LOSS.items():
        for cells, table in tables.items():
            def worst(*kh: float) -> float:
                return max(loss for (k, _), loss in table.items() if k in kh)

            assert propagation_loss(0.7, cells, setting) == worst(0.5, 1.0)     # between rows: both, every steepness
            assert propagation_loss(1.0, cells, setting) == worst(1.0)          # on a row
            assert propagation_loss(3.0, cells, setting) == worst(2.0)          # beyond the matrix: its end row
            assert propagation_loss(0.2, cells, setting) == worst(0.5)
    # the same six waves at each resolution, psi and Courant number
    assert len({frozenset(t) for tables in PROPAGATION_LOSS.values() for t in tables.values()}) == 1


@pytest.mark.parametrize("courant, cells, toe, fragments", [
    (0.5, 60, 2.5, ["need dx <= L / 80"]),                                   # coarser than the matrix measured
    (0.5, 100, 4.5, ["need dx <= L / 120", "or flume.courant = 0.2"]),       # enough for a toe near the inlet
    (0.5, 120, 10.0, ["must stand within"]),                                 # no measured resolution keeps it
    (0.2, 60, 2.5, ["measured nothing coarser than 80", "need dx <= L / 80"]),
    (0.2, 80, 20.0, ["must stand within"]),
])
def test_a_flume_that_loses_the_wave_before_the_mound_is_refused(tmp_path: Path, courant, cells, toe,
                                                                 fragments) -> None:
    from orchestrator.physics import relations

    length = relations.wavelength(BASE["waves"]["period"], BASE["flume"]["depth"])
    data = edited(flume__dx=length / cells, flume__length=toe + 5.0, flume__courant=courant, mound__toe=toe,
                  stages__wave_duration=20.0)
    text = refused(tmp_path, data, "flume.dx", "too coarse", "cells per wavelength", f"Courant {courant:g}",
                   *fragments)
    assert "check_propagation" in text
    data["flume"]["check_propagation"] = False
    assert load_case(write_case(tmp_path, data)).flume.dx == pytest.approx(length / cells)


@pytest.mark.parametrize("setting", [{"flume__courant": 0.3}, {"flume__crank_nicolson": 0.5}])
def test_a_setting_the_matrix_did_not_measure_is_not_judged(tmp_path: Path, setting) -> None:
    from orchestrator.physics import relations

    length = relations.wavelength(BASE["waves"]["period"], BASE["flume"]["depth"])
    case = load_case(write_case(tmp_path, edited(flume__dx=length / 60, **setting)))
    assert case.flume.dx == pytest.approx(length / 60)
    key, value = next(iter(setting.items()))
    assert f"{key.replace('__', '.')} = {value:g}" in case.unjudged_propagation     # vofdem run warns with it
    assert "psi = 0.3 at Courant 0.2" in case.unjudged_propagation
    assert load_case(ROOT / "cases" / "demo").unjudged_propagation is None                      # judged
    assert load_case(ROOT / "cases" / "kim2008").unjudged_propagation is None                   # turned off


def test_cells_faster_than_the_matrix_measured_are_not_judged(tmp_path: Path) -> None:
    from orchestrator.case.limits import CELL_COURANT_RATIO

    limit = CELL_COURANT_RATIO * BASE["flume"]["courant"]
    assert load_case(write_case(tmp_path, edited(flume__cell_courant=limit))).unjudged_propagation is None
    case = load_case(write_case(tmp_path, edited(flume__cell_courant=limit + 0.01)))
    assert (f"flume.cell_courant = {limit + 0.01:g} is above {CELL_COURANT_RATIO:g} x flume.courant = "
            f"{BASE['flume']['courant']:g}") in case.unjudged_propagation


def test_missing_key(tmp_path: Path) -> None:
    refused(tmp_path, edited(flume__depth=None), "flume.depth: missing")


def test_unknown_key(tmp_path: Path) -> None:
    refused(tmp_path, edited(waves__heigth=0.1), "waves.heigth: unknown key")


def test_wrong_type(tmp_path: Path) -> None:
    refused(tmp_path, edited(flume__dx="fine"), "flume.dx = 'fine'", "valid number")


@pytest.mark.parametrize("field", ["flume__length", "flume__dx", "waves__period", "mound__bed_radius"])
def test_non_positive_sizes(tmp_path: Path, field: str) -> None:
    refused(tmp_path, edited(**{field: -0.5}), f"{field.replace('__', '.')} = -0.5", "greater than 0")


@pytest.mark.parametrize("value", [0.0, 1.0, 1.3])
def test_porosity_outside_unit_interval(tmp_path: Path, value: float) -> None:
    refused(tmp_path, edited(mound__porosity=value), f"mound.porosity = {value}")


@pytest.mark.parametrize("value", [0.0, 90.0, 120.0])
def test_friction_angle_outside_0_90(tmp_path: Path, value: float) -> None:
    refused(tmp_path, edited(contact__friction_angle=value), f"contact.friction_angle = {value}")


def test_mound_longer_than_flume(tmp_path: Path) -> None:
    refused(tmp_path, edited(mound__toe=4.5), "mound.toe = 4.5 m puts the mound into the sponge", "must lie in [")


def test_the_toe_range_keeps_the_formwork_clear_of_the_wave_maker_and_the_sponge() -> None:
    case = load_case(ROOT / "cases" / "demo")
    trapezoid, flume = case.mound.trapezoid, case.flume
    offshore, onshore = trapezoid.reach(min(g.radius for g in case.mound.gradation))
    # the formwork's lowest sphere: r / sqrt(1 + m^2) out from the toe along the slope's normal, and r beyond
    assert offshore == pytest.approx(0.014 * (1 + 1 / math.hypot(1, 2)))
    low, high = flume.dx + offshore, flume.length - flume.sponge_length - onshore - trapezoid.footprint
    for toe in (low + 1e-9, high - 1e-9):
        assert case.changed("mound", toe=toe).mound.toe == toe
    for toe in (0.999 * low, 1.001 * high):
        with pytest.raises(CaseError, match=r"mound.toe = .* must lie in \["):
            case.changed("mound", toe=toe)


def test_mound_not_submerged(tmp_path: Path) -> None:
    refused(tmp_path, edited(mound__height=0.28), "mound.height = 0.28 m is not submerged", "flume.depth = 0.3")


def test_breaking_waves(tmp_path: Path) -> None:
    refused(tmp_path, edited(waves__height=0.25, flume__dz=0.005), "waves.height = 0.25 m breaks", "Miche")


def test_dem_timestep_above_critical(tmp_path: Path) -> None:
    refused(tmp_path, edited(contact__timestep=1e-3), "contact.timestep = 0.001 s is above the stable limit")


def test_monte_carlo_stiffness_bound_enters_the_timestep_check(tmp_path: Path) -> None:
    limit_constant = load_case(write_case(tmp_path, edited(monte_carlo__enabled=False))).dem_timestep_limit
    dt = 0.9 * limit_constant
    load_case(write_case(tmp_path, edited(monte_carlo__enabled=False, contact__timestep=dt)))
    refused(tmp_path, edited(monte_carlo__enabled=True, monte_carlo__stiffness_spread=0.3, contact__timestep=dt),
            "above the stable limit")


def test_cells_too_coarse_for_wave_height(tmp_path: Path) -> None:
    refused(tmp_path, edited(flume__dz=0.03), "flume.dz = 0.03 m is too coarse", "need >= 8")


def test_not_toml(tmp_path: Path) -> None:
    path = tmp_path / "case.toml"
    path.write_text("this is = = not toml\n")
    result = runner.invoke(app, ["validate", str(path)])
    assert result.exit_code == 2
    assert "not a TOML file" in result.output


def test_stage_durations_must_match_count(tmp_path: Path) -> None:
    refused(tmp_path, edited(stages__duration=[1.0, 2.0, 3.0]), "duration has 3 values but count = 2")


def test_real_process_prints_no_traceback(tmp_path: Path) -> None:
    path = write_case(tmp_path, edited(mound__porosity=1.5))
    proc = subprocess.run([sys.executable, "-m", "orchestrator", "validate", str(path)],
                          capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 2
    assert "mound.porosity = 1.5" in proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout


def test_stages_counted_in_waves(tmp_path: Path) -> None:
    from orchestrator.case.config import parse_case

    case = parse_case(edited(stages__duration=None, stages__number_of_waves=[3, 500]))
    assert case.stage_durations == (3 * case.waves.period, 500 * case.waves.period)
    # the wave run is the record (a few periods of full waves), not the storm
    assert case.wave_time == case.stages.wave_duration
    long = parse_case(edited(stages__duration=None, stages__number_of_waves=500, stages__wave_duration=None))
    assert long.wave_time < 20 * long.waves.period
    refused(tmp_path, edited(stages__number_of_waves=10), "either duration (s) or number_of_waves, not both")
    refused(tmp_path, edited(stages__duration=None), "not neither")
    refused(tmp_path, edited(stages__duration=None, stages__number_of_waves=[1, 2, 3]),
            "number_of_waves has 3 values but count = 2")
    refused(tmp_path, edited(stages__rebuild="sometimes"), "stages.rebuild")
    refused(tmp_path, edited(stages__porosity_tolerance=0.0), "stages.porosity_tolerance")


def test_stage_waves_override_the_waves_of_their_stage(tmp_path: Path) -> None:
    # the demo's dx gives the 1.6 s wave 63 cells per wavelength: the propagation check's, not this test's
    data = edited(stages__waves=[{}, {"height": 0.1, "period": 1.6}], flume__check_propagation=False)
    case = load_case(write_case(tmp_path, data))
    assert case.stage_waves(0) == case.waves
    second = case.for_stage(1).waves
    assert (second.height, second.period, second.ramp_time) == (0.1, 1.6, case.waves.ramp_time)


def test_stage_waves_need_one_entry_per_stage(tmp_path: Path) -> None:
    refused(tmp_path, edited(stages__waves=[{"height": 0.1}]), "waves has 1 entries but count = 2")


def test_each_stage_wave_is_checked(tmp_path: Path) -> None:
    refused(tmp_path, edited(stages__waves=[{}, {"height": 0.3}]), "stages.waves[1].height = 0.3 m breaks", "Miche")
    refused(tmp_path, edited(stages__waves=[{}, {"heigth": 0.1}]), "stages.waves.1.heigth: unknown key")


def test_stages_in_waves_take_each_stage_period_and_adaptive_takes_one_wave_condition(tmp_path: Path) -> None:
    from orchestrator.case.config import parse_case

    case = parse_case(edited(stages__duration=None, stages__number_of_waves=10, flume__check_propagation=False,
                             stages__waves=[{}, {"height": 0.1, "period": 1.6}]))
    assert case.stage_durations == pytest.approx((10 * case.waves.period, 16.0))
    refused(tmp_path, edited(stages__rebuild="adaptive", stages__waves=[{}, {"height": 0.1}]),
            "per-stage [[stages.waves]] are for fixed stages")
