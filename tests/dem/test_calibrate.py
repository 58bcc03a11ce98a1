"""vofdem calibrate: the pile's geometry and measurement (pure), the case file it writes, and a real two-trial run."""

import math

import numpy as np
import pytest
from typer.testing import CliRunner

from orchestrator.case.config import load_case, parse_case
from orchestrator.cli import app
from orchestrator.coupling import forces
from orchestrator.coupling.bodies import LONE, Bodies
from orchestrator.coupling.particles import FLAG_FIXED, FLAG_MOUND, ParticleState
from orchestrator.coupling.profile import nominal_diameter
from orchestrator.dem import calibrate as cal
from orchestrator.dem.mound import stone_radii
from orchestrator.dem.placement import stone_rows
from tests.case.test_config import write_case
from tests.dem.test_mound import small_case

runner = CliRunner()


def test_pile_holds_every_stone_of_a_scaled_gradation_in_its_rows():
    case = small_case()
    pile = cal.pile_case(case, stones=40)
    assert [g.count for g in pile.mound.gradation] == [20, 20]  # the case's proportions
    assert [g.count for g in cal.pile_case(case, stones=240).mound.gradation] == [120, 120]  # more than the case
    assert not pile.monte_carlo.enabled and pile.resources.liggghts_ranks == 1
    rows = stone_rows(pile.mound, stone_radii(pile))
    trapezoid = pile.mound.trapezoid
    assert rows[:, 2].max() + 0.02 <= trapezoid.base + trapezoid.height  # nothing falls from above the pile
    assert trapezoid.offshore_slope == trapezoid.onshore_slope == cal.PILE_SLOPE
    assert 0.0 < trapezoid.toe and trapezoid.heel < pile.flume.length
    # the bed spans the flume: a pile that slumps to 15 deg stays on it
    assert pile.mound.bed_count * 2 * pile.mound.bed_radius > 0.9 * pile.flume.length


def _hexagonal_pile(rows: int, r: float, base: float) -> ParticleState:
    """Equal discs in hexagonal rows, each row one shorter than the one below: flanks at 60 deg."""
    centres = [(2 * r * i + r * k + r, base + r + math.sqrt(3) * r * k) for k in range(rows) for i in range(rows - k)]
    bed = [(2 * r * i + r, base - r) for i in range(2 * rows + 2)]
    xz = np.array(bed + centres)
    n = len(xz)
    x = np.column_stack([xz[:, 0], np.zeros(n), xz[:, 1]])
    flag = np.r_[np.full(len(bed), FLAG_FIXED), np.full(len(centres), FLAG_MOUND)]
    return ParticleState(np.arange(1, n + 1), x, np.zeros((n, 3)), np.zeros((n, 3)), np.full(n, r),
                         np.ones(n, np.int32), flag)


def test_triangle_fit_of_an_asymmetric_pile_with_a_runout():
    x = np.linspace(-1.0, 1.0, 801)
    h = np.clip(np.where(x < 0.1, 0.4 - (0.1 - x) * np.tan(np.radians(35)), 0.4 - (x - 0.1) * np.tan(np.radians(40))), 0, None)
    h[(x > 0.8) & (x < 0.84)] = 0.03  # one stone run out beyond the toe
    xc, height, off, on = cal.triangle_fit(x, h)
    assert (xc, height) == pytest.approx((0.1, 0.4), abs=1e-6)
    assert (off, on) == pytest.approx((35.0, 40.0), abs=1e-6)


def test_a_hexagonal_pile_measures_60_degrees_and_the_hexagonal_packing():
    pile = cal.pile_case(small_case())
    state = _hexagonal_pile(rows=30, r=0.01, base=pile.mound.bed_top)
    off, on, height, packing = cal.measure_pile(state, pile)
    assert off == pytest.approx(60.0, abs=1.0) and on == pytest.approx(60.0, abs=1.0)
    assert height == pytest.approx(2 * 0.01 + math.sqrt(3) * 0.01 * 29, rel=1e-6)
    assert packing == pytest.approx(math.pi / (2 * math.sqrt(3)), rel=0.03)


def test_a_pile_of_clumps_counts_their_overlaps_once():
    """Every disc of the hexagonal pile doubled into a clump of two coincident spheres: the packing stays hexagonal
    when the clumps are given, and doubles when they are not."""
    pile = cal.pile_case(small_case())
    single = _hexagonal_pile(rows=12, r=0.01, base=pile.mound.bed_top)
    fixed = single.fixed_count
    rows = np.r_[np.arange(fixed), np.repeat(np.arange(fixed, single.count), 2)]
    n = rows.size
    twins = ParticleState(np.arange(1, n + 1), single.x[rows], single.v[rows], single.omega[rows], single.radius[rows],
                          single.type[rows], single.flag[rows])
    stones = (n - fixed) // 2
    body = np.r_[np.full(fixed, LONE), np.repeat(np.arange(stones), 2)]
    # each clump of the volume of its sphere, at its centre: the same stones, so the same D_n50 and profile
    weights = np.r_[np.zeros(fixed), np.full(n - fixed, 0.5)]
    bodies = Bodies(body, weights, 4 / 3 * np.pi * single.radius[fixed:] ** 3, single.x[fixed:, ::2],
                    np.zeros((stones, 3, 3)), np.zeros((stones, 1)), np.zeros((stones, 2), dtype=int), np.zeros(stones))
    expected = cal.measure_pile(single, pile)[3]
    assert cal.measure_pile(twins, pile, bodies)[3] == pytest.approx(expected, rel=1e-9)
    assert cal.measure_pile(twins, pile)[3] == pytest.approx(2 * expected, rel=1e-9)


def _calibration():
    trial = cal.Trial(0.42, 33.0, 39.5, 39.0, 40.0, 0.3, 0.8, True)
    return cal.Calibration(40.0, None, trial, (trial,))


def _small_case_file(folder):
    data = small_case().model_dump(exclude_none=True)
    return write_case(folder, {"name": "small", **{k: data[k] for k in ("flume", "waves", "mound", "stages")}})


def test_the_calibrated_case_is_a_new_valid_file_and_nothing_is_overwritten(tmp_path):
    source = _small_case_file(tmp_path)
    out = cal.write_calibrated_case(source, tmp_path / "calibrated.toml", _calibration())
    written = load_case(out)
    assert (written.contact.rolling_friction, written.contact.friction_angle) == (0.42, 33.0)
    assert written.mound == load_case(source).mound and written.name == "small-calibrated"
    assert "angle of repose 40 deg" in out.read_text() and "0.4200, 33.00 -> 39.50" in out.read_text()
    before = source.read_text()
    with pytest.raises(FileExistsError):
        cal.write_calibrated_case(source, source, _calibration())
    assert source.read_text() == before
    assert cal.default_output(tmp_path) == tmp_path / "calibrated.toml"
    assert cal.default_output(source.with_name("x.toml")) == tmp_path / "x-calibrated.toml"


def test_cli_refuses_an_existing_output_and_bad_targets_before_any_pile(tmp_path):
    source = _small_case_file(tmp_path)
    (tmp_path / "taken.toml").write_text("")
    result = runner.invoke(app, ["calibrate", str(source), "--out", str(tmp_path / "taken.toml")])
    assert result.exit_code == 2 and "never overwritten" in result.output
    result = runner.invoke(app, ["calibrate", str(source), "--out", str(tmp_path / "new.toml"), "--angle", "95"])
    assert result.exit_code == 2 and "(0, 90)" in result.output
    assert not (tmp_path / "new.toml").exists()


@pytest.mark.slow
def test_two_real_trials_bracket_the_rolling_resistance(tmp_path):
    case = small_case(enabled=False)
    seen = []
    result = cal.calibrate(case, target_angle=30.0, trials=2, workdir=tmp_path, stones=60, on_trial=seen.append)
    assert len(result.trials) == 2 and seen == list(result.trials)
    assert result.best in result.trials
    assert result.best.angle == min((t.angle for t in result.trials), key=lambda a: abs(a - 30.0))
    for t in result.trials:
        assert 5.0 < t.angle < 70.0 and 0.5 < t.packing < 0.95 and t.settled
        assert cal.ROLLING_BOUNDS[0] <= t.rolling_friction <= cal.ROLLING_BOUNDS[1]
    # more rolling resistance, a steeper pile -- up to the piles' scatter: a 60-stone pile's angle scatters by
    # a few degrees (measured: 35.72 deg at the higher mu_r against 35.79 at the lower one in one CI run)
    low, high = sorted(result.trials, key=lambda t: t.rolling_friction)
    assert high.angle > low.angle - 3.0


def test_threshold_sets_the_rolling_resistance_by_the_moment_balance():
    case = small_case(enabled=False)
    centre = cal.threshold_rolling_resistance(case, forces.IZBASH_CENTRE)
    embedded = cal.threshold_rolling_resistance(case, forces.IZBASH_EMBEDDED)
    assert 0.0 < centre < embedded
    dn50 = nominal_diameter(stone_radii(case))
    radius = 0.5 * dn50 / (np.pi / 6) ** (1 / 3)
    speed = forces.pivot_threshold(radius, radius, case.mound.density, case.fluid.density, case.morison.drag,
                                   case.morison.lift, centre)
    assert speed == pytest.approx(forces.izbash_speed(forces.IZBASH_CENTRE, dn50, case.mound.density,
                                                      case.fluid.density), rel=1e-5)


def test_cli_refuses_a_threshold_out_of_range_before_any_pile(tmp_path):
    source = _small_case_file(tmp_path)
    for value, message in (("0", "(0, 2]"), ("0.5", "frictionless pivot")):
        result = runner.invoke(app, ["calibrate", str(source), "--out", str(tmp_path / "new.toml"),
                                     "--threshold", value])
        assert result.exit_code == 2 and "--threshold" in result.output and message in result.output
    assert not (tmp_path / "new.toml").exists()


@pytest.mark.slow
def test_a_mound_of_clumps_is_fitted_to_the_angle_and_the_threshold_at_once(tmp_path):
    data = small_case(enabled=False).model_dump(mode="json")
    data["mound"].update(shape="clump", gradation=[{"radius": 0.012, "count": 40}])
    case = parse_case(data)
    result = cal.calibrate(case, target_angle=40.0, trials=3, workdir=tmp_path, stones=40,
                           threshold=forces.IZBASH_CENTRE)
    first, rolling, friction = result.trials
    # Nelder-Mead's first simplex: the rolling resistance raised by 0.5, then the friction angle by 15 deg
    assert rolling.rolling_friction == pytest.approx(first.rolling_friction + 0.5)
    assert friction.friction_angle == pytest.approx(first.friction_angle + 15.0)
    # the clump's threshold is measured in every trial; a laid clump holding past its tipping balance slides out,
    # so more friction holds it longer (measured: C 1.07 at 20 deg, 1.27 at 30, 1.37 at 50, mu_r 0.5)
    assert all(0.5 < t.threshold < 2.0 for t in result.trials)
    assert friction.threshold > first.threshold + 0.03
    cost = [((t.angle - 40.0) / cal.ANGLE_SCALE) ** 2 + ((t.threshold - forces.IZBASH_CENTRE) / cal.THRESHOLD_SCALE)
            ** 2 for t in result.trials]
    assert result.best is result.trials[int(np.argmin(cost))]
    assert result.threshold_error == pytest.approx(result.best.threshold - forces.IZBASH_CENTRE)
    written = cal.write_calibrated_case(_small_case_file(tmp_path), tmp_path / "new.toml", result)
    assert f"C {result.best.threshold:.3f}" in written.read_text()


@pytest.mark.slow
def test_a_threshold_calibration_fits_the_friction_alone(tmp_path):
    case = small_case(enabled=False)
    result = cal.calibrate(case, target_angle=30.0, friction=True, trials=2, workdir=tmp_path, stones=60,
                           threshold=forces.IZBASH_CENTRE)
    mu_r = cal.threshold_rolling_resistance(case, forces.IZBASH_CENTRE)
    assert len(result.trials) == 2 and result.threshold == forces.IZBASH_CENTRE
    assert all(t.rolling_friction == mu_r for t in result.trials)
    assert len({t.friction_angle for t in result.trials}) == 2
    assert all(cal.FRICTION_BOUNDS[0] <= t.friction_angle <= cal.FRICTION_BOUNDS[1] for t in result.trials)


def test_the_first_simplex_turns_the_friction_down_near_its_bound(monkeypatch):
    """A friction angle within 15 deg of the bound starts the fit downwards: a vertex clipped onto the bound would
    leave the simplex flat in friction (the optimiser's set-up alone: the piles are replaced by a smooth surface)."""
    case = small_case(enabled=False)
    case = case.model_copy(update={"contact": case.contact.model_copy(update={"friction_angle": 52.71})})

    def pile(case, rolling, friction, folder, stones):
        angle = 20.0 + 20.0 * rolling + 0.2 * friction
        return cal.Trial(rolling, friction, angle, angle, angle, 0.1, 0.85, True)

    monkeypatch.setattr(cal, "run_trial", pile)
    result = cal.calibrate(case, target_angle=40.0, friction=True, trials=3)
    assert [t.friction_angle for t in result.trials] == pytest.approx([52.71, 52.71, 37.71])
