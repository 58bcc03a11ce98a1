"""The clump kernel against closed forms: lens volume, one sphere, shadows of one and two spheres, the scale to a
nominal diameter, and the table's elongation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from orchestrator.physics import shapes

ONE = np.array([[0.0, 0.0]]), np.array([1.0])


def sphere_volume(radii: np.ndarray) -> np.ndarray:
    return 4.0 / 3.0 * math.pi * np.asarray(radii) ** 3


@pytest.mark.parametrize(("r1", "r2", "d"), [(1.0, 1.0, 1.3), (1.0, 0.6, 0.9), (0.5, 1.0, 0.2), (1.0, 1.0, 1.999)])
def test_two_spheres_give_the_lens_formula(r1: float, r2: float, d: float) -> None:
    exact = shapes.lens_volume(r1, r2, d)
    measured = shapes.union_volume(np.array([[0.0, 0.0], [d, 0.0]]), np.array([r1, r2]))
    assert measured == pytest.approx(exact, rel=1e-8)


def test_the_lens_formula_meets_its_limits() -> None:
    assert shapes.lens_volume(1.0, 1.0, 2.0) == pytest.approx(2 * sphere_volume(1.0))
    assert shapes.lens_volume(1.0, 0.5, 0.5) == pytest.approx(sphere_volume(1.0))
    # Equal spheres: the lens is 2 caps of height h = r - d/2, each pi h^2 (3r - h) / 3.
    h = 1.0 - 0.4
    assert shapes.lens_volume(1.0, 1.0, 0.8) == pytest.approx(2 * sphere_volume(1.0) - 2 * math.pi * h * h * (3 - h) / 3)


def test_one_sphere_is_exact() -> None:
    assert shapes.union_volume(*ONE) == pytest.approx(sphere_volume(1.0), rel=1e-13)


@pytest.mark.parametrize("name", sorted(shapes.SHAPES))
def test_a_union_converges_between_its_largest_sphere_and_the_sum(name: str) -> None:
    centres, radii = shapes.SHAPES[name].arrays()
    volume = shapes.union_volume(centres, radii)
    assert volume == pytest.approx(shapes.union_volume(centres, radii, nodes=4 * shapes.GAUSS_NODES), rel=1e-8)
    assert sphere_volume(radii.max()) < volume < sphere_volume(radii).sum()


def test_a_sphere_inside_another_adds_nothing_and_apart_adds_all() -> None:
    inside = shapes.union_volume(np.array([[0.0, 0.0], [0.2, 0.1], [0.0, 0.0]]), np.array([1.0, 0.5, 1.0]))
    assert inside == pytest.approx(sphere_volume(1.0), rel=1e-12)
    apart = shapes.union_volume(np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 5.0]]), np.array([1.0, 1.0, 2.0]))
    assert apart == pytest.approx(sphere_volume([1.0, 1.0, 2.0]).sum(), rel=1e-12)


@pytest.mark.parametrize("name", sorted(shapes.SHAPES))
def test_the_scale_gives_the_nominal_diameter(name: str) -> None:
    centres, radii = shapes.scaled(shapes.SHAPES[name], 0.026)
    assert shapes.union_volume(centres, radii) == pytest.approx(0.026**3, rel=1e-12)


@pytest.mark.parametrize("theta", [0.0, 0.7, math.pi / 2])
def test_one_sphere_shadows_pi_r_squared(theta: float) -> None:
    assert shapes.projected_area(ONE[0] + 3.0, 2 * ONE[1], theta) == pytest.approx(4 * math.pi, rel=1e-13)


def test_two_touching_spheres_side_by_side_shadow_twice_and_in_line_once() -> None:
    pair = np.array([[0.0, 0.0], [0.0, 2.0]]), np.array([1.0, 1.0])
    assert shapes.projected_area(*pair, theta=0.0) == pytest.approx(2 * math.pi, rel=1e-12)
    assert shapes.projected_area(*pair, theta=math.pi / 2) == pytest.approx(math.pi, rel=1e-12)


def test_two_overlapping_discs_give_the_circular_lens() -> None:
    # Two unit discs d apart: the lens is 2 acos(d/2) - (d/2) sqrt(4 - d^2).
    d = 1.2
    lens = 2 * math.acos(d / 2) - d / 2 * math.sqrt(4 - d * d)
    area = shapes.disc_union_area(np.array([[0.0, 0.0], [d, 0.0]]), np.array([1.0, 1.0]))
    assert area == pytest.approx(2 * math.pi - lens, rel=1e-13)


@pytest.mark.parametrize("name", sorted(shapes.SHAPES))
def test_the_table_keeps_quarry_stone_elongation_and_two_to_six_spheres(name: str) -> None:
    centres, radii = shapes.SHAPES[name].arrays()
    assert 2 <= radii.size <= 6 and centres.shape == (radii.size, 2)
    assert 1.5 <= shapes.elongation(centres, radii) <= 2.5
    assert 0.4 <= shapes.blockiness(centres, radii) <= 0.7


def test_elongation_of_a_pair_is_its_length_over_its_diameter() -> None:
    centres, radii = np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([1.0, 1.0])
    assert shapes.length(centres, radii) == pytest.approx(3.0)
    assert shapes.thickness(centres, radii) == pytest.approx(2.0)


def test_blockiness_of_a_sphere_is_pi_over_six() -> None:
    assert shapes.blockiness(*ONE) == pytest.approx(math.pi / 6, rel=1e-12)


def test_a_placed_clump_keeps_its_shape_and_repeats_with_its_seed() -> None:
    shape = shapes.SHAPES["bent"]
    first = shapes.place(shape, 0.03, (1.0, 0.2), np.random.default_rng(7))
    again = shapes.place(shape, 0.03, (1.0, 0.2), np.random.default_rng(7))
    other = shapes.place(shape, 0.03, (1.0, 0.2), np.random.default_rng(8))
    assert np.array_equal(first[0], again[0]) and first[2] == again[2] and other[2] != first[2]
    centres, radii = shapes.scaled(shape, 0.03)
    gaps = np.linalg.norm(centres[:, None] - centres[None], axis=2)
    placed = np.linalg.norm(first[0][:, None] - first[0][None], axis=2)
    assert np.allclose(placed, gaps) and np.array_equal(first[1], radii)
    middle = (first[0] * radii[:, None] ** 3).sum(axis=0) / (radii**3).sum()
    assert np.allclose(middle, [1.0, 0.2])
    assert shapes.union_volume(*first[:2]) == pytest.approx(0.03**3, rel=1e-10)


def test_one_sphere_has_the_inertia_of_a_sphere() -> None:
    body = shapes.rigid_body(np.array([[0.3, -0.2]]), np.array([0.7]))
    assert body.volume == pytest.approx(sphere_volume(0.7), rel=1e-12)
    assert np.allclose(body.centre, [0.3, -0.2], rtol=0, atol=1e-12)
    assert np.allclose(body.inertia, 0.4 * body.volume * 0.7**2 * np.eye(3), rtol=0, atol=1e-12)


def test_spheres_apart_add_up_by_the_parallel_axis_theorem() -> None:
    centres, radii = np.array([[0.0, 0.0], [3.0, 1.0]]), np.array([1.0, 0.5])
    body = shapes.rigid_body(centres, radii)
    volumes = sphere_volume(radii)
    centre = volumes @ centres / volumes.sum()
    expected = np.zeros((3, 3))
    for (x, z), r, v in zip(centres - centre, radii, volumes):
        d = np.array([x, 0.0, z])
        expected += 0.4 * v * r * r * np.eye(3) + v * (d @ d * np.eye(3) - np.outer(d, d))
    assert body.volume == pytest.approx(volumes.sum(), rel=1e-12)
    assert np.allclose(body.centre, centre, rtol=0, atol=1e-12)
    assert np.allclose(body.inertia, expected, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("name", ["tapered", "block"])
def test_a_clumps_centre_and_inertia_match_a_point_lattice(name: str) -> None:
    centres, radii = shapes.SHAPES[name].arrays()
    body = shapes.rigid_body(centres, radii)
    h = 0.03
    lo, hi = (centres - radii[:, None]).min(axis=0), (centres + radii[:, None]).max(axis=0)
    x, y, z = np.meshgrid(*(np.arange(a + h / 2, b, h) for a, b in ((lo[0], hi[0]), (-radii.max(), radii.max()),
                                                                      (lo[1], hi[1]))), indexing="ij")
    inside = np.zeros(x.shape, dtype=bool)
    for (cx, cz), r in zip(centres, radii):
        inside |= (x - cx) ** 2 + y**2 + (z - cz) ** 2 <= r * r
    p = np.column_stack([x[inside], y[inside], z[inside]])
    volume = inside.sum() * h**3
    centre = p.mean(axis=0)
    d = p - centre
    inertia = h**3 * ((d * d).sum() * np.eye(3) - d.T @ d)
    assert body.volume == pytest.approx(volume, rel=2e-3)
    assert np.allclose(body.centre, centre[[0, 2]], rtol=0, atol=2e-3)
    assert np.allclose(body.inertia, inertia, rtol=0, atol=3e-3 * np.abs(inertia).max())


def impulse_response_mass(body: shapes.Body, point: np.ndarray, direction: np.ndarray) -> float:
    """1 / (the velocity along ``direction`` that a unit impulse along it gives ``point`` of a body free in the plane):
    v = J / V + omega x r, omega = (r x J) / I_yy, from the rigid body's equations of motion."""
    r = point - body.centre
    omega = (r[0] * direction[1] - r[1] * direction[0]) / body.inertia[1, 1]
    velocity = direction / body.volume + omega * np.array([-r[1], r[0]])
    return 1.0 / float(velocity @ direction)


@pytest.mark.parametrize("name", sorted(shapes.SHAPES))
def test_the_contact_mass_is_the_smallest_a_contact_on_the_clumps_surface_moves(name: str) -> None:
    centres, radii, body, _ = shapes.unit_shape(name)
    ratio = 0.25
    turns = np.linspace(0.0, 2 * math.pi, 721)
    normals = np.column_stack([np.cos(turns), np.sin(turns)])
    lowest = math.inf
    for c, r in zip(centres, radii, strict=True):
        for n in normals:
            point = c + r * n
            tangent = np.array([-n[1], n[0]])
            lowest = min(lowest, impulse_response_mass(body, point, n),
                         impulse_response_mass(body, point, tangent) / ratio)
    distance = np.hypot(*(centres - body.centre).T)
    bound = shapes.contact_mass(distance, radii, body.volume, body.inertia[1, 1], ratio).min()
    # the closed form's lever arms (d_i, d_i + r_i) are reached on the surface: the search meets them from above
    assert lowest == pytest.approx(bound, rel=1e-4)
    assert lowest >= bound * (1 - 1e-12)
    assert bound < body.volume
