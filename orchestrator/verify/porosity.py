"""Porosity rebuild against lattice packings of known solid fraction.

Equal discs of radius r on a square lattice (spacing 2r) cover pi / 4 of the plane; on a
hexagonal lattice (spacing 2r, rows sqrt(3) r apart) they cover pi / (2 sqrt 3). The rebuild
(eq. P1 of :mod:`orchestrator.coupling.porosity`) runs on a graded grid whose cell edges do not line up
with the lattice, over a window of whole lattice periods (discs cut by the window's border are
included, so the window holds exactly the lattice's fraction), both exactly and by supersampling.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from orchestrator.coupling import cell_areas
from orchestrator.flow.mesh import FlumeGrid
from orchestrator.verify import Figure, verification

BOUND_PERCENT = 0.5
RADIUS = 0.01
PERIODS = (40, 12)
SUPERSAMPLES = 8


def lattice(kind: str, radius: float, periods: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, float, float, float]:
    """Disc centres of a lattice covering a window of whole periods, its width, height and solid fraction."""
    if kind == "square":
        ax, az, fraction, rows = 2 * radius, 2 * radius, math.pi / 4, [(0.0, 0.0)]
    elif kind == "hexagonal":
        ax, az, fraction = 2 * radius, 2 * math.sqrt(3) * radius, math.pi / (2 * math.sqrt(3))
        rows = [(0.0, 0.0), (radius, math.sqrt(3) * radius)]
    else:
        raise ValueError(f"lattice kind {kind!r}: expected 'square' or 'hexagonal'")
    width, height = periods[0] * ax, periods[1] * az
    i, j = np.meshgrid(np.arange(-1, periods[0] + 2), np.arange(-1, periods[1] + 2))
    xs = np.concatenate([(i * ax + dx).ravel() for dx, _ in rows])
    zs = np.concatenate([(j * az + dz).ravel() for _, dz in rows])
    return xs, zs, width, height, fraction


def graded_edges(length: float, cells: int, grading: float) -> np.ndarray:
    """Edges of ``cells`` cells over [0, length], last cell ``grading`` times the first."""
    widths = np.geomspace(1.0, grading, cells)
    return np.concatenate([[0.0], np.cumsum(widths / widths.sum() * length)])


def lattice_errors(kind: str) -> tuple[float, float]:
    """Relative error (%) of the window's solid fraction: exact method, supersampled method."""
    xs, zs, width, height, fraction = lattice(kind, RADIUS, PERIODS)
    # 1.37 and 1.7 cells per disc diameter, graded: edges fall anywhere on the discs.
    grid = FlumeGrid(
        graded_edges(width, int(PERIODS[0] * 2 * RADIUS / (1.37 * RADIUS)), 2.0),
        graded_edges(height, int(height / (1.7 * RADIUS)), 0.5),
    )
    areas, radii, window = grid.areas(), np.full(xs.size, RADIUS), width * height
    exact = np.sum(cell_areas.solid_fraction(grid, xs, zs, radii) * areas) / window
    sampled = np.sum(cell_areas.solid_fraction_supersampled(grid, xs, zs, radii, SUPERSAMPLES) * areas) / window
    return 100 * abs(exact / fraction - 1), 100 * abs(sampled / fraction - 1)


@verification("lattice-porosity")
def lattice_porosity(workdir: Path) -> Figure:
    errors = {kind: lattice_errors(kind) for kind in ("square", "hexagonal")}
    worst = max(exact for exact, _ in errors.values())
    details = "; ".join(
        f"{kind}: exact {exact:.2e} %, supersampled {SUPERSAMPLES}x{SUPERSAMPLES} {sampled:.3f} %"
        for kind, (exact, sampled) in errors.items()
    )
    return Figure(
        name="lattice-porosity",
        value=worst,
        unit="%",
        bound=f"< {BOUND_PERCENT} %",
        passed=worst < BOUND_PERCENT,
        details=details,
    )
