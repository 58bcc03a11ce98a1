"""A clump counted as one stone (orchestrator.coupling.bodies.stones): at its centre of mass, of its volume's radius,
for the metrics' D_n50 and displacements; the porosity of a pile of clumps counts their overlaps once; a state's
clumps are found beside its file."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from orchestrator.coupling.bodies import Bodies, bodies_path, clump_bodies, stones
from orchestrator.coupling.cell_areas import disc_cell_areas, union_cell_areas
from orchestrator.coupling.particles import FLAG_FIXED, FLAG_MOUND, ParticleState
from orchestrator.coupling.porosity import rebuild_porosity
from orchestrator.coupling.profile import mound_dn50
from orchestrator.flow.mesh import FlumeGrid
from orchestrator.physics import shapes


def _pile() -> tuple[ParticleState, Bodies]:
    """Two fixed bed spheres, then two clumps of the table (grades of 1 and 1.5 cm), the second one raised."""
    clumps = [shapes.turned("tapered", shapes.NOMINAL_PER_RADIUS * 0.01, 40),
              shapes.turned("long", shapes.NOMINAL_PER_RADIUS * 0.015, 100)]
    at = (np.array([0.1, 0.05]), np.array([0.16, 0.08]))
    placed = [(c + p, r) for (c, r, _, _), p in zip(clumps, at)]
    known = [(shapes.Body(body.volume, body.centre + p, body.inertia), table) for (_, _, body, table), p in zip(clumps, at)]
    bodies, atoms, radii = clump_bodies(placed, lone=2, known=known)
    n = 2 + radii.size
    x = np.column_stack([np.r_[0.05, 0.2, atoms[:, 0]], np.zeros(n), np.r_[0.0, 0.0, atoms[:, 1]]])
    flag = np.r_[FLAG_FIXED, FLAG_FIXED, np.full(radii.size, FLAG_MOUND)]
    state = ParticleState(np.arange(1, n + 1), x, np.zeros((n, 3)), np.zeros((n, 3)), np.r_[0.01, 0.01, radii],
                          np.ones(n, np.int32), flag)
    return state, bodies


def test_a_clump_is_one_stone_at_its_centre_of_mass_of_its_volumes_radius() -> None:
    state, bodies = _pile()
    moved = ParticleState(state.id, state.x + [0.02, 0.0, -0.01], state.v + [0.3, 0.0, 0.1], state.omega,
                          state.radius, state.type, state.flag)
    found = stones(moved, bodies)
    assert found.count == 4 and list(found.id) == [1, 2, 3, 3 + int(np.sum(bodies.body == 0))]
    np.testing.assert_allclose(found.x[2:, ::2], bodies.centre + [0.02, -0.01], atol=1e-12)
    np.testing.assert_allclose(found.v[2:], [[0.3, 0.0, 0.1]] * 2, atol=1e-12)
    np.testing.assert_allclose(found.radius[2:], [0.01, 0.015], rtol=1e-9)
    assert list(found.flag) == [FLAG_FIXED, FLAG_FIXED, FLAG_MOUND, FLAG_MOUND]
    assert mound_dn50(state, bodies) == pytest.approx((4 * math.pi / 3) ** (1 / 3) * 0.015, rel=1e-9)
    assert stones(state, None) is state


def test_stones_refuse_clumps_of_other_particles() -> None:
    state, bodies = _pile()
    fewer = ParticleState(*(getattr(state, k)[:-1] for k in ("id", "x", "v", "omega", "radius", "type", "flag")))
    with pytest.raises(ValueError, match="the clumps hold"):
        stones(fewer, bodies)


def test_the_porosity_of_clumps_counts_their_overlaps_once() -> None:
    state, bodies = _pile()
    grid = FlumeGrid(np.linspace(0.0, 0.3, 16), np.linspace(-0.02, 0.14, 9))
    x, z, r = state.x[:, 0], state.x[:, 2], state.radius
    union = rebuild_porosity(grid, x, z, r, state.flag == FLAG_MOUND, kappa=1.0, body=bodies.labels())
    summed = rebuild_porosity(grid, x, z, r, state.flag == FLAG_MOUND, kappa=1.0)
    areas = union_cell_areas(grid, x, z, r, bodies.labels())
    clumps = sum(shapes.disc_union_area(state.x[bodies.body == b][:, ::2], r[bodies.body == b]) for b in range(2))
    assert float(areas.sum()) == pytest.approx(float(disc_cell_areas(grid, x[:2], z[:2], r[:2]).sum()) + clumps,
                                               rel=1e-9)
    # the cells inside the pile's outline (the others are open water) hold the union's solid, not the spheres' sum
    inside = summed.solid_fraction > 0
    np.testing.assert_allclose(union.solid_fraction[inside], (areas / grid.areas())[inside], rtol=0, atol=1e-12)
    assert float(np.sum(summed.solid_fraction)) > 1.05 * float(np.sum(union.solid_fraction))


def test_a_states_clumps_are_beside_its_file(tmp_path: Path) -> None:
    state, bodies = _pile()
    state.save(tmp_path / "final.npz")
    assert bodies_path(tmp_path / "final.npz") == tmp_path / "final_bodies.npz"
    assert Bodies.beside(tmp_path / "final.npz") is None
    bodies.save(bodies_path(tmp_path / "final.npz"))
    found = Bodies.beside(tmp_path / "final.npz")
    assert found is not None and np.array_equal(found.body, bodies.body)


def test_a_clumps_contact_mass_follows_it_as_it_turns_and_moves() -> None:
    state, bodies = _pile()
    placed = bodies.contact_masses(state.x[:, ::2], state.radius, 0.25)
    # the tapered clump of D_n = 1.612 cm: the table's lightest contact is on a shape of this kind
    assert placed[0] == pytest.approx(shapes.table_contact_mass(0.25) * (shapes.NOMINAL_PER_RADIUS * 0.01) ** 3,
                                      rel=1e-9)
    assert np.all(placed < bodies.volume)
    angle = 0.7
    turned = shapes.rotated(state.x[:, ::2], angle) + [0.3, -0.1]
    np.testing.assert_allclose(bodies.contact_masses(turned, state.radius, 0.25), placed, rtol=1e-9)
