"""Porosity rebuild for the paper's 2,100 particles on a 50,000-cell flume grid.

The paper's particle set (section 4.1): a bed of 1,500 discs r = 1 cm (three rows on 10 m) and a
trapezoidal mound of 300 r = 2 cm and 300 r = 1.5 cm discs on a jittered hexagonal lattice. Grid:
a 12 m x 0.8 m flume, 500 x 100 cells. Timed: the whole exact rebuild
(:func:`orchestrator.coupling.porosity.rebuild_porosity`), against the baseline measured in the same run,
8 x 8 supersampling of the solid fraction alone; best of REPEATS each.
"""

from __future__ import annotations

import time

import numpy as np

from orchestrator.coupling import cell_areas, porosity
from orchestrator.flow.mesh import FlumeGrid

REPEATS = 3
SUPERSAMPLES = 8


def paper_particles(seed: int = 2008) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    bed_x = np.tile(1.0 + 0.02 * np.arange(500), 3)
    bed_z = np.repeat(0.01 + 0.02 * np.arange(3), 500)
    spacing, toe, height, slope, crest = 0.044, 4.0, 0.35, 1.5, 2.4
    base = 0.06 + 0.02
    points = []
    for row, zc in enumerate(np.arange(base, base + height, spacing * np.sqrt(3) / 2)):
        rise = zc - base
        left = toe + slope * rise + (row % 2) * spacing / 2
        for xc in np.arange(left, toe + 2 * slope * height + crest - slope * rise, spacing):
            points.append((xc, zc))
    mound = np.array(points)[rng.permutation(len(points))[:600]]
    mound += rng.uniform(-0.002, 0.002, mound.shape)
    mound_r = rng.permutation(np.r_[np.full(300, 0.02), np.full(300, 0.015)])
    x = np.r_[bed_x, mound[:, 0]]
    z = np.r_[bed_z, mound[:, 1]]
    r = np.r_[np.full(1500, 0.01), mound_r]
    is_mound = np.r_[np.zeros(1500, bool), np.ones(600, bool)]
    return x, z, r, is_mound


def best_time(func) -> tuple[float, object]:
    times, result = [], None
    for _ in range(REPEATS):
        start = time.perf_counter()
        result = func()
        times.append(time.perf_counter() - start)
    return min(times), result


def main() -> None:
    x, z, r, is_mound = paper_particles()
    grid = FlumeGrid(np.linspace(0.0, 12.0, 501), np.linspace(0.0, 0.8, 101))
    cells = grid.n_cells
    exact_s, field = best_time(
        lambda: porosity.rebuild_porosity(grid, x, z, r, is_mound, initial_porosity=0.38)
    )
    sampled_s, sampled = best_time(
        lambda: cell_areas.solid_fraction_supersampled(grid, x, z, r, samples=SUPERSAMPLES)
    )
    areas = grid.areas()
    solid = np.sum(np.pi * r**2)
    print(f"particles: {x.size} ({is_mound.sum()} mound), cells: {cells}")
    exact_error = np.sum(field.solid_fraction * areas) / solid - 1
    print(f"exact rebuild: {exact_s:.4f} s, total solid area error {exact_error:.2e}")
    print(
        f"baseline {SUPERSAMPLES}x{SUPERSAMPLES} supersampling: {sampled_s:.4f} s, "
        f"total solid area error {np.sum(sampled * areas) / solid - 1:.2e}, "
        f"max cell error {np.max(np.abs(sampled - field.solid_fraction)):.3f}"
    )
    print(f"mound: {field.mound.sum()} cells, mean porosity {field.mean_porosity:.3f}, kappa {field.kappa:.3f}")
    print(f"ratio (baseline / exact): {sampled_s / exact_s:.1f}")
    print(f"seconds: {exact_s:.4f}")


if __name__ == "__main__":
    main()
