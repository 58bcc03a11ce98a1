import math

import numpy as np
import pytest

from orchestrator.coupling import cell_areas, porosity
from orchestrator.flow.mesh import FlumeGrid, porosity_classes, rounded_porosity
from orchestrator.verify import registry
from orchestrator.verify.porosity import lattice


def _random_discs(rng, n, width, height, rmin=0.005, rmax=0.03):
    return rng.uniform(0, width, n), rng.uniform(0, height, n), rng.uniform(rmin, rmax, n)


def test_quarter_disc_in_corner_cell():
    area = cell_areas.disc_cell_areas(FlumeGrid([0.0, 1.0], [0.0, 1.0]), [0.0], [0.0], [0.5])
    assert area.shape == (1, 1)
    assert area[0, 0] == pytest.approx(math.pi * 0.25 / 4, rel=1e-12)


def test_disc_split_over_four_cells_off_centre():
    # A disc at (0.3, 0.6) of radius 0.5 cut by x = 0.5 and z = 0.5: the strip areas have closed forms.
    r, xc, zc = 0.5, 0.3, 0.6
    area = cell_areas.disc_cell_areas(FlumeGrid([-1.0, 0.5, 2.0], [-1.0, 0.5, 2.0]), [xc], [zc], [r])

    def segment(d):  # area of the cap beyond a chord at distance d from the centre
        return r * r * math.acos(d / r) - d * math.sqrt(r * r - d * d)

    right = segment(0.5 - xc)
    below = segment(zc - 0.5)
    assert area.sum() == pytest.approx(math.pi * r * r, rel=1e-12)
    assert area[:, 1].sum() == pytest.approx(right, rel=1e-12)
    assert area[0, :].sum() == pytest.approx(below, rel=1e-12)


def test_mound_map_sums_to_particle_cross_sections():
    rng = np.random.default_rng(3)
    grid = FlumeGrid(np.linspace(0.0, 2.0, 81), np.concatenate([[0.0], np.cumsum(np.geomspace(0.004, 0.02, 40))]))
    x, z, r = _random_discs(rng, 500, 2.0, grid.z[-1])
    inside = (x - r > 0) & (x + r < 2.0) & (z - r > 0) & (z + r < grid.z[-1])
    phi = cell_areas.solid_fraction(grid, x[inside], z[inside], r[inside])
    total = np.sum(phi * grid.areas())
    assert total == pytest.approx(np.sum(math.pi * r[inside] ** 2), rel=1e-10)


def test_parts_outside_the_grid_are_not_counted():
    # Half of the first disc sticks out on the left, the second lies wholly above the grid.
    grid = FlumeGrid(np.linspace(0, 1, 11), np.linspace(0, 1, 11))
    area = cell_areas.disc_cell_areas(grid, [0.0, 0.5], [0.5, 1.5], [0.1, 0.1])
    assert area.sum() == pytest.approx(math.pi * 0.01 / 2, rel=1e-12)
    assert np.all(area[:, 1:] == 0.0)


def test_exact_matches_supersampling():
    rng = np.random.default_rng(5)
    grid = FlumeGrid(np.linspace(0, 0.5, 26), np.linspace(0, 0.3, 16))
    x, z, r = _random_discs(rng, 60, 0.5, 0.3)
    exact = cell_areas.solid_fraction(grid, x, z, r)
    sampled = cell_areas.solid_fraction_supersampled(grid, x, z, r, samples=64)
    assert np.max(np.abs(exact - sampled)) < 0.02
    assert np.max(exact) > 0.5


@pytest.mark.parametrize("kind, fraction", [("square", math.pi / 4), ("hexagonal", math.pi / (2 * math.sqrt(3)))])
def test_lattice_interior_cells(kind, fraction):
    # Cells that are exactly one lattice period hold the lattice's fraction, wherever the period starts.
    xs, zs, width, height, _ = lattice(kind, 0.01, (10, 6))
    period_x = 0.02
    period_z = 0.02 if kind == "square" else 2 * math.sqrt(3) * 0.01
    grid = FlumeGrid(0.0037 + period_x * np.arange(8), 0.0051 + period_z * np.arange(5))
    phi = cell_areas.solid_fraction(grid, xs, zs, np.full(xs.size, 0.01))
    np.testing.assert_allclose(phi, fraction, rtol=1e-10)


def test_lattice_verification_passes_and_names_its_figure(tmp_path):
    figure = registry()["lattice-porosity"](tmp_path)
    assert figure.passed
    assert figure.line.startswith("lattice-porosity: ") and figure.line.endswith(" %")


def test_invalid_input_names_the_field():
    with pytest.raises(ValueError, match="radius"):
        cell_areas.disc_cell_areas(FlumeGrid([0.0, 1.0], [0.0, 1.0]), [0.5], [0.5], [0.0])
    with pytest.raises(ValueError, match="is_mound"):
        porosity.rebuild_porosity(FlumeGrid([0.0, 1.0], [0.0, 1.0]), [0.5], [0.5], [0.1], [True, False], kappa=1.0)
    with pytest.raises(ValueError, match="porosity"):
        porosity.calibration_factor(np.ones((1, 1)), np.ones((1, 1)), np.ones((1, 1), bool), 1.2)


def _trapezoid_pack(rng):
    """Discs on a jittered hexagonal lattice inside a trapezoid on a bed row (test data only)."""
    bed_x = np.arange(0.01, 1.6, 0.02)
    bed = np.column_stack([bed_x, np.full(bed_x.size, 0.01), np.full(bed_x.size, 0.01)])
    pts = []
    for j, zc in enumerate(np.arange(0.04, 0.25, 0.035)):
        for xc in np.arange(0.3 + 0.02 * (j % 2), 1.3, 0.04):
            if 0.3 + (zc - 0.02) < xc < 1.3 - (zc - 0.02):
                pts.append((xc + rng.uniform(-0.002, 0.002), zc, rng.choice([0.015, 0.018])))
    mound = np.array(pts)
    allp = np.vstack([bed, mound])
    is_mound = np.r_[np.zeros(bed.shape[0], bool), np.ones(mound.shape[0], bool)]
    return allp[:, 0], allp[:, 1], allp[:, 2], is_mound


def test_rebuild_calibrates_then_follows_compaction(tmp_path):
    rng = np.random.default_rng(7)
    x, z, r, is_mound = _trapezoid_pack(rng)
    grid = FlumeGrid(np.linspace(0, 1.6, 161), np.linspace(0, 0.4, 41))
    first = porosity.rebuild_porosity(grid, x, z, r, is_mound, initial_porosity=0.38)
    assert first.mean_porosity == pytest.approx(0.38, rel=1e-12)
    assert first.porosity.min() >= porosity.N_MIN and first.porosity.max() <= 1.0
    assert np.all(first.porosity[~first.mound & (first.solid_fraction == 0)] == 1.0)
    # Unclipped, the porosity map itself holds the particles' cross-sections inside the pile's outline
    # (cells whose centre is above the stones are open water): sum (1 - n) |c| / kappa.
    assert first.porosity.min() > porosity.N_MIN
    solid = np.sum((1.0 - first.porosity) * grid.areas()) / first.kappa
    inside = porosity.outline_mask(grid, x, z, r)
    assert solid == pytest.approx(np.sum(cell_areas.disc_cell_areas(grid, x, z, r)[inside]), rel=1e-10)
    assert solid == pytest.approx(np.sum(math.pi * r**2), rel=0.03)
    # Squeeze the mound vertically by 10 % about the bed: more solid per cell, lower porosity.
    squeezed = np.where(is_mound, 0.02 + 0.9 * (z - 0.02), z)
    second = porosity.rebuild_porosity(grid, x, squeezed, r, is_mound, kappa=first.kappa)
    assert second.mean_porosity < first.mean_porosity - 0.02
    path = tmp_path / "porosity.npz"
    second.save(path)
    back = porosity.PorosityField.load(path)
    np.testing.assert_array_equal(back.porosity, second.porosity)
    np.testing.assert_array_equal(back.grid.z, grid.z)
    assert back.kappa == second.kappa and back.mean_porosity == second.mean_porosity
    # The wave stage's zones take the map as it is: every porous cell in one class.
    zones = porosity_classes(second.porosity, 4)
    assert sum(c.cells.size for c in zones) == np.count_nonzero(rounded_porosity(second.porosity, grid.shape) < 1.0)


def test_rebuild_needs_exactly_one_of_porosity_or_kappa():
    with pytest.raises(ValueError, match="exactly one"):
        porosity.rebuild_porosity(FlumeGrid([0, 1], [0, 1]), [0.5], [0.5], [0.1], [True])


def test_coarse_grain_keeps_a_uniform_field_and_smooths_a_checkerboard():
    areas = np.ones((12, 12))
    np.testing.assert_allclose(porosity.coarse_grain(np.full((12, 12), 0.4), areas, (3, 3)), 0.4)
    board = (np.indices((12, 12)).sum(axis=0) % 2).astype(float)
    smooth = porosity.coarse_grain(board, areas, (4, 4))
    assert np.ptp(smooth[2:-2, 2:-2]) < 1e-12 and smooth[5, 5] == pytest.approx(0.5)


def test_coarse_grain_keeps_the_outline_sharp():
    """No solid leaks out of the outline, and cells just inside average over inside cells only."""
    areas = np.ones((12, 12))
    phi = np.where(np.arange(12)[:, None] < 6, 0.6, 0.0) * np.ones((1, 12))
    inside = np.arange(12)[:, None] < 6 * np.ones((1, 12), dtype=bool)
    grained = porosity.coarse_grain(phi, areas, (5, 3), inside)
    assert np.all(grained[6:] == 0.0)
    np.testing.assert_allclose(grained[:6], 0.6)
    assert porosity.coarse_grain(phi, areas, (5, 3))[6, 0] > 0.1   # without the outline it leaks


def test_rebuilt_porosity_is_open_water_above_the_stones():
    rng = np.random.default_rng(7)
    x, z, r, is_mound = _trapezoid_pack(rng)
    grid = FlumeGrid(np.linspace(0, 1.6, 161), np.linspace(0, 0.4, 41))   # 1 cm cells, 15-18 mm stones
    field = porosity.rebuild_porosity(grid, x, z, r, is_mound, initial_porosity=0.38,
                                      window=porosity.averaging_window(grid, 0.035))
    top = porosity.upper_envelope(grid.xc, x, z, r, floor=-np.inf)
    above = grid.zc[:, None] > top[None, :]
    assert np.all(field.porosity[above] == 1.0)
    assert field.mean_porosity == pytest.approx(0.38, abs=1e-9)


def test_averaging_window_is_a_length_along_each_axis():
    grid = FlumeGrid(np.linspace(0, 1, 21), np.linspace(0, 0.5, 51))   # dx 5 cm, dz 1 cm
    assert porosity.averaging_window(grid, 0.035) == (4, 1)
    assert porosity.averaging_window(grid, 0.10) == (10, 2)


def test_calibration_reaches_the_initial_porosity_when_cells_are_smaller_than_stones():
    rng = np.random.default_rng(13)
    x, z, r, is_mound = _trapezoid_pack(rng)
    grid = FlumeGrid(np.linspace(0, 1.6, 641), np.linspace(0, 0.4, 161))  # 2.5 mm cells, 15-18 mm stones
    field = porosity.rebuild_porosity(grid, x, z, r, is_mound, initial_porosity=0.3)
    assert np.any(field.porosity == porosity.N_MIN)
    assert field.kappa > (1 - 0.3) / porosity.area_mean(field.solid_fraction, grid.areas(), field.mound)
    assert field.mean_porosity == pytest.approx(0.3, abs=1e-9)
