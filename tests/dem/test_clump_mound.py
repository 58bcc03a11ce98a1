"""A mound of clumps (mound.shape = "clump"): stones placed as whole clumps of their grade's mass, trimmed as whole
clumps, refused where they cannot fit, and a real build inside its design (LIGGGHTS)."""

from __future__ import annotations

import numpy as np
import pytest

from orchestrator.case.config import CaseError, parse_case
from orchestrator.coupling.particles import FLAG_MOUND, ParticleState
from orchestrator.coupling.bodies import LONE, Bodies
from orchestrator.dem.job import case_forcing
from orchestrator.dem.mound import SLOPE_TOLERANCE, build_mound, initial_clumps, trim
from orchestrator.physics import shapes
from tests.dem.test_mound import small_case


def clump_case(**mound):
    """tests/dem/test_mound.py's small case with 80 clumps of 1-1.2 cm grades (40 deg friction, no rolling resistance)."""
    data = small_case().model_dump(mode="json")
    data["mound"].update({"gradation": [{"radius": 0.012, "count": 40}, {"radius": 0.01, "count": 40}],
                          "shape": "clump", **mound})
    data["contact"].update({"friction_angle": 40.0, "rolling_friction": 0.0})
    return parse_case(data)


def test_each_stone_is_a_whole_clump_of_its_grades_mass_with_one_contact_class():
    case = clump_case()
    state, classes, bodies = initial_clumps(case)
    assert bodies.count == 80
    member = bodies.body != LONE
    assert np.all(state.flag[member] == FLAG_MOUND) and not np.any(state.flag[~member] == FLAG_MOUND)
    nominal = np.cbrt(bodies.volume)
    grades = np.sort(np.round(nominal / shapes.NOMINAL_PER_RADIUS, 6))
    assert np.array_equal(np.unique(grades), [0.01, 0.012])
    for b in range(bodies.count):
        assert np.unique(state.type[bodies.body == b]).size == 1
    again = initial_clumps(case)[0]
    assert np.array_equal(again.x, state.x) and np.array_equal(again.type, state.type)


def test_clumps_are_trimmed_whole():
    case = clump_case()
    state, _, bodies = initial_clumps(case)
    kept, kept_bodies = trim(state, case.mound, bodies=bodies)
    assert kept_bodies is not None
    assert 0 < kept_bodies.count < bodies.count
    centre = kept_bodies.state(kept.x[:, ::2], np.zeros((kept.count, 2)))[0]
    trapezoid = case.mound.trapezoid
    assert np.all(centre[:, 1] - trapezoid.base <= trapezoid.surface(centre[:, 0]))
    # every kept clump has all of its spheres
    sizes = {len(s.radii) for s in shapes.SHAPES.values()}
    assert set(np.bincount(kept_bodies.body[kept_bodies.body != LONE])) <= sizes
    assert kept.count - kept_bodies.body.tolist().count(LONE) == int(np.sum(kept_bodies.body != LONE))


@pytest.mark.parametrize(("change", "fragments"), [
    ({"gradation": [{"radius": 0.03, "count": 10}]}, ("mound.gradation.0.radius = 0.03", "clumps are up to",
                                                     "mound.shape = 'clump'")),
    ({"gradation": [{"radius": 0.0002, "count": 10}]}, ("mound.gradation.0.radius = 0.0002", "smallest spheres",
                                                      "cells")),
    ({"shape": "cube"}, ("mound.shape = 'cube'", "'sphere' or 'clump'")),
])
def test_clumps_that_cannot_fit_are_refused_naming_the_field(change, fragments):
    with pytest.raises(CaseError) as refused:
        clump_case(**change)
    for fragment in fragments:
        assert fragment in str(refused.value)


@pytest.mark.slow
def test_a_mound_of_clumps_builds_to_its_design(tmp_path):
    case = clump_case()
    final, report = build_mound(case, tmp_path / "mound", show_progress=False)
    assert report.within_design and report.lost == 0, report.design_misses()
    assert abs(report.offshore_slope_error) <= SLOPE_TOLERANCE and abs(report.onshore_slope_error) <= SLOPE_TOLERANCE
    built, bodies = ParticleState.load(final), Bodies.beside(final)
    assert bodies.count == report.stones_placed - report.stones_trimmed
    # D_n50 of the clumps is that of the spheres the gradation names
    assert report.dn50 == pytest.approx(shapes.NOMINAL_PER_RADIUS * 0.012, rel=0.05)
    # every clump stayed rigid: its spheres as far apart as when placed
    start = Bodies.load(final.with_name("initial_bodies.npz"))
    placed = ParticleState.load(final.with_name("initial.npz"))
    for b in range(bodies.count):
        rows = np.flatnonzero(bodies.body == b)
        now, then = built.x[rows][:, ::2], placed.x[rows][:, ::2]
        gaps = np.linalg.norm(now[:, None] - now[None], axis=2) - np.linalg.norm(then[:, None] - then[None], axis=2)
        assert np.abs(gaps).max() < 1e-9
    assert start.count == bodies.count


@pytest.mark.slow
def test_a_wave_stage_moves_a_mound_of_clumps_and_a_second_continues_it(tmp_path):
    """run_dem_stage from a built mound of clumps: the clumps, forced at their exposure, move under a wave field
    and stay rigid, and a stage continued from the first's restart goes on with the same clumps."""
    from orchestrator.dem.job import run_dem_stage
    from tests.dem.test_mound import _wave_field

    case = clump_case()
    final, _ = build_mound(case, tmp_path / "mound", show_progress=False)
    kin = tmp_path / "waves.npz"
    _wave_field(kin, case)
    first = run_dem_stage(case, kin, final, tmp_path / "first", duration=0.3, show_progress=False)
    second = run_dem_stage(case, kin, first.final_state, tmp_path / "second", duration=0.3, t_start=first.t_end,
                           show_progress=False)
    bodies = Bodies.beside(final)
    assert Bodies.beside(second.final_state).count == bodies.count
    built, end = ParticleState.load(final), ParticleState.load(second.final_state)
    assert np.abs(end.x - built.x).max() > 1e-3
    for b in range(bodies.count):
        rows = np.flatnonzero(bodies.body == b)
        now, then = end.x[rows][:, ::2], built.x[rows][:, ::2]
        gaps = np.linalg.norm(now[:, None] - now[None], axis=2) - np.linalg.norm(then[:, None] - then[None], axis=2)
        assert np.abs(gaps).max() < 1e-9


def test_clumps_are_forced_with_a_stones_drag_and_spheres_with_the_cases():
    """A clump's C_D is a stone's (shapes.STONE_DRAG times morison.drag); a mound of spheres has no clump drag, so
    its forcing is what it was."""
    clumps, spheres = clump_case(), small_case()
    assert case_forcing(clumps, None).body_c_d == pytest.approx(clumps.morison.drag * shapes.STONE_DRAG)
    assert case_forcing(clumps, None).c_d == clumps.morison.drag
    assert case_forcing(spheres, None).body_c_d is None
    assert "body_c_d" not in case_forcing(spheres, None).model_dump(exclude_defaults=True)
