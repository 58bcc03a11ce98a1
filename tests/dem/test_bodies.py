"""Rigid clumps of a DEM job (orchestrator.coupling.bodies, orchestrator.dem.job): the weights that carry a clump's
force through its centre of mass, its centre, velocity and turn read from its atoms, its area table, LIGGGHTS'
infile, and what is refused."""

from __future__ import annotations

import math

import numpy as np
import pytest

from orchestrator.coupling.bodies import LONE, Bodies, centre_weights, clump_bodies
from orchestrator.dem.job import Forcing, prepare_job, rigid_infile
from orchestrator.physics import shapes
from orchestrator.verify.dem import DOMAIN, _tables
from orchestrator.dem.threshold import clump_state, shaped


def _clumps() -> list[tuple[np.ndarray, np.ndarray]]:
    return [shaped(name, 0.03, 0.3 * k, (0.1 * k, 0.05)) for k, name in enumerate(shapes.SHAPES)]


@pytest.mark.parametrize("name", list(shapes.SHAPES))
def test_a_clumps_force_acts_through_its_centre_of_mass(name: str) -> None:
    centres, radii = shaped(name, 0.03, 0.7, (0.2, 0.1))
    bodies, atoms, _ = clump_bodies([(centres, radii)])
    centre = shapes.rigid_body(centres, radii).centre
    assert bodies.weights.sum() == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(bodies.weights @ atoms, centre, atol=1e-12)
    force = np.array([[0.3, -1.7]])
    parts = bodies.spread(force)
    np.testing.assert_allclose(parts.sum(axis=0), force[0], atol=1e-12)
    arms = atoms - centre
    assert abs(float(np.sum(arms[:, 0] * parts[:, 1] - arms[:, 1] * parts[:, 0]))) < 1e-12


def test_centre_velocity_and_turn_follow_a_rigid_motion() -> None:
    lone = 2
    bodies, atoms, _ = clump_bodies(_clumps(), lone=lone)
    x = np.vstack([np.zeros((lone, 2)), atoms])
    angle, shift, spin, drift = 0.9, np.array([0.4, -0.02]), 1.3, np.array([0.05, 0.2])
    turned = shapes.rotated(x, angle) + shift
    centre, velocity, turn = bodies.state(turned, np.zeros_like(x))
    np.testing.assert_allclose(centre, shapes.rotated(bodies.centre, angle) + shift, atol=1e-12)
    np.testing.assert_allclose(np.mod(turn, 2 * math.pi), angle, atol=1e-12)
    # v = drift + omega x (r - c) for each clump's atoms about its own centre (omega about y, x towards z)
    member = bodies.body != LONE
    arm = turned - centre[np.where(member, bodies.body, 0)]
    v = np.where(member[:, None], drift + spin * np.column_stack([arm[:, 1], -arm[:, 0]]), 0.0)
    np.testing.assert_allclose(bodies.state(turned, v)[1], np.tile(drift, (bodies.count, 1)), atol=1e-12)


def test_the_area_table_follows_the_clump_as_it_turns() -> None:
    bodies, _, _ = clump_bodies(_clumps())
    for b, (centres, radii) in enumerate(_clumps()):
        for turn, flow in ((0.0, 0.0), (0.8, 0.3), (-2.2, 1.9), (3.5, -0.4)):
            expected = shapes.projected_area(shapes.rotated(centres, turn), radii, flow)
            found = bodies.flow_area(np.full(bodies.count, turn), np.full(bodies.count, flow))[b]
            assert found == pytest.approx(expected, rel=2e-3)


def test_the_infile_gives_liggghts_the_union_not_the_sum_of_the_spheres(tmp_path) -> None:
    centres, radii = shaped("block", 0.03, 0.0, (0.5, 0.2))
    bodies, atoms, _ = clump_bodies([(centres, radii)])
    lines = rigid_infile(bodies, 2650.0, atoms).splitlines()
    assert lines[0] == "1"
    values = [float(v) for v in lines[1].split()]
    body = shapes.rigid_body(centres, radii)
    assert values[0] == 1
    assert values[1] == pytest.approx(2650.0 * body.volume, rel=1e-12)
    assert values[1] < 2650.0 * float(np.sum(4 / 3 * math.pi * radii**3))
    np.testing.assert_allclose(values[2:5], [body.centre[0], 0.0, body.centre[1]], atol=1e-15)
    bodies.save(tmp_path / "b.npz")
    again = Bodies.load(tmp_path / "b.npz")
    np.testing.assert_array_equal(again.area, bodies.area)


def test_refused_clumps() -> None:
    with pytest.raises(ValueError, match="two or more"):
        clump_bodies([(np.array([[0.0, 0.0]]), np.array([0.01]))])
    with pytest.raises(ValueError, match="off the line"):
        centre_weights(np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([0.5, 0.2]))


def test_a_job_with_clumps_integrates_them_as_rigid_molecules(tmp_path) -> None:
    centres, radii = shaped("pair", 0.02, 0.0, (0.5, 1.0))
    state, path = clump_state(tmp_path, centres, radii)
    tables = _tables(1e4, 0.3, 0.5, 1.0)
    job = prepare_job(tmp_path / "b", state, tables, DOMAIN, dt=1e-4, duration=0.01,
                      forcing=Forcing(mode="water", bodies=str(path)))
    assert "rigid molecule" in job.physics and "hybrid sphere molecular" in job.setup
    assert "neigh_modify exclude molecule all" in job.physics


def test_the_infile_of_a_turned_clump_carries_its_turned_inertia() -> None:
    centres, radii = shaped("tapered", 0.03, 0.2, (0.5, 0.2))
    bodies, atoms, _ = clump_bodies([(centres, radii)])
    moved = shapes.rotated(atoms - [0.5, 0.2], 1.1) + [0.7, 0.1]
    values = np.array([float(v) for v in rigid_infile(bodies, 1.0, moved).splitlines()[1].split()])
    body = shapes.rigid_body(moved, radii)
    inertia = body.inertia
    np.testing.assert_allclose(values[2:5], [body.centre[0], 0.0, body.centre[1]], atol=1e-12)
    np.testing.assert_allclose(values[5:], [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2],
                                            inertia[1, 2]], atol=1e-9 * np.abs(inertia).max())


def test_a_subset_keeps_whole_clumps_only() -> None:
    bodies, atoms, _ = clump_bodies(_clumps(), lone=3)
    keep = np.ones(bodies.body.size, dtype=bool)
    keep[1] = False  # a lone sphere
    keep[bodies.body == 2] = False
    kept = bodies.subset(keep)
    assert kept.count == bodies.count - 1 and np.count_nonzero(kept.body == LONE) == 2
    np.testing.assert_array_equal(kept.volume, np.delete(bodies.volume, 2))
    x = np.vstack([np.zeros((3, 2)), atoms])[keep]
    np.testing.assert_allclose(kept.state(x, np.zeros_like(x))[2], 0.0, atol=1e-12)
    np.testing.assert_allclose(kept.state(x, np.zeros_like(x))[0], np.delete(bodies.centre, 2, axis=0), atol=1e-12)
    keep[bodies.body == 3] = False
    keep[np.flatnonzero(bodies.body == 4)[0]] = False
    with pytest.raises(ValueError, match="whole"):
        bodies.subset(keep)
