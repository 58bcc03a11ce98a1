"""Quarry-stone shapes as rigid clumps of overlapping spheres: a table of shapes and their geometry (pure numpy).

A clump is n spheres (radii r_i, centres c_i) whose centres lie in the flume's x-z plane (y = 0), so that its motion
under a 2-D flow stays planar. Centres are (n, 2) arrays of (x, z). Every measure here is of the union of the
spheres, overlaps counted once:

- volume V = integral over y of A(y), A(y) the area of the union of the discs of radii sqrt(r_i^2 - y^2) that the
  plane at y cuts from the spheres (:func:`union_volume`; the lens formula for two, :func:`lens_volume`);
- nominal diameter D_n = V^(1/3), the size the gradation means: D_n50 = (M50 / rho_s)^(1/3) (:func:`scaled`);
- area A_p projected normal to a flow direction theta in the x-z plane: the union of the spheres' shadows, discs of
  radii r_i on the plane normal to the flow (:func:`projected_area`);
- elongation L/T: L the largest distance between two points of the stone, T the smallest distance between two
  parallel planes that hold it, as EN 13383-2 measures armourstone with callipers (:func:`elongation`);
- blockiness BLc = V / (X Y Z), X Y Z the sides of the smallest box that holds it, one side normal to the flume's
  plane (:func:`blockiness`).

The shapes (:data:`SHAPES`) keep the elongation of armour and core stone: the Rock Manual (CIRIA, CUR, CETMEF 2007,
section 3.4, shape) gives L/T of quarried armourstone as typically 1.5-2.5, and EN 13383 grades armourstone by
the share of its stones with L/T > 3. A clump of spheres is rounder than quarry stone: its blockiness, 0.48-0.62 for the table,
sits inside the 0.4-0.7 quoted for armourstone (see docs/method/shapes.md on what of it was checked).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np

GAUSS_NODES = 48
"""Gauss-Legendre nodes per smooth piece of A(y): the volume has converged to 1e-9 of itself by then."""
ANGLES = 1440
"""Directions (over half a turn) searched for the smallest in-plane width and box: width error below 1e-5 of it."""


@dataclass(frozen=True)
class Shape:
    """A clump in units of its first sphere's radius: centres (x, z) and radii; ``about`` says which stone it
    stands for."""

    centres: tuple[tuple[float, float], ...]
    radii: tuple[float, ...]
    about: str

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array(self.centres, dtype=float), np.array(self.radii, dtype=float)


SHAPES: dict[str, Shape] = {
    "pair": Shape(((0.0, 0.0), (1.3, 0.0)), (1.0, 1.0), "a short stone, rounded at both ends"),
    "rod": Shape(((0.0, 0.0), (0.9, 0.0), (1.8, 0.0)), (1.0, 1.0, 1.0), "an elongated stone"),
    "tapered": Shape(((0.0, 0.0), (1.0, 0.1), (1.8, 0.25)), (1.0, 0.85, 0.65), "a wedge, thick at one end"),
    "bent": Shape(((0.0, 0.0), (1.0, 0.25), (2.0, 0.0)), (1.0, 0.9, 0.9), "a stone with a ridge"),
    "block": Shape(((0.0, 0.0), (1.1, 0.05), (0.05, 0.9), (1.05, 1.0)), (1.0, 0.95, 0.9, 0.95), "a blocky stone"),
    "slab": Shape(((0.0, 0.0), (0.8, 0.35), (1.6, 0.0), (2.4, 0.35)), (1.0, 1.0, 1.0, 1.0), "a flat, tabular stone"),
    "long": Shape(((0.0, 0.0), (0.8, 0.3), (1.6, 0.0), (2.4, 0.3), (3.1, 0.05), (1.2, -0.4)),
                  (1.0, 1.0, 1.0, 0.95, 0.8, 0.8), "a long irregular stone of six spheres"),
}
"""Quarry-stone clumps, 2-6 spheres each, elongation L/T 1.5-2.5 (tests hold them to it)."""

STONE_DRAG = 0.91 / 0.76
"""A stone's drag coefficient over a sphere's, on the area each projects normal to the flow: Schmeeckle, Nelson &
Shreve (2007) measured C_D = 0.91 on average over seven natural particles and 0.76 over spheres, near the bed of one
flume by one method (cubes 1.36). A clump is a rounded stand-in for quarry stone, so it takes the natural
particles' ratio, not the cubes'."""


def lens_volume(r1: float, r2: float, d: float) -> float:
    """Volume of the union of two spheres at centre distance d: V = 4/3 pi (r1^3 + r2^3) - V_lens, with the lens
    V_lens = pi (r1 + r2 - d)^2 (d^2 + 2 d (r1 + r2) - 3 (r1 - r2)^2) / (12 d) where they overlap."""
    whole = 4.0 / 3.0 * math.pi * (r1**3 + r2**3)
    if d >= r1 + r2:
        return whole
    if d <= abs(r1 - r2):
        return 4.0 / 3.0 * math.pi * max(r1, r2) ** 3
    lens = math.pi * (r1 + r2 - d) ** 2 * (d * d + 2 * d * (r1 + r2) - 3 * (r1 - r2) ** 2) / (12 * d)
    return whole - lens


def _covered_arcs(i: int, centres: np.ndarray, radii: np.ndarray) -> list[tuple[float, float]] | None:
    """Angular intervals of circle i's boundary inside another disc, or None if the whole disc is inside one
    (of identical discs, the first is kept)."""
    arcs = []
    for j in range(len(radii)):
        if j == i:
            continue
        dx, dz = centres[j] - centres[i]
        d = math.hypot(dx, dz)
        if d <= radii[j] - radii[i] and (d > 0 or radii[j] > radii[i] or j < i):
            return None
        if d >= radii[i] + radii[j] or d <= radii[i] - radii[j]:
            continue
        half = math.acos(max(-1.0, min(1.0, (radii[i] ** 2 + d * d - radii[j] ** 2) / (2 * radii[i] * d))))
        arcs.append((math.atan2(dz, dx) - half, math.atan2(dz, dx) + half))
    return arcs


def _free_arcs(covered: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """The complement of the covered intervals on [0, 2 pi)."""
    pieces = []
    for start, end in covered:
        start, end = start % (2 * math.pi), end % (2 * math.pi)
        pieces += [(start, end)] if start <= end else [(start, 2 * math.pi), (0.0, end)]
    free, at = [], 0.0
    for start, end in sorted(pieces):
        if start > at:
            free.append((at, start))
        at = max(at, end)
    if at < 2 * math.pi:
        free.append((at, 2 * math.pi))
    return free


def _boundary_arcs(centres: np.ndarray, radii: np.ndarray) -> list[tuple[float, float, float, float, float]]:
    """The union's boundary as arcs (c_x, c_z, r, t0, t1) of its circles, each lying in no other disc,
    anticlockwise."""
    centres, radii = np.asarray(centres, dtype=float).reshape(-1, 2), np.asarray(radii, dtype=float)
    arcs = []
    for i in np.flatnonzero(radii > 0):
        covered = _covered_arcs(int(i), centres, radii)
        if covered is not None:
            (cx, cz), r = centres[i], float(radii[i])
            arcs += [(float(cx), float(cz), r, t0, t1) for t0, t1 in _free_arcs(covered)]
    return arcs


def disc_union_area(centres: np.ndarray, radii: np.ndarray) -> float:
    """Area of the union of discs, exact: Green's theorem A = 1/2 oint (x dz - z dx) over the union's boundary,
    the arcs of each circle that lie in no other disc; an arc t0..t1 of the circle (c, r) gives
    1/2 [r c_x (sin t1 - sin t0) - r c_z (cos t1 - cos t0) + r^2 (t1 - t0)]."""
    return sum(0.5 * (r * cx * (math.sin(t1) - math.sin(t0)) - r * cz * (math.cos(t1) - math.cos(t0))
                      + r * r * (t1 - t0)) for cx, cz, r, t0, t1 in _boundary_arcs(centres, radii))


ARC_NODES = 32
"""Gauss-Legendre nodes per boundary arc for :func:`disc_union_moments`: its integrands are trigonometric
polynomials of degree <= 4, integrated to ~1e-20 of themselves over a whole turn."""


def disc_union_moments(centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """[A, int x dA, int z dA, int x^2 dA, int z^2 dA, int x z dA] of the union of discs, by Green's theorem over
    its boundary arcs (x = c_x + r cos t, z = c_z + r sin t): int x^a z^b dA = oint x^(a+1) z^b / (a+1) dz."""
    t, w = np.polynomial.legendre.leggauss(ARC_NODES)
    total = np.zeros(6)
    for cx, cz, r, t0, t1 in _boundary_arcs(centres, radii):
        ts = t0 + (t1 - t0) * (t + 1) / 2
        x, z, dz = cx + r * np.cos(ts), cz + r * np.sin(ts), r * np.cos(ts) * (t1 - t0) / 2
        total += np.array([x, x**2 / 2, x * z, x**3 / 3, x * z**2, x**2 * z / 2]) @ (w * dz)
    return total


@dataclass(frozen=True)
class Body:
    """A clump's rigid-body properties at unit density: volume, centre of mass (x, z) and the inertia tensor
    about it per unit density (axes x, y, z; y normal to the flume's plane)."""

    volume: float
    centre: np.ndarray
    inertia: np.ndarray


def _section_breaks(centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Heights y >= 0 where A(y) is not smooth: a sphere's pole (y = r_i) and where two sections' circles touch,
    rho_i +- rho_j = d with rho^2 = r^2 - y^2 (p = rho_i from p^2 - q^2 = r_i^2 - r_j^2 and p +- q = d)."""
    breaks = [0.0, *radii]
    for i in range(len(radii)):
        for j in range(i + 1, len(radii)):
            d = float(np.hypot(*(centres[j] - centres[i])))
            if d == 0:
                continue
            delta = radii[i] ** 2 - radii[j] ** 2
            for s in (d, delta / d, -delta / d):
                p, q = ((s + delta / s) / 2, (s - delta / s) / 2) if s else (-1.0, -1.0)
                if p >= 0 and q >= 0 and p <= radii[i]:
                    breaks.append(math.sqrt(radii[i] ** 2 - p * p))
    return np.unique(np.clip(breaks, 0.0, radii.max()))


def section_radii(radii: np.ndarray, y: float) -> np.ndarray:
    """rho_i = sqrt(r_i^2 - y^2) (0 beyond a pole): the discs the plane at distance y from the centres' plane cuts
    from the spheres."""
    return np.sqrt(np.clip(radii**2 - y * y, 0.0, None))


def section_area(centres: np.ndarray, radii: np.ndarray, y: float) -> float:
    """A(y): the area the plane at distance y from the centres' plane cuts from the union of the spheres."""
    return disc_union_area(centres, section_radii(radii, y))


def _through_sections(centres: np.ndarray, radii: np.ndarray, of_section: Callable[[float], Any], nodes: int) -> Any:
    """2 int_0^r_max f(y) dy of a measure f of the sections (a number or an array; f(-y) = f(y)): Gauss-Legendre
    quadrature of ``nodes`` points on each piece between the heights where the sections are not smooth
    (:func:`_section_breaks`)."""
    t, w = np.polynomial.legendre.leggauss(nodes)
    breaks = _section_breaks(centres, radii)
    total = 0.0
    for a, b in zip(breaks[:-1], breaks[1:]):
        ys = a + (b - a) * (t + 1) / 2
        total += (b - a) / 2 * sum(wk * of_section(yk) for wk, yk in zip(w, ys))
    return 2 * total


def union_volume(centres: np.ndarray, radii: np.ndarray, nodes: int = GAUSS_NODES) -> float:
    """V = 2 int_0^r_max A(y) dy, the volume of the union of spheres with centres in one plane, overlaps counted once,
    by :func:`_through_sections`; exact for one sphere (A is a polynomial there), converged for more."""
    centres, radii = np.asarray(centres, dtype=float).reshape(-1, 2), np.asarray(radii, dtype=float)
    return _through_sections(centres, radii, lambda y: section_area(centres, radii, y), nodes)


def rigid_body(centres: np.ndarray, radii: np.ndarray, nodes: int = GAUSS_NODES) -> Body:
    """The volume, centre of mass and inertia of the union of spheres with centres in the x-z plane, overlaps
    counted once (LIGGGHTS' rigid bodies sum their spheres and count overlaps twice). Each section y cuts the union
    of discs of :func:`section_radii`, whose moments :func:`disc_union_moments` gives; over y (symmetric, so the
    centre has y = 0 and I_xy = I_yz = 0) by :func:`union_volume`'s quadrature:
    I_xx = int (y^2 + z^2) dV, I_yy = int (x^2 + z^2) dV, I_zz = int (x^2 + y^2) dV, I_xz = -int x z dV, then moved
    to the centre of mass c by the parallel-axis theorem, I_c = I - V (|c|^2 E - c c^T)."""
    centres, radii = np.asarray(centres, dtype=float).reshape(-1, 2), np.asarray(radii, dtype=float)

    def moments(y: float) -> np.ndarray:
        section = disc_union_moments(centres, section_radii(radii, y))
        return np.append(section, y * y * section[0])

    volume, sx, sz, xx, zz, xz, yy = _through_sections(centres, radii, moments, nodes)
    c = np.array([sx / volume, 0.0, sz / volume])
    about_origin = np.array([[yy + zz, 0.0, -xz], [0.0, xx + zz, 0.0], [-xz, 0.0, xx + yy]])
    return Body(volume, c[[0, 2]], about_origin - volume * (c @ c * np.eye(3) - np.outer(c, c)))


def nominal_diameter(centres: np.ndarray, radii: np.ndarray) -> float:
    """D_n = V^(1/3), the side of the cube of the clump's volume."""
    return union_volume(centres, radii) ** (1 / 3)


def scaled(shape: Shape, dn: float) -> tuple[np.ndarray, np.ndarray]:
    """The shape's centres and radii scaled by s = D_n / V^(1/3), so that its nominal diameter is ``dn`` (its mass
    rho_s D_n^3)."""
    centres, radii = shape.arrays()
    factor = dn / nominal_diameter(centres, radii)
    return centres * factor, radii * factor


def projected_area(centres: np.ndarray, radii: np.ndarray, theta: float) -> float:
    """A_p(theta), the area of the clump's shadow on the plane normal to the flow direction (cos theta, sin theta) in
    the x-z plane: the union of discs of radii r_i centred at s_i = -x_i sin theta + z_i cos theta on that plane's
    in-flume axis (their other coordinate is y = 0)."""
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    across = centres @ np.array([-math.sin(theta), math.cos(theta)])
    return disc_union_area(np.column_stack([across, np.zeros_like(across)]), np.asarray(radii, dtype=float))


def _extents(centres: np.ndarray, radii: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Width of the clump along each in-plane direction (cos a, sin a): max(c.u + r) - min(c.u - r)."""
    along = centres @ np.vstack([np.cos(angles), np.sin(angles)])
    return (along + radii[:, None]).max(axis=0) - (along - radii[:, None]).min(axis=0)


def length(centres: np.ndarray, radii: np.ndarray) -> float:
    """L = max_ij (|c_i - c_j| + r_i + r_j), the largest distance between two points of the clump."""
    centres, radii = np.asarray(centres, dtype=float).reshape(-1, 2), np.asarray(radii, dtype=float)
    gaps = np.linalg.norm(centres[:, None] - centres[None], axis=2)
    return float((gaps + radii[:, None] + radii[None]).max())


def thickness(centres: np.ndarray, radii: np.ndarray, angles: int = ANGLES) -> float:
    """T, the smallest width over all directions n = (cos(phi) u, sin(phi)), u in the x-z plane, phi out of it.
    The width w = max_i(t a_i + r_i) + max_i(r_i - t a_i), a_i = c_i.u, t = cos(phi), is piecewise linear and convex
    in t, so its least value over t in [0, 1] is at t = 0 (2 r_max), t = 1, or where two of its lines cross;
    u is searched over ``angles`` directions."""
    centres, radii = np.asarray(centres, dtype=float).reshape(-1, 2), np.asarray(radii, dtype=float)
    best = 2 * float(radii.max())
    for a in np.linspace(0, math.pi, angles, endpoint=False):
        proj = centres @ np.array([math.cos(a), math.sin(a)])
        ts = [1.0]
        for i in range(len(radii)):
            for j in range(len(radii)):
                if proj[i] != proj[j]:
                    t = (radii[j] - radii[i]) / (proj[i] - proj[j])
                    ts += [t] if 0 < t < 1 else []
                    t = (radii[i] - radii[j]) / (proj[i] - proj[j])
                    ts += [t] if 0 < t < 1 else []
        t = np.array(ts)[:, None]
        widths = (t * proj + radii).max(axis=1) + (radii - t * proj).max(axis=1)
        best = min(best, float(widths.min()))
    return best


def elongation(centres: np.ndarray, radii: np.ndarray) -> float:
    """L/T, as EN 13383-2 measures it (:func:`length`, :func:`thickness`)."""
    return length(centres, radii) / thickness(centres, radii)


def blockiness(centres: np.ndarray, radii: np.ndarray, angles: int = ANGLES) -> float:
    """BLc = V / (X Y Z): the smallest box with one side Y = 2 r_max normal to the flume's plane, X Z its smallest
    in-plane rectangle over ``angles`` orientations."""
    centres, radii = np.asarray(centres, dtype=float).reshape(-1, 2), np.asarray(radii, dtype=float)
    turns = np.linspace(0, math.pi / 2, angles, endpoint=False)
    rectangle = (_extents(centres, radii, turns) * _extents(centres, radii, turns + math.pi / 2)).min()
    return union_volume(centres, radii) / (float(rectangle) * 2 * float(radii.max()))


def rotated(centres: np.ndarray, angle: float) -> np.ndarray:
    """The centres turned by ``angle`` about the y axis, in the x-z plane (x towards z positive)."""
    c, s = math.cos(angle), math.sin(angle)
    return np.asarray(centres, dtype=float) @ np.array([[c, s], [-s, c]])


def place(shape: Shape, dn: float, at: tuple[float, float], rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray,
                                                                                               float]:
    """One stone of ``shape`` with nominal diameter ``dn``, turned about the y axis by an angle drawn uniformly in
    [0, 2 pi) from ``rng``, its reference point (the mean of the sphere centres weighted by r^3; LIGGGHTS finds the
    centre of mass itself) at ``at`` (x, z). Returns the centres (n, 2), the radii and the angle."""
    centres, radii = scaled(shape, dn)
    middle = (centres * radii[:, None] ** 3).sum(axis=0) / (radii**3).sum()
    angle = float(rng.uniform(0.0, 2 * math.pi))
    return rotated(centres - middle, angle) + np.asarray(at, dtype=float), radii, angle


NOMINAL_PER_RADIUS = (4.0 / 3.0 * math.pi) ** (1.0 / 3.0)
"""D_n / r of a sphere: a gradation's grade of radius r keeps its mass as clumps of this nominal diameter."""


def contact_mass(distance: np.ndarray, radius: np.ndarray, volume: np.ndarray, inertia: np.ndarray,
                 stiffness_ratio: float) -> np.ndarray:
    """The mass a contact on a sphere of a planar rigid clump sets in motion, as the normal stiffness K_n sees it
    (per unit density, elementwise over spheres): the step limit sqrt(m / K_n) of a clump takes this m.

    A force along a line at distance d from the centre of mass of a body of mass V and inertia I_yy (turning about
    y only, as ``fix rigid`` here lets it) accelerates its point of action as a mass m with 1 / m = 1 / V + d^2 / I_yy.
    A normal force on sphere i (centre at ``distance`` d_i from the clump's centre, radius r_i) acts along a line
    through c_i, at most d_i from the centre: m_n = 1 / (1 / V + d_i^2 / I_yy). A tangential force acts at the
    contact point, at most d_i + r_i from it: m_t = 1 / (1 / V + (d_i + r_i)^2 / I_yy), on the stiffness
    K_s = ``stiffness_ratio`` K_n, which K_n sees as m_t / ratio. The smaller of the two."""
    normal = 1.0 / (1.0 / volume + distance**2 / inertia)
    tangential = 1.0 / (1.0 / volume + (distance + radius) ** 2 / inertia)
    return np.minimum(normal, tangential / stiffness_ratio)


@cache
def table_contact_mass(stiffness_ratio: float) -> float:
    """The smallest :func:`contact_mass` over the table's shapes at D_n = 1 (per unit density; a clump of D_n
    scales it by D_n^3)."""
    masses = []
    for name in SHAPES:
        centres, radii, body, _ = unit_shape(name)
        masses.append(contact_mass(np.hypot(*(centres - body.centre).T), radii, body.volume, body.inertia[1, 1],
                                   stiffness_ratio).min())
    return float(min(masses))


def grade_extremes(radius: float) -> tuple[float, float]:
    """(the longest L, the smallest sphere radius) over the table's clumps of the grade of sphere radius ``radius``."""
    scaled_all = [scaled(s, NOMINAL_PER_RADIUS * radius) for s in SHAPES.values()]
    return max(length(c, r) for c, r in scaled_all), min(float(r.min()) for _, r in scaled_all)


AREA_ANGLES = 360
"""Flow directions over half a turn at which a clump's projected area is tabulated (a shadow repeats after half a
turn), k pi / AREA_ANGLES; between them linearly: the area is smooth in the direction away from the few where two
shadows meet."""


def area_table(centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """A_p at the AREA_ANGLES flow directions (:func:`projected_area`)."""
    return np.array([projected_area(centres, radii, k * math.pi / AREA_ANGLES) for k in range(AREA_ANGLES)])


@cache
def unit_shape(name: str) -> tuple[np.ndarray, np.ndarray, Body, np.ndarray]:
    """The table's shape ``name`` at D_n = 1 with its centre of mass at the origin: centres, radii, its rigid body and
    its area table (computed once: a mound's clumps are these scaled and turned, :func:`turned`)."""
    centres, radii = scaled(SHAPES[name], 1.0)
    centres = centres - rigid_body(centres, radii).centre
    return centres, radii, rigid_body(centres, radii), area_table(centres, radii)


def turned(name: str, dn: float, steps: int) -> tuple[np.ndarray, np.ndarray, Body, np.ndarray]:
    """:func:`unit_shape` scaled to D_n = ``dn`` and turned about y by ``steps`` pi / AREA_ANGLES (so that its area
    table is the unit one's, shifted and scaled, with no interpolation): centres, radii, rigid body, area table."""
    centres, radii, body, area = unit_shape(name)
    angle = steps * math.pi / AREA_ANGLES
    c, s = math.cos(angle), math.sin(angle)
    turn = np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])
    rigid = Body(body.volume * dn**3, rotated(body.centre[None], angle)[0] * dn, dn**5 * turn @ body.inertia @ turn.T)
    return rotated(centres, angle) * dn, radii * dn, rigid, dn**2 * np.roll(area, steps % AREA_ANGLES)
