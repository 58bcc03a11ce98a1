"""Porosity rebuilt from the particles: what the wave model's porous mound is after a DEM stage.

The DEM runs planar spheres (centres in one x-z plane). Their cross-sections in that plane are
circles of the full radius r. For a CFD cell c = [x0, x1] x [z0, z1] the **areal solid fraction** is

    phi_c = (1 / |c|) * sum_i |D_i ∩ c|                                              (P1)

with D_i the disc of particle i and |c| = (x1 - x0)(z1 - z0). |D_i ∩ c| is computed exactly
(:mod:`orchestrator.coupling.cell_areas`). Contact overlaps of the DEM (< 1 % of r) are counted twice; parts of
discs outside the grid are not counted. A clump's discs are one union (``body``), their overlaps counted once.

A plane through sphere centres is far denser than the 3D packing it stands for (a hexagonal
layer of discs covers pi / (2 sqrt 3) = 0.91 of the plane, while a rubble mound has n ~ 0.38), so the
areal fraction is mapped to the wave model's volume porosity gamma_v (the paper's eq. 1-6) by one
factor kappa:

    gamma_v = clip(1 - kappa * phi, N_MIN, 1)                                          (P2)
    <gamma_v(kappa)>_mound,0 = n_0,  i.e. kappa = (1 - n_0) / <phi>_mound,0 unless cells clip   (P3)

where n_0 is the case's initial porosity (``mound.porosity``, 0.38 in the paper) and <phi>_mound,0
the mean areal solid fraction over the incipient mound's cells (:func:`mound_mask`; means are
area-weighted). kappa is fixed
once, on the incipient mound, and then reused for every stage, so compaction (more solid per cell)
shows up as a lower porosity, as in the paper's 0.38 -> 0.36. gamma_v >= N_MIN because a cell
of zero porosity has zero volume in the flume's geometry (measured here).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import ndimage
from scipy.optimize import brentq

from orchestrator.case.config import Case
from orchestrator.coupling.bodies import Bodies
from orchestrator.coupling.cell_areas import check_particles, solid_fraction, union_cell_areas
from orchestrator.coupling.particles import FLAG_MOUND, ParticleState
from orchestrator.flow.case_writing import mound_d50
from orchestrator.flow.mesh import MIN_POROSITY as N_MIN
from orchestrator.flow.mesh import FlumeGrid
from orchestrator.runtime.npz import save_npz


def upper_envelope(x_grid: np.ndarray, x: np.ndarray, z: np.ndarray, r: np.ndarray, floor: float) -> np.ndarray:
    """z_top(x) = max(floor, max_i z_i + sqrt(r_i^2 - (x - x_i)^2)) over discs with |x - x_i| <= r_i."""
    return _envelope(x_grid, x, z, r, floor, upper=True)


def lower_envelope(x_grid: np.ndarray, x: np.ndarray, z: np.ndarray, r: np.ndarray, ceiling: float) -> np.ndarray:
    """z_bottom(x) = min(ceiling, min_i z_i - sqrt(r_i^2 - (x - x_i)^2)) over discs covering x."""
    return _envelope(x_grid, x, z, r, ceiling, upper=False)


def _envelope(x_grid: np.ndarray, x: np.ndarray, z: np.ndarray, r: np.ndarray, fill: float, upper: bool) -> np.ndarray:
    x, z, r = check_particles(x, z, r)
    sign = 1.0 if upper else -1.0
    return sign * np.maximum(sign * fill, Arcs.of(x, sign * z, r).highest(np.asarray(x_grid, dtype=float)))


@dataclass(frozen=True)
class Arcs:
    """The upper halves of discs, sorted along x: the highest of them over any x (the upper envelope).

    Sorted once (:meth:`of`), evaluated at many points: the fixed bed's outline is needed at every
    force coupling, at the moving stones' x.
    """

    x: np.ndarray
    z: np.ndarray
    r: np.ndarray

    @classmethod
    def of(cls, x: np.ndarray, z: np.ndarray, r: np.ndarray) -> Arcs:
        order = np.argsort(x, kind="stable")
        return cls(*(np.ascontiguousarray(a[order], dtype=float) for a in (x, z, r)))

    def highest(self, points: np.ndarray) -> np.ndarray:
        """max_j z_j + sqrt(r_j^2 - (x - x_j)^2) over the discs with x_j - r_j <= x <= x_j + r_j, at each x of
        ``points`` (-inf where none covers it).

        Each point gathers the discs whose centre lies within the largest radius of it (a window of the
        sorted centres; the margin only widens it) and keeps those whose span holds it: the work is the
        number of point-disc pairs that near, not points x discs.
        """
        out = np.full(points.shape, -np.inf)
        if self.x.size == 0 or points.size == 0:
            return out
        reach = float(self.r.max()) * (1.0 + 1e-9) + 1e-12
        first = np.searchsorted(self.x, points - reach, side="left")
        count = np.searchsorted(self.x, points + reach, side="right") - first
        offsets = np.cumsum(count) - count
        total = int(offsets[-1] + count[-1])
        if total == 0:
            return out
        disc = np.arange(total) - np.repeat(offsets - first, count)
        at = np.repeat(points, count)
        r, dx = self.r[disc], at - self.x[disc]
        covered = (at >= self.x[disc] - r) & (at <= self.x[disc] + r)
        height = np.where(covered, self.z[disc] + np.sqrt(np.maximum(r**2 - dx**2, 0.0)), -np.inf)
        some = count > 0
        out[some] = np.maximum.reduceat(height, offsets[some])
        return out


def mound_mask(grid: FlumeGrid, x: np.ndarray, z: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Cells of the mound: centre between the lower and upper envelope of the mound's discs.

    Pass the mound's particles only (not the bed), so the mask follows the mound as it deforms.
    """
    top = upper_envelope(grid.xc, x, z, r, floor=-np.inf)
    bottom = lower_envelope(grid.xc, x, z, r, ceiling=np.inf)
    return (grid.zc[:, None] >= bottom[None, :]) & (grid.zc[:, None] <= top[None, :])


def area_mean(values: np.ndarray, areas: np.ndarray, mask: np.ndarray) -> float:
    """Area-weighted mean of ``values`` over the cells in ``mask``."""
    if not mask.any():
        raise ValueError("mask selects no cells (no mound particles inside the grid?)")
    return float(np.sum(values[mask] * areas[mask]) / np.sum(areas[mask]))


def outline_mask(grid: FlumeGrid, x: np.ndarray, z: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Cells inside the pile's outline: centre at or below the upper envelope of all discs (bed included).

    Open water above the stones is outside: no solid is smeared into it (:func:`coarse_grain`), so the
    flow over the crest is not retarded by porosity that is not there.
    """
    top = upper_envelope(grid.xc, x, z, r, floor=-np.inf)
    return grid.zc[:, None] <= top[None, :]


def coarse_grain(phi: np.ndarray, areas: np.ndarray, window: tuple[int, int],
                 inside: np.ndarray | None = None) -> np.ndarray:
    """Box average of phi over window = (rows, columns) cells (area-weighted), a representative volume.

    Cell-scale phi jumps between 0 (pore) and 1 (inside a stone) when cells are smaller than the
    stones; a continuum porosity needs an average over about a stone size along each axis. With
    ``inside`` (:func:`outline_mask`) the average runs over inside cells only and cells outside get phi
    = 0: the porosity stays sharp at the mound's outline. (1, 1) keeps phi.
    """
    rows, cols = window
    if rows < 1 or cols < 1:
        raise ValueError(f"window = {window} must be >= 1 cell along each axis")
    weight = areas if inside is None else areas * inside
    if (rows, cols) != (1, 1):
        solid = ndimage.uniform_filter(phi * weight, size=(rows, cols), mode="constant")
        total = ndimage.uniform_filter(weight, size=(rows, cols), mode="constant")
        phi = np.divide(solid, total, out=np.zeros_like(solid), where=total > 0)
    return phi if inside is None else np.where(inside, phi, 0.0)


def averaging_window(grid: FlumeGrid, length: float) -> tuple[int, int]:
    """(rows, columns) of the box that spans ``length`` metres along z and along x (at least one cell)."""
    return (max(1, math.ceil(length / float(grid.dz.min()) - 1e-9)),
            max(1, math.ceil(length / float(grid.dx.min()) - 1e-9)))


def calibration_factor(phi: np.ndarray, areas: np.ndarray, mask: np.ndarray, porosity: float) -> float:
    """kappa with <gamma_v(kappa)>_mound = n_0 (eq. P2-P3): maps the incipient mound to porosity n_0.

    Without clipping kappa = (1 - n_0) / <phi>_mound. Cells smaller than the stones can lie wholly
    inside one (phi = 1) and clip at N_MIN; then the mean is solved for kappa (it decreases
    monotonically with kappa), so the incipient mound still has exactly n_0.
    """
    if not 0.0 < porosity < 1.0:
        raise ValueError(f"porosity = {porosity} must be in (0, 1)")
    mean_phi = area_mean(phi, areas, mask)
    if mean_phi <= 0.0:
        raise ValueError("the mound's cells hold no solid: cannot calibrate the porosity")
    kappa = (1.0 - porosity) / mean_phi

    def excess(k: float) -> float:
        return area_mean(volume_porosity(phi, k), areas, mask) - porosity

    if excess(kappa) <= 0.0:
        return kappa
    solid = phi[mask][phi[mask] > 0.0]
    k_max = (1.0 - N_MIN) / solid.min()
    if excess(k_max) > 0.0:
        raise ValueError(
            f"cannot reach mound.porosity = {porosity}: even with every solid cell at {N_MIN} the mound's "
            f"mean porosity is {excess(k_max) + porosity:.3f} (too many empty cells; coarse-grain over more cells)"
        )
    return float(brentq(excess, kappa, k_max, xtol=1e-12))


def volume_porosity(phi: np.ndarray, kappa: float) -> np.ndarray:
    """gamma_v = clip(1 - kappa phi, N_MIN, 1) (eq. P2)."""
    if kappa <= 0.0:
        raise ValueError(f"kappa = {kappa} must be > 0")
    return np.clip(1.0 - kappa * phi, N_MIN, 1.0)


@dataclass(frozen=True)
class PorosityField:
    """The rebuilt porosity of one stage on the CFD grid.

    ``porosity`` (nz, nx) is what the wave stage takes: the per-cell thickness of
    :func:`orchestrator.flow.mesh.write_staircase` and, through :func:`orchestrator.flow.mesh.porosity_classes`,
    the drag/inertia zones. ``mound`` marks the mound's cells, ``mean_porosity`` is their area mean.
    """

    grid: FlumeGrid
    solid_fraction: np.ndarray
    porosity: np.ndarray
    mound: np.ndarray
    kappa: float
    mean_porosity: float

    def save(self, path: Path) -> None:
        save_npz(
            path,
            x_edges=self.grid.x,
            z_edges=self.grid.z,
            solid_fraction=self.solid_fraction,
            porosity=self.porosity,
            mound=self.mound,
            kappa=self.kappa,
            mean_porosity=self.mean_porosity,
        )

    @classmethod
    def load(cls, path: Path) -> PorosityField:
        with np.load(path) as d:
            return cls(
                grid=FlumeGrid(d["x_edges"], d["z_edges"]),
                solid_fraction=d["solid_fraction"],
                porosity=d["porosity"],
                mound=d["mound"],
                kappa=float(d["kappa"]),
                mean_porosity=float(d["mean_porosity"]),
            )


def rebuild_porosity(
    grid: FlumeGrid,
    x: np.ndarray,
    z: np.ndarray,
    r: np.ndarray,
    is_mound: np.ndarray,
    *,
    initial_porosity: float | None = None,
    kappa: float | None = None,
    window: tuple[int, int] = (1, 1),
    body: np.ndarray | None = None,
) -> PorosityField:
    """Particles -> per-cell volume porosity (eq. P1-P3), mound mask and mean mound porosity.

    The incipient mound passes ``initial_porosity`` (n_0, eq. P3) and kappa is calibrated; later
    stages pass that stage-1 ``kappa`` back so that porosity follows the packing. Exactly one of
    the two must be given. ``is_mound`` selects the mound's particles for the mask (all particles,
    bed included, carry solid). ``window`` (rows, columns) coarse-grains phi first over the cells inside
    the pile's outline (:func:`coarse_grain`, :func:`outline_mask`); cells outside it are open water. ``body``: a
    label per particle, the discs of one label one union (a clump, :func:`orchestrator.coupling.bodies.Bodies.labels`).
    """
    if (initial_porosity is None) == (kappa is None):
        raise ValueError("give exactly one of initial_porosity (incipient mound) or kappa (later stages)")
    x, z, r = check_particles(x, z, r)
    is_mound = np.asarray(is_mound, dtype=bool)
    if is_mound.shape != x.shape:
        raise ValueError(f"is_mound has shape {is_mound.shape}, expected {x.shape}")
    areas = grid.areas()
    solid = solid_fraction(grid, x, z, r) if body is None else union_cell_areas(grid, x, z, r, body) / areas
    phi = coarse_grain(solid, areas, window, outline_mask(grid, x, z, r))
    mask = mound_mask(grid, x[is_mound], z[is_mound], r[is_mound])
    if kappa is None:
        kappa = calibration_factor(phi, areas, mask, initial_porosity)
    porosity = volume_porosity(phi, kappa)
    return PorosityField(
        grid=grid,
        solid_fraction=phi,
        porosity=porosity,
        mound=mask,
        kappa=float(kappa),
        mean_porosity=area_mean(porosity, areas, mask),
    )


def case_porosity(case: Case, state: ParticleState, kappa: float | None,
                  bodies: Bodies | None = None) -> PorosityField:
    """The porosity field of ``case``'s flume rebuilt from a particle state (its mound stones, flag
    FLAG_MOUND; ``bodies`` its clumps), averaged over one D50; ``kappa`` None: calibrated so the mound's mean
    porosity is ``mound.porosity`` (the incipient mound), else the incipient mound's kappa (every later stage)."""
    assert case.mound is not None
    grid = FlumeGrid.from_flume(case.flume)
    return rebuild_porosity(
        grid, state.x[:, 0], state.x[:, 2], state.radius, state.flag == FLAG_MOUND,
        initial_porosity=case.mound.porosity if kappa is None else None, kappa=kappa,
        window=averaging_window(grid, mound_d50(case.mound)), body=None if bodies is None else bodies.labels(),
    )
