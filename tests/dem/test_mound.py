"""The incipient mound: geometry helpers (pure) and a real build + wave stage + restart (LIGGGHTS)."""

import json
import math

import numpy as np
import pytest

from dataclasses import replace
from pathlib import Path

from orchestrator.case.config import load_case, parse_case
from orchestrator.case.sections import Mound
from orchestrator.coupling.particles import FLAG_FIXED, FLAG_MOUND, ParticleState
from orchestrator.dem.job import run_dem_stage
from orchestrator.dem.mound import (
    SLOPE_TOLERANCE,
    MoundReport,
    build_mound,
    initial_state,
    measure,
    slope_fit,
    trim,
)
from orchestrator.dem.placement import formwork, regular_bed, stone_rows
from orchestrator.flow.kinematics import Kinematics

CASES = Path(__file__).resolve().parents[2] / "cases"


def small_case(**monte_carlo):
    return parse_case({
        "name": "small",
        "flume": {"length": 2.0, "height": 0.7, "depth": 0.5, "dx": 0.02, "dz": 0.005},
        "waves": {"height": 0.05, "period": 1.5},
        "mound": {"toe": 0.7, "height": 0.12, "crest_width": 0.2, "offshore_slope": 1.5, "onshore_slope": 1.5,
                  "gradation": [{"radius": 0.02, "count": 30}, {"radius": 0.015, "count": 30}],
                  "bed_radius": 0.01, "bed_count": 60, "porosity": 0.38},
        "monte_carlo": {"enabled": True, **monte_carlo},
        "stages": {"duration": 0.2, "wave_duration": 5.0, "output_interval": 0.05, "coupling_interval": 50},
    })


def test_bed_is_regular_touching_rows_under_the_mound():
    mound = small_case().mound.model_copy(update={"bed_layers": 2})
    bed = regular_bed(mound, 2.0)
    assert bed.shape == (60, 3)
    first = bed[bed[:, 2] == bed[:, 2].min()]
    assert np.allclose(np.diff(np.sort(first[:, 0])), 0.02)
    assert bed[:, 2].max() + 0.01 == pytest.approx(mound.bed_top)
    assert bed[:, 0].mean() == pytest.approx(mound.toe + 0.5 * mound.trapezoid.footprint, abs=0.02)
    with pytest.raises(ValueError, match="mound.bed_count"):
        regular_bed(mound, 0.5)


def test_stone_rows_do_not_overlap_and_start_inside_the_trapezoid():
    case = small_case()
    state, classes = initial_state(case)
    stones = state.flag == FLAG_MOUND
    x, r = state.x, state.radius
    d = np.linalg.norm(x[stones, None, :] - x[None, :, :], axis=-1)
    d[np.arange(stones.sum()), np.flatnonzero(stones)] = np.inf  # a stone and itself
    assert np.all(d >= (r[stones, None] + r[None, :]) * (1 - 1e-12))  # fixed spheres may overlap each other
    below_crest = stones & (x[:, 2] - case.mound.bed_top < case.mound.height)
    assert np.all(x[below_crest, 0] >= case.mound.toe)
    assert np.all(x[below_crest, 0] <= case.mound.trapezoid.heel)
    assert np.flatnonzero(state.flag == FLAG_FIXED).max() < np.flatnonzero(stones).min()
    assert classes["class_stiffness"].size == state.type.max()


def test_formwork_touches_the_design_slopes_from_outside():
    case = small_case()
    trapezoid = case.mound.trapezoid
    wall = formwork(trapezoid, 0.015, 0.02, top=trapezoid.base + 2 * trapezoid.height)
    x, z = wall[:, 0], wall[:, 2]
    assert not trapezoid.contains(x, z).any()
    offshore = (x < trapezoid.crest_start) & (z < trapezoid.base + trapezoid.height)
    # distance of the centres from the offshore slope line x = toe + m (z - base): one radius
    m = trapezoid.offshore_slope
    distance = (trapezoid.toe + m * (z[offshore] - trapezoid.base) - x[offshore]) / np.hypot(1.0, m)
    np.testing.assert_allclose(distance, 0.015, rtol=1e-9)
    assert np.all(np.diff(np.sort(x[offshore])) <= 0.5 * 0.015 + 1e-12)  # no gap a stone passes
    assert z.max() == pytest.approx(trapezoid.base + 2 * trapezoid.height)


def test_shaping_takes_the_formwork_away():
    case = small_case()
    state, _ = initial_state(case)
    assert state.fixed_count > case.mound.bed_count
    shaped, _ = trim(state, case.mound, fixed_kept=case.mound.bed_count)
    assert shaped.fixed_count == case.mound.bed_count


def test_slope_fit_of_a_straight_flank():
    x = np.linspace(0.0, 1.0, 101)
    assert slope_fit(x, 0.5 * x, (0.1, 0.4)) == pytest.approx(2.0)
    assert math.isnan(slope_fit(x, 0.5 * x, (0.6, 0.7)))


def _outline_stones(mound: Mound, rng: np.random.Generator, jitter: float) -> ParticleState:
    """Stones of the mound's radius laid along its design slopes and crest, their centres one radius
    inside the surface, scattered by ``jitter`` radii across it: the outline of a mound built exactly."""
    t, r = mound.trapezoid, mound.gradation[0].radius
    corners = [(t.toe, t.base), (t.crest_start, t.base + t.height), (t.crest_end, t.base + t.height),
               (t.heel, t.base)]
    centres = []
    for (x0, z0), (x1, z1) in zip(corners, corners[1:]):
        length = math.hypot(x1 - x0, z1 - z0)
        inward = np.array([z1 - z0, x0 - x1]) / length  # the surface's normal into the mound (x onshore, z up)
        s = np.arange(rng.uniform(0, 2 * r), length, 2.05 * r)
        along = np.column_stack([x0 + s / length * (x1 - x0), z0 + s / length * (z1 - z0)])
        centres.append(along + (r + jitter * r * rng.standard_normal(s.size))[:, None] * inward)
    xz = np.vstack(centres)
    n = xz.shape[0]
    return ParticleState(np.arange(1, n + 1), np.column_stack([xz[:, 0], np.zeros(n), xz[:, 1]]), np.zeros((n, 3)),
                         np.zeros((n, 3)), np.full(n, r), np.ones(n, np.int32), np.full(n, FLAG_MOUND))


@pytest.mark.parametrize("height, offshore, onshore, radius", [(0.22, 2.0, 2.0, 0.015), (0.35, 2.0, 1.5, 0.0175)])
def test_measure_recovers_the_slopes_of_an_outline_laid_in_stones(height, offshore, onshore, radius):
    """The outline fit (z on x between 20 and 80 % of the crest) is unbiased to within 1.5 % on
    mounds of the shipped cases' size (7-10 stones high), their surface stones scattered by 0.3 r."""
    mound = Mound.model_validate({"toe": 1.0, "height": height, "crest_width": 0.2, "offshore_slope": offshore,
                                  "onshore_slope": onshore, "gradation": [{"radius": radius, "count": 10}],
                                  "bed_radius": 0.01, "bed_count": 100, "porosity": 0.38})
    rng = np.random.default_rng(7)
    measured = np.array([measure(_outline_stones(mound, rng, jitter=0.3), mound) for _ in range(20)])
    crest, off, on = measured.T
    assert np.mean(off) / offshore - 1 == pytest.approx(0.0, abs=0.015)
    assert np.mean(on) / onshore - 1 == pytest.approx(0.0, abs=0.015)
    assert np.std(off) / offshore < 0.05 and np.std(on) / onshore < 0.05
    assert np.all(np.abs(crest - height) < radius)  # the stone tops: centres r below, tops on the design crest


def _report(**update) -> MoundReport:
    design = dict(crest_height=0.22, target_height=0.22, crest_error=0.0, offshore_slope=2.0, onshore_slope=2.0,
                  target_offshore_slope=2.0, target_onshore_slope=2.0, offshore_slope_error=0.0,
                  onshore_slope_error=0.0, dn50=0.026, within_design=True, stones_placed=180, stones_trimmed=20,
                  bed_particles=80, formwork_particles=100, lost=0, settle_seconds=3.0, dt=1e-4,
                  largest_radius=0.016, kinetic_energy=1e-7, settled=True, placed_crest_height=0.22,
                  placed_offshore_slope=2.0,
                  placed_onshore_slope=2.0, attempt=1, attempts=1)
    return replace(MoundReport(**design), **update)


def test_design_misses_say_whether_a_slope_slumped_on_release_or_was_placed_off():
    assert _report().design_misses() == [] and _report().design_miss() == 0.0
    slumped = _report(onshore_slope=2.5, onshore_slope_error=0.25, placed_onshore_slope=2.04, attempts=3)
    (miss,) = slumped.design_misses()
    assert miss.startswith("onshore slope 1:2.5 vs design 1:2 (+25 %") and "slumped when released" in miss
    assert "best of 3 placements" in miss and slumped.design_miss() == pytest.approx(0.25 / SLOPE_TOLERANCE)
    placed_off = _report(offshore_slope=2.4, offshore_slope_error=0.2, placed_offshore_slope=2.3)
    (miss,) = placed_off.design_misses()
    assert "1:2.3 already as placed in the formwork" in miss and "slumped" not in miss
    low = _report(crest_height=0.18, crest_error=-0.04)
    assert low.design_misses()[0].startswith("crest 0.1800 m") and low.design_miss() > 1 and low.fills_design
    too_few = _report(crest_height=0.18, crest_error=-0.04, placed_crest_height=0.181)
    assert "too few to fill the design" in too_few.design_misses()[0] and not too_few.fills_design


def test_rows_touch_both_slopes():
    """Each full row below the crest spans the trapezoid: its end stones are within one gap of both slopes
    (rows packed from the offshore end left their slack, up to a stone, along the onshore slope)."""
    case = small_case()
    mound = case.mound
    t = mound.trapezoid
    radii = np.full(60, 0.02)
    rows = stone_rows(mound, radii)
    gap = 0.05 * 0.02
    for z in np.unique(rows[:-1, 2])[:-1]:  # every row but the last, partial one
        x = np.sort(rows[rows[:, 2] == z, 0])
        h = z - t.base
        if h + 0.02 + gap / 2 > t.height:
            continue
        clear_off, clear_on = math.hypot(1, t.offshore_slope), math.hypot(1, t.onshore_slope)
        assert x[0] == pytest.approx(t.toe + t.offshore_slope * h + (0.02 + gap / 2) * clear_off)
        assert x[-1] == pytest.approx(t.heel - t.onshore_slope * h - (0.02 + gap / 2) * clear_on)


def test_trim_removes_stones_above_the_target_surface():
    case = small_case()
    state, _ = initial_state(case)
    trimmed, _ = trim(state, case.mound)
    h = trimmed.x[:, 2] - case.mound.bed_top
    stones = trimmed.flag == FLAG_MOUND
    assert np.all(h[stones] <= case.mound.trapezoid.surface(trimmed.x[stones, 0]))
    assert np.array_equal(trimmed.id, np.arange(1, trimmed.count + 1))
    assert trimmed.count < state.count


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    folder = tmp_path_factory.mktemp("built")
    final, report = build_mound(small_case(), folder / "mound")
    return folder, final, report


@pytest.mark.slow
def test_mound_stands_loses_nothing_and_a_wave_stage_continues_bit_for_bit(built, tmp_path):
    case = small_case()
    mound_dir, final, report = built
    assert report.lost == 0
    assert abs(report.crest_error) <= report.dn50 and report.settled, report
    built = ParticleState.load(final)
    assert built.count == report.bed_particles + report.stones_placed - report.stones_trimmed
    assert built.fixed_count == report.bed_particles and report.formwork_particles > 0  # the formwork is gone
    written = json.loads((mound_dir / "mound" / "mound_report.json").read_text())
    assert written["crest_height"] == report.crest_height
    assert written["within_design"] == report.within_design == (written["design_misses"] == [])
    crest, off, on = measure(built, case.mound)
    assert (crest, off, on) == pytest.approx((report.crest_height, report.offshore_slope, report.onshore_slope))

    kin = tmp_path / "waves.npz"
    _wave_field(kin, case)
    steps = 2 * round(case.stages.output_interval / (case.dem_timestep * 50)) * 50
    half = steps * case.dem_timestep
    whole = run_dem_stage(case, kin, final, tmp_path / "whole", duration=2 * half, show_progress=False)
    first = run_dem_stage(case, kin, final, tmp_path / "first", duration=half, show_progress=False)
    second = run_dem_stage(case, kin, first.final_state, tmp_path / "second", duration=half, t_start=first.t_end,
                           show_progress=False)
    a, b = ParticleState.load(whole.final_state), ParticleState.load(second.final_state)
    assert np.abs(a.x - built.x).max() > 1e-6  # the waves did move the stones
    assert np.array_equal(a.x, b.x) and np.array_equal(a.v, b.v) and np.array_equal(a.omega, b.omega)
    assert a.count == built.count


def _serial(case):
    return case.model_copy(update={"resources": case.resources.model_copy(update={"liggghts_ranks": 1})})


@pytest.mark.slow
@pytest.mark.parametrize("case_file", ["stability/case.toml", "kim2008/calibrated.toml"])
def test_a_shipped_mound_builds_to_its_design(case_file, tmp_path):
    """The shipped mounds with their calibrated contacts (7 and 10 stones high): placed in the formwork
    within 5 % of the design slopes, released within +-10 % and the crest within +-D_n50."""
    case = _serial(load_case(CASES / case_file))
    final, report = build_mound(case, tmp_path / "mound")
    assert report.within_design and report.lost == 0 and report.settled, report.design_misses()
    assert abs(report.offshore_slope_error) <= SLOPE_TOLERANCE and abs(report.onshore_slope_error) <= SLOPE_TOLERANCE
    assert abs(report.crest_error) <= report.dn50
    assert report.placed_offshore_slope / case.mound.offshore_slope - 1 == pytest.approx(0.0, abs=0.05)
    assert report.placed_onshore_slope / case.mound.onshore_slope - 1 == pytest.approx(0.0, abs=0.05)
    written = json.loads((tmp_path / "mound" / "mound_report.json").read_text())
    assert len(written["tried"]) == report.attempts and written["tried"][-1]["within_design"]
    kept = written["tried"][report.attempt - 1]
    assert final == tmp_path / "mound" / kept["folder"] / "shaped" / "final.npz"
    assert measure(ParticleState.load(final), case.mound)[1:] == pytest.approx((report.offshore_slope,
                                                                                report.onshore_slope))


@pytest.mark.slow
def test_a_slope_steeper_than_its_contacts_hold_is_placed_again_and_reported_so(tmp_path):
    """1:1.5 slopes of round stones with 30 deg friction and rolling resistance 0.1 (piles of them stand
    at ~25-30 deg, a 1:1.5 slope is 33.7 deg): placed to the design in the formwork, they slump when
    released, in every one of the attempts, and the report says so."""
    stability = load_case(CASES / "stability")
    case = _serial(stability).model_copy(update={
        "contact": stability.contact.model_copy(update={"friction_angle": 30.0, "rolling_friction": 0.1}),
        "mound": stability.mound.model_copy(update={"offshore_slope": 1.5, "onshore_slope": 1.5})})
    final, report = build_mound(case, tmp_path / "mound")
    written = json.loads((tmp_path / "mound" / "mound_report.json").read_text())
    assert not report.within_design and report.attempts == 3
    assert [t["folder"] for t in written["tried"]] == [".", "attempt-2", "attempt-3"]
    assert not any(t["within_design"] for t in written["tried"])
    assert all((tmp_path / "mound" / t["folder"] / "shaped" / "final.npz").is_file() for t in written["tried"])
    slumped = [m for m in report.design_misses() if "slumped when released" in m and "best of 3" in m]
    assert slumped and written["design_misses"] == report.design_misses()
    # the kept attempt is the one that misses least (each misses by its slopes: crests are within D_n50)
    worst = [max(abs(t["offshore_slope"] / 1.5 - 1), abs(t["onshore_slope"] / 1.5 - 1)) for t in written["tried"]]
    assert report.attempt == 1 + int(np.argmin(worst)) and report.design_miss() == pytest.approx(min(worst) / 0.1)


def _oscillating_current(path, amplitude, period=2.0):
    """Water everywhere moving back and forth along x: u = A sin(2 pi t / T), uniform in space."""
    x, z, t = np.arange(0.0, 2.01, 0.1), np.arange(0.0, 0.71, 0.1), np.linspace(0.0, period, 101)
    w = 2 * np.pi / period
    u = np.zeros((t.size, z.size, x.size, 2))
    dudt = np.zeros_like(u)
    u[..., 0] = (amplitude * np.sin(w * t))[:, None, None]
    dudt[..., 0] = (amplitude * w * np.cos(w * t))[:, None, None]
    Kinematics(x=x, z=z, t=t, U=u, dUdt=dudt, alpha=np.ones(u.shape[:-1]), porosity=np.ones((z.size, x.size)),
               eta_x=np.array([0.0]), eta=np.zeros((t.size, 1)), velocity="pore", depth=0.5).save(path)


@pytest.mark.slow
def test_a_strong_flow_moves_surface_stones_and_a_weak_one_does_not(built, tmp_path):
    """Oscillating currents well below and well above the stones' threshold (~0.9 m/s for these
    3-4 cm stones, verify incipient-motion): the weak one leaves every stone in place, the strong one
    carries surface stones off by more than half a nominal diameter."""
    from orchestrator.coupling.profile import mound_stones, nominal_diameter
    from orchestrator.post.postprocessing import displacements

    case = small_case()
    _, final, _ = built
    start = mound_stones(ParticleState.load(final))
    dn50 = nominal_diameter(start.radius)
    moved = {}
    for name, amplitude in (("weak", 0.3), ("strong", 1.8)):
        _oscillating_current(tmp_path / f"{name}.npz", amplitude)
        result = run_dem_stage(case, tmp_path / f"{name}.npz", final, tmp_path / name, duration=4.0,
                               show_progress=False)
        end = mound_stones(ParticleState.load(result.final_state))
        moved[name] = np.linalg.norm(displacements(start, end), axis=1)
    assert np.count_nonzero(moved["weak"] > 0.5 * dn50) == 0, moved["weak"].max()
    assert moved["weak"].max() < 0.1 * dn50
    assert np.count_nonzero(moved["strong"] > 0.5 * dn50) >= 3


def _wave_field(path, case):
    x, z, t = np.arange(0.0, 2.01, 0.05), np.arange(0.0, 0.71, 0.05), np.arange(0.0, 1.5001, 0.05)
    k, w = 2 * np.pi / 3.0, 2 * np.pi / 1.5
    phase = k * x[None, None, :] - w * t[:, None, None] + 0 * z[None, :, None]
    u = np.stack([0.3 * np.cos(phase), 0.1 * np.sin(phase)], axis=-1)
    dudt = np.stack([0.3 * w * np.sin(phase), -0.1 * w * np.cos(phase)], axis=-1)
    Kinematics(x=x, z=z, t=t, U=u, dUdt=dudt, alpha=np.ones(phase.shape), porosity=np.full((z.size, x.size), 0.4),
               eta_x=np.array([0.0]), eta=np.zeros((t.size, 1)), velocity="superficial", depth=0.5).save(path)


@pytest.mark.slow
def test_a_shared_mound_keeps_the_geometry_and_takes_its_own_contact_classes(built, tmp_path):
    from orchestrator.dem.mound import share_mound

    _, final, report = built
    constant = small_case(enabled=False)
    source = ParticleState.load(final)
    # the built mound of the (random) case read as the constant variant's: all one class
    one_class = tmp_path / "constant.npz"
    source.save(one_class, class_stiffness=np.array([constant.contact.stiffness]),
                class_friction_angle=np.array([constant.contact.friction_angle]))
    shared, shared_report = share_mound(small_case(), one_class, tmp_path / "random")
    state = ParticleState.load(shared)
    assert state.count == source.count and shared_report.lost == 0
    assert np.unique(state.type).size > 1, "no contact classes of its own"
    assert np.abs(state.x - source.x).max() < 0.1 * source.radius.min(), "the shared geometry moved"
    assert shared_report.crest_height == pytest.approx(report.crest_height, abs=0.1 * source.radius.min())
    assert (tmp_path / "random" / "mound_report.json").is_file() and shared.with_name("final.restart").is_file()
