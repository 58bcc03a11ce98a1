"""Hydrodynamic forces on the DEM particles (paper eq. 7-9 and 28-30): pure numpy kernels.

Vectors are in the flume's x-z plane, shape (n, 2) as (x, z) components; z is up. The particle
feels the pore velocity: :class:`FlowField` converts a superficial export (``velocity`` field of
the kinematics file) to pore velocity, U_pore = U_superficial / n (and the same for dU/dt).

How the paper's equation of motion (eq. 28-29) is split between LIGGGHTS and these kernels:
the added mass M'_i = C_a rho v_i with C_a = C_M - 1 (the fluid that the stone drags along; the
rest of C_M is the Froude-Krylov part) is carried as inertia by LIGGGHTS (the particle's mass is
(rho_p + C_a rho) v_i, see :func:`inertial_density`), and the right-hand side -- wave force f_i
plus the buoyant weight -- is the external force given here. Every fluid term is scaled by the
water fraction alpha where the flow is sampled, so a stone above the surface feels only gravity.

Where the flow is sampled (:func:`exposure`, :func:`blend_exposed`): the wave model resolves the mound
as a porous continuum on cells about one stone in size, so the cell velocity at a crest stone's centre is
the retarded pore flow, not the flow the stone stands in (measured on the kim2008 crest: 0.44 x the
velocity one D50 above it, i.e. 0.2 x the drag). A stone on the mound's surface is driven by the flow it
protrudes into: its drag and lift take the velocity at a reference height above the mound surface
(``morison.reference_height`` stone diameters above its top, 0.5 by default: one diameter above the
centre of a stone whose top is the surface, clear of the porous interface cell), a buried stone the pore velocity at its centre,
blended linearly in between by its exposure. This follows the practice of stone-stability criteria, which
relate incipient motion to the near-bed velocity of the flow over the stones (Izbash 1930/1935's
U_c = C sqrt(2 g Delta D) with the velocity "near the stone"; Hofland 2005, who showed entrainment of
armour stones is governed by the flow within a few stone diameters above the bed, not inside the pores);
``vofdem verify incipient-motion`` checks the threshold this gives against the moment balance and
Izbash's band, ``vofdem verify stability`` the damage against Van der Meer's submerged-breakwater curve.
Lift acts on the exposed part only (a buried stone has the same pressure all round).

The record knows the flow over the mound it was computed on, and inside that mound only the pore flow.
A reference point is therefore raised, where needed, until the sample reads open water of the record only
(:meth:`FlowField.above_pores`). This matters twice: the export grid is coarser than a stone along x
(4 cm against D_n50 2.6 cm in cases/stability), so on a slope the interpolation reached into the porous
column beside a point that is itself in open water (22 of 88 exposed stones of an intact stability mound,
by up to 3.3 cm); and a stone laid bare by erosion sits below the outline the record was computed on,
where it read the pore flow (n 0.35-0.46 at the crest edge of a damaged mound), so that, with the record
repeated, damage stopped once the first stones had gone. Raised, such a stone takes the flow just above
the former surface, with no shelter of the scar: the best the record offers, not a resolved scar flow,
which needs a new wave run over the deformed mound (``stages.rebuild = "adaptive"``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from orchestrator.coupling.porosity import Arcs
from orchestrator.flow.kinematics import Kinematics
from orchestrator.physics.relations import GRAVITY


def projected_area(radius: np.ndarray) -> np.ndarray:
    """A = pi r^2, the projected area of a sphere (eq. 7, 9)."""
    return np.pi * np.asarray(radius) ** 2


def volume(radius: np.ndarray) -> np.ndarray:
    """v = 4/3 pi r^3, the sphere volume (eq. 8, 29)."""
    return 4.0 / 3.0 * np.pi * np.asarray(radius) ** 3


def drag_force(rho: float, area: np.ndarray, c_d: float | np.ndarray, u_rel: np.ndarray) -> np.ndarray:
    """Eq. 7: F_d = 1/2 rho A C_D U_D |U_D|, U_D the fluid velocity relative to the particle, (n, 2)."""
    speed = np.sqrt(np.einsum("ij,ij->i", u_rel, u_rel))
    return (0.5 * rho * c_d * area * speed)[:, None] * u_rel


def inertia_force(rho: float, vol: np.ndarray, c_m: float, dudt: np.ndarray) -> np.ndarray:
    """Eq. 8: F_i = rho V C_M dU/dt, the fluid acceleration dU/dt at the particle centre, (n, 2)."""
    return (rho * c_m * vol)[:, None] * dudt


def lift_force(rho: float, area: np.ndarray, c_l: float | np.ndarray, u_rel: np.ndarray) -> np.ndarray:
    """Eq. 9: F_l = 1/2 rho A C_L U_D^2, acting upward (+z) with U_D^2 = |U_D|^2, (n, 2); C_L may vary per particle."""
    out = np.zeros_like(u_rel)
    out[:, 1] = 0.5 * rho * c_l * area * np.einsum("ij,ij->i", u_rel, u_rel)
    return out


def buoyant_weight(rho_p: float, rho: float, vol: np.ndarray, alpha: np.ndarray, g: float = GRAVITY) -> np.ndarray:
    """Eq. 29's last term, -v (rho_p - rho) g along z, with the buoyancy scaled by the water fraction alpha."""
    out = np.zeros((np.size(vol), 2))
    out[:, 1] = -(rho_p - alpha * rho) * vol * g
    return out


def added_mass_coefficient(c_m: float) -> float:
    """C_a = C_M - 1: the added-mass part of the inertia coefficient (M'_i = C_a rho v_i in eq. 28-29)."""
    return max(c_m - 1.0, 0.0)


def inertial_density(rho_p: float, rho: float, c_m: float) -> float:
    """(M_i + M'_i) / v_i of eq. 28-29: the density LIGGGHTS integrates the motion with."""
    return rho_p + added_mass_coefficient(c_m) * rho


def morison_force(
    radius: np.ndarray,
    velocity: np.ndarray,
    fluid_u: np.ndarray,
    fluid_dudt: np.ndarray,
    alpha: np.ndarray,
    rho: float,
    rho_p: float,
    c_d: float,
    c_m: float,
    c_l: float | np.ndarray,
    g: float = GRAVITY,
    submerged: np.ndarray | None = None,
) -> np.ndarray:
    """Right-hand side of eq. 28-29 without the contacts: alpha (F_d + F_i + F_l) + buoyant weight, (n, 2).

    ``velocity`` is the particle's (x, z) velocity, ``fluid_u``/``fluid_dudt`` the fluid velocity and its
    material acceleration DU/Dt where the stone's flow is sampled (:func:`blend_exposed`), ``alpha`` the
    water fraction there; ``submerged`` the water fraction at the stone's centre, which sets its buoyancy
    (default ``alpha``). ``c_l`` may be per particle (lift on the exposed part only).
    """
    return body_force(projected_area(radius), volume(radius), velocity, fluid_u, fluid_dudt, alpha, rho, rho_p, c_d,
                      c_m, c_l, g, submerged)


def body_force(area: np.ndarray, vol: np.ndarray, velocity: np.ndarray, fluid_u: np.ndarray, fluid_dudt: np.ndarray,
               alpha: np.ndarray, rho: float, rho_p: float, c_d: float | np.ndarray, c_m: float,
               c_l: float | np.ndarray,
               g: float = GRAVITY, submerged: np.ndarray | None = None) -> np.ndarray:
    """:func:`morison_force` on bodies of any shape: drag and lift (eq. 7, 9) on the area ``area`` projected normal
    to the relative flow, inertia and buoyant weight (eq. 8, 29) on the volume ``vol``, (n, 2); ``c_d`` one for all
    or one per body."""
    u_rel = fluid_u - velocity
    wave = (drag_force(rho, area, c_d, u_rel) + inertia_force(rho, vol, c_m, fluid_dudt)
            + lift_force(rho, area, c_l, u_rel))
    return alpha[:, None] * wave + buoyant_weight(rho_p, rho, vol, alpha if submerged is None else submerged, g)


def surface_height(x: np.ndarray, centres: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """z_s(x) = max_j z_j + sqrt(r_j^2 - (x - x_j)^2), the upper outline of the discs over each x (n,).

    ``centres`` (m, 2) as (x, z). Where no disc covers x the outline is -inf.
    """
    return Arcs.of(centres[:, 0], centres[:, 1], radius).highest(np.asarray(x, dtype=float))


OUTLINE_TOLERANCE = 0.02
"""How far (in diameters D of the smallest moving stone) any stone may move before :class:`Outline` computes
the outline again. Between computations, with every stone moved by at most d = 0.02 D, a stone's exposure is
off by (2 d + sqrt(4 r d)) / D at most (an arc is steepest at its edge), by about 2 d / D = 0.04 where the
outline is smooth."""


class Outline:
    """The pile's outline z_s (:func:`surface_height`) over the moving stones, kept while the pile stands still.

    The outline changes on the time scale of the stones' motion -- once a mound has settled, a stone moves a
    fraction of its size over many wave periods -- far slower than the coupling interval (about a hundred
    DEM steps, a hundredth of a wave period), so computing it at every coupling (the largest part of the
    exposure sampling's cost) is wasted work. It is computed again when a stone that shapes it has moved more
    than ``tolerance`` (m) since the last computation, when that set of stones changes (stones passing
    between MPI ranks), or after :meth:`forget`. Between computations each stone keeps the outline height
    over it: when nothing has moved the exposure is exactly that of a fresh computation.

    The held-fixed bed never moves: the few of its discs that can reach the outline (:func:`outline_discs`)
    are found and sorted once.
    """

    def __init__(self, fixed_centres: np.ndarray, fixed_radius: np.ndarray, tolerance: float) -> None:
        top = outline_discs(fixed_centres, fixed_radius)
        self.fixed = Arcs.of(fixed_centres[top, 0], fixed_centres[top, 1], np.asarray(fixed_radius)[top])
        self.tolerance = tolerance
        self.updates = 0  # how often the outline was computed (for tests and profiling)
        self._key: tuple[int, np.ndarray, np.ndarray] | None = None
        self._surface = np.zeros(0)

    def forget(self) -> None:
        """Compute the outline afresh at the next call (a run continued from a restart does, so an unbroken one must too)."""
        self._key = None

    def surface(self, n: int, ids: np.ndarray, centres: np.ndarray, radius: np.ndarray) -> np.ndarray:
        """z_s over the first ``n`` of the moving stones ``ids`` (centres (m, 2) as (x, z), ``radius`` (m,)).

        The first ``n`` are the stones forced here; the others (MPI ghost atoms) only shape the outline.
        """
        if self._key is not None:
            count, ids0, centres0 = self._key
            if (count == n and np.array_equal(ids, ids0)
                    and np.max(np.sum((centres - centres0) ** 2, axis=1), initial=0.0) <= self.tolerance**2):
                return self._surface
        x = centres[:n, 0]
        moving = Arcs.of(centres[:, 0], centres[:, 1], radius)
        self._surface = np.maximum(self.fixed.highest(x), moving.highest(x))
        self._key = (n, ids.copy(), centres.copy())
        self.updates += 1
        return self._surface


def outline_discs(centres: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """Which discs can reach the upper outline z_s(x) of :func:`surface_height` (bool mask, (m,)).

    A disc j is left out when the others kept so far stand at least as high as its top z_j + r_j over
    its whole width [x_j - r_j, x_j + r_j]: its arc is then never above their outline, so the outline of
    the discs kept equals that of all of them, exactly. Discs are tried from the lowest top up, each
    against those still kept (a sufficient test: two coincident discs both stay). For the fixed bed, whose outline is
    needed at every coupling, this leaves about its top layer.
    """
    x, z, r = centres[:, 0], centres[:, 1], np.asarray(radius, dtype=float)
    keep = np.ones(x.size, dtype=bool)
    for j in np.argsort(z + r, kind="stable"):
        top = z[j] + r[j]
        others = keep.copy()
        others[j] = False
        others &= (z + r >= top) & (np.abs(x - x[j]) <= r + r[j])
        if not others.any():
            continue
        # Where disc k's arc is at or above ``top``: |x - x_k| <= w_k.
        w = np.sqrt(np.maximum(r[others] ** 2 - np.maximum(top - z[others], 0.0) ** 2, 0.0))
        lo, hi = x[others] - w, x[others] + w
        order = np.argsort(lo)
        reach = x[j] - r[j]
        for a, b in zip(lo[order], hi[order]):
            if a > reach:
                break
            reach = max(reach, b)
        if reach >= x[j] + r[j]:
            keep[j] = False
    return keep


def exposure(top: np.ndarray, surface: np.ndarray, diameter: np.ndarray) -> np.ndarray:
    """e = clip(1 - (z_s - z_top) / D, 0, 1): 1 for a stone whose top is the surface over its centre,
    0 for one buried a diameter or more below it (z_top = z + r, z_s of :func:`surface_height`)."""
    return np.clip(1.0 - (surface - top) / diameter, 0.0, 1.0)


def reference_points(centres: np.ndarray, radius: np.ndarray, surface: np.ndarray, height: float) -> np.ndarray:
    """(x_i, max(z_s, z_i + r_i) + height 2 r_i): where an exposed stone's flow is sampled, (n, 2);
    ``height`` in stone diameters above the surface over the stone."""
    top = np.maximum(surface, centres[:, 1] + radius)
    return np.column_stack([centres[:, 0], top + height * 2.0 * radius])


def blend_exposed(e: np.ndarray, centre: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """(1 - e) value_centre + e value_reference, row by row (values (n,) or (n, k))."""
    w = e.reshape(-1, *([1] * (centre.ndim - 1)))
    return (1.0 - w) * centre + w * reference


Flow = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""What a stone's forcing is made of where it is sampled: U (n, 2), DU/Dt (n, 2), the water fraction alpha (n,)
there, and the water fraction at the stone's centre (n,), which sets its buoyancy."""


def blend_records(old: Flow, new: Flow, s: float, length: float) -> Flow:
    """The flow of two independent seas joined over ``length`` seconds, ``s`` seconds into the join.

    A storm's realisations are independent seas, so the flow of one does not run on into the next; joined by
    weights cos(theta) and sin(theta), theta = pi s / (2 length), U keeps the variance of either sea all
    through the join (Var = cos^2 + sin^2 = 1 for independent seas of equal variance) where a linear
    cross-fade would calm it by half in its middle. DU/Dt is the derivative of the joined U: the weighted
    accelerations plus the weights' own rate, theta' (-sin theta U_old + cos theta U_new). The water
    fractions are weighted by cos^2 and sin^2, which add up to one. ``s`` past ``length`` is the new sea alone.
    """
    if s >= length:
        return new
    theta = 0.5 * np.pi * max(s, 0.0) / length
    c, w = np.cos(theta), np.sin(theta)
    rate = 0.5 * np.pi / length
    (u0, a0, alpha0, sub0), (u1, a1, alpha1, sub1) = old, new
    return (c * u0 + w * u1, c * a0 + w * a1 + rate * (w * -u0 + c * u1),
            c * c * alpha0 + w * w * alpha1, c * c * sub0 + w * w * sub1)


def material_acceleration(U: np.ndarray, dUdt: np.ndarray, dx: float, dz: float) -> np.ndarray:
    """DU/Dt = dU/dt + u dU/dx + w dU/dz on a regular grid, U and dU/dt shaped (nt, nz, nx, 2).

    The inertia of eq. 8 is the fluid's acceleration following the flow (the pressure gradient that
    accelerates it also pushes the stone); the convective part is as large as the local one where the
    flow speeds up over the crest edge. Gradients by second-order central differences (one-sided at the
    grid's edges); an axis of one point contributes nothing.
    """
    out = np.array(dUdt, dtype=float, copy=True)
    for axis, spacing, component in ((2, dx, 0), (1, dz, 1)):
        if U.shape[axis] > 1:
            out += U[..., component:component + 1] * np.gradient(U, spacing, axis=axis, edge_order=1)
    return out


def terminal_velocity(radius: float, rho_p: float, rho: float, c_d: float, g: float = GRAVITY) -> float:
    """Settling speed where eq. 7 balances the buoyant weight: v_t = sqrt(8 r g (rho_p - rho) / (3 rho C_D))."""
    return float(np.sqrt(8 * radius * g * (rho_p - rho) / (3 * rho * c_d)))


IZBASH_EXPOSED, IZBASH_EMBEDDED = 0.86, 1.20
"""Izbash's coefficients C of U_c = C sqrt(2 g Delta D): a stone lying exposed on others, one embedded among them."""
IZBASH_CENTRE = float(np.sqrt(IZBASH_EXPOSED * IZBASH_EMBEDDED))
"""The band's geometric centre, 1.016: the threshold of a typical stone of a mound's surface."""


def pivot_threshold(radius: float, bed_radius: float, rho_p: float, rho: float, c_d: float, c_l: float,
                    rolling_friction: float, g: float = GRAVITY) -> float:
    """Current speed U_c at which a sphere of ``radius`` on two touching bed spheres rolls out (moment balance).

    The stone rests on the two supports at the pivot angle theta from the vertical, sin theta = r_b / (R + r_b).
    About the downstream contact, with drag F_D = 1/2 rho A C_D U^2 (eq. 7) and lift F_L = (C_L / C_D) F_D
    (eq. 9) at the centre, the buoyant weight W' = (rho_p - rho) g V and the rolling resistance
    mu_r R_eff F_n (R_eff = R r_b / (R + r_b), F_n the contact's normal force):

        F_D / (W' - F_L) = (sin theta + mu' cos theta) / (cos theta - mu' sin theta) = G,   mu' = mu_r R_eff / R

    so F_D = W' G / (1 + G C_L / C_D).
    """
    theta = np.arcsin(bed_radius / (radius + bed_radius))
    mu = rolling_friction * (radius * bed_radius / (radius + bed_radius)) / radius
    ratio = (np.sin(theta) + mu * np.cos(theta)) / (np.cos(theta) - mu * np.sin(theta))
    weight = (rho_p - rho) * g * float(volume(radius))
    drag = weight * ratio / (1.0 + ratio * c_l / c_d)
    return float(np.sqrt(2.0 * drag / (rho * float(projected_area(radius)) * c_d)))


def body_pivot_threshold(weight: float, area: float, along: float, above: float, rho: float, c_d: float,
                         c_l: float) -> float:
    """Current speed U_c at which a body with its drag and lift through its centre of mass tips over its downstream
    pivot (moment balance, no rolling resistance): the centre ``along`` (m) upstream of the pivot and ``above`` (m)
    over it, W' its buoyant weight, A its area normal to the current,

        1/2 rho A U_c^2 (C_D above + C_L along) = W' along      (eq. 7, 9 about the pivot).
    """
    return math.sqrt(2.0 * weight * along / (rho * area * (c_d * above + c_l * along)))


def izbash_speed(coefficient: float, diameter: float, rho_p: float, rho: float, g: float = GRAVITY) -> float:
    """Izbash's threshold U_c = C sqrt(2 g Delta D), Delta = rho_p / rho - 1 (D the nominal diameter)."""
    return coefficient * float(np.sqrt(2.0 * g * (rho_p / rho - 1.0) * diameter))


def izbash_coefficient(speed: float, diameter: float, rho_p: float, rho: float, g: float = GRAVITY) -> float:
    """Izbash's C of a threshold ``speed``: U_c / sqrt(2 g Delta D), the inverse of :func:`izbash_speed`."""
    return speed / izbash_speed(1.0, diameter, rho_p, rho, g)


def izbash_band(diameter: float, rho_p: float, rho: float, g: float = GRAVITY) -> tuple[float, float]:
    """(exposed, embedded) Izbash velocities C sqrt(2 g Delta D)."""
    return (izbash_speed(IZBASH_EXPOSED, diameter, rho_p, rho, g), izbash_speed(IZBASH_EMBEDDED, diameter, rho_p, rho, g))


def rolling_resistance_for_threshold(radius: float, speed: float, rho_p: float, rho: float, c_d: float,
                                     c_l: float, g: float = GRAVITY) -> float:
    """The rolling resistance mu_r with which a sphere of ``radius`` resting on two of its own size (the pocket
    of a mound's surface) starts to roll at ``speed``: :func:`pivot_threshold` inverted.

    The threshold rises monotonically with mu_r, from the bare pivot's (mu_r = 0) to infinity where
    mu' tan theta = 1 (mu_r = 2 sqrt(3) for equal spheres, theta = 30 deg); a speed below the bare
    pivot's cannot be reached by rolling resistance and is refused.
    """
    from scipy.optimize import brentq

    def excess(mu_r: float) -> float:
        return pivot_threshold(radius, radius, rho_p, rho, c_d, c_l, mu_r, g) - speed

    bare = excess(0.0) + speed
    if bare > speed:
        raise ValueError(f"a threshold of {speed:.3f} m/s is below that of a frictionless pivot ({bare:.3f} m/s): "
                         "no rolling resistance gives it")
    return float(brentq(excess, 0.0, 2.0 * np.sqrt(3.0) * (1.0 - 1e-9), xtol=1e-6))


@dataclass(frozen=True)
class FlowField:
    """The exported kinematics as something to sample at particle centres and times.

    Linear in x, z and t: trilinear on the (t, z, x) grid, one gather of the 8 corners' five values
    per point (cheaper here than ``map_coordinates`` once per field). Points outside the grid take
    the nearest grid value. Times past the record repeat it periodically with period t[-1] - t[0]:
    the wave stage exports a whole number of wave periods so that the last frame is the first again.
    """

    t0: float
    dt: float
    period: float
    x0: float
    dx: float
    z0: float
    dz: float
    data: np.ndarray  # (nt, nz, nx, 5): u, w, Du/Dt, Dw/Dt (pore), alpha -- a point's values side by side
    open_from: np.ndarray  # (nx,): each column's first grid row above the record's porous zone (nz: none)

    @classmethod
    def from_kinematics(cls, kin: Kinematics) -> FlowField:
        for name, axis in (("x", kin.x), ("z", kin.z), ("t", kin.t)):
            if axis.size > 1 and not np.allclose(np.diff(axis), axis[1] - axis[0], rtol=1e-6, atol=1e-12):
                raise ValueError(f"kinematics.{name} must be equally spaced")
        u = kin.pore_velocity()
        dudt = kin.dUdt if kin.velocity == "pore" else kin.dUdt / kin.porosity[None, :, :, None]

        def step(axis: np.ndarray) -> float:
            return float(axis[1] - axis[0]) if axis.size > 1 else 1.0

        dudt = material_acceleration(u, dudt, step(kin.x), step(kin.z))
        data = np.concatenate([u, dudt, kin.alpha[..., None]], axis=-1).astype(float)

        porous = kin.porosity < 1.0
        # open_from = nz in a column porous up to its top row: it has no open water to read.
        highest = np.where(porous.any(axis=0), kin.z.size - 1 - np.argmax(porous[::-1], axis=0), -1)
        return cls(float(kin.t[0]), step(kin.t), float(kin.t[-1] - kin.t[0]), float(kin.x[0]), step(kin.x),
                   float(kin.z[0]), step(kin.z), np.ascontiguousarray(data), highest + 1)

    def time_index(self, t: float) -> float:
        """Fractional frame index of time t, the record repeated periodically."""
        if self.period <= 0:
            return 0.0
        return ((t - self.t0) % self.period) / self.dt

    def above_pores(self, xz: np.ndarray) -> np.ndarray:
        """Points ``xz`` (n, 2) with z raised, where needed, to the lowest height at which :meth:`sample`
        interpolates between open-water rows of the record only (porosity 1 in both columns around x).
        Unchanged where a column has no open row (a record porous up to its top)."""
        nz, nx = self.data.shape[1:3]
        frac = np.clip((xz[:, 0] - self.x0) / self.dx, 0.0, nx - 1)
        low = np.minimum(frac.astype(np.intp), max(nx - 2, 0))
        row = np.maximum(self.open_from[low], self.open_from[np.minimum(low + 1, nx - 1)])
        floor = np.where(row < nz, self.z0 + row * self.dz, -np.inf)
        return np.column_stack([xz[:, 0], np.maximum(xz[:, 1], floor)])

    def sample(self, t: float, xz: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pore velocity (n, 2), its material acceleration (n, 2) and alpha (n,) at points ``xz`` (n, 2), time t."""
        out = self.values(t, xz)
        return out[:, 0:2], out[:, 2:4], out[:, 4]

    def values(self, t: float, xz: np.ndarray) -> np.ndarray:
        """:meth:`sample`'s three side by side, (n, 5): u, w, Du/Dt, Dw/Dt, alpha (clipped to 0-1)."""
        nt, nz, nx, _ = self.data.shape
        # Lower neighbour and weight along t (one time for every point), z and x; clamped to the grid; an axis of
        # one frame/row/column has weight 0.
        ft = min(max(self.time_index(t), 0.0), nt - 1)
        it = min(int(ft), max(nt - 2, 0))
        wt = min(ft - it, 1.0) if nt > 1 else 0.0
        (iz, wz), (ix, wx) = (_axis((xz[:, k] - origin) / step, size) for k, origin, step, size in
                              ((1, self.z0, self.dz, nz), (0, self.x0, self.dx, nx)))
        base = (it * nz + iz) * nx + ix
        # The 8 corners in the order t, z, x (outer to inner), each one's weight at * az * ax.
        index = base[None, :] + self._corner_offsets[:, None]
        t_pair = np.array([1 - wt, wt])
        weight = (t_pair[:, None, None, None] * np.stack([1 - wz, wz])[None, :, None, :]
                  * np.stack([1 - wx, wx])[None, None, :, :]).reshape(8, -1)
        # One gather of the 8 corners' five values (np.take: ~3x faster than fancy indexing here).
        out = np.einsum("kn,knc->nc", weight, np.take(self.data.reshape(-1, 5), index, axis=0))
        np.clip(out[:, 4], 0.0, 1.0, out=out[:, 4])
        return out

    @cached_property
    def _corner_offsets(self) -> np.ndarray:
        """Flat-index offsets of a cell's 8 corners from its lower one, t, z, x outer to inner (an axis of one
        point adds nothing)."""
        nt, nz, nx, _ = self.data.shape
        strides = (nz * nx if nt > 1 else 0, nx if nz > 1 else 0, 1 if nx > 1 else 0)
        return np.array([ct * strides[0] + cz * strides[1] + cx * strides[2]
                         for ct in (0, 1) for cz in (0, 1) for cx in (0, 1)], dtype=np.intp)


def _axis(frac: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """Lower grid index and weight of fractional positions along an axis of ``size`` points (clamped to it)."""
    frac = np.clip(frac, 0.0, size - 1)
    low = np.minimum(frac.astype(np.intp), max(size - 2, 0))
    return low, (np.minimum(frac - low, 1.0) if size > 1 else np.zeros_like(frac))
