"""Rigid clumps among the particles: what the DEM's ``fix rigid``, the force callback, the porosity rebuild and the
metrics need of each clump (pure numpy).

A clump's atoms (its spheres) share a molecule ID; ``fix rigid molecule`` moves them as one body whose mass, centre
and inertia it reads from an infile (:func:`orchestrator.dem.job.rigid_infile`), those of the union of the spheres,
overlaps counted once (:func:`orchestrator.physics.shapes.rigid_body`). LIGGGHTS sums the atoms' forces and torques
into the body's.

The water acts on a clump as a whole (eq. 7-9 on the clump, not on its spheres): drag and lift on the area the clump
projects normal to the flow relative to it, inertia and buoyant weight on its volume
(:func:`orchestrator.coupling.forces.body_force`). The force is spread over the clump's atoms by weights w_i with
sum w_i = 1 and sum w_i c_i = c, the clump's centre of mass (:func:`centre_weights`), so it acts through that centre
and turns nothing; the same weights give the centre's position and velocity from the atoms' (a rigid body's velocity
is affine in position). The projected area is tabulated once per clump over AREA_ANGLES directions in its own
frame, the frame's turn since it was placed followed from the line through two of its atoms. A :class:`Bodies` is
the clumps as placed and holds for every later state of the same atoms: LIGGGHTS' infile is written for the state a
job starts from. A state file's clumps are beside it (:func:`bodies_path`).

The metrics count a clump as one stone (:func:`stones`): at its centre of mass, of the radius of the sphere of its
volume, so that D_n50 = (M50 / rho_s)^(1/3) and a stone's displacement mean the clump's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from orchestrator.coupling.particles import ParticleState
from orchestrator.physics import shapes
from orchestrator.runtime.npz import save_npz

AREA_ANGLES = shapes.AREA_ANGLES
LONE = -1
"""The body index of an atom that is a sphere of its own."""


@dataclass(frozen=True)
class Bodies:
    """The clumps among a job's atoms (rows in id order) as they were placed."""

    body: np.ndarray  # (N,) each atom's clump index, LONE for a sphere of its own
    weights: np.ndarray  # (N,) each atom's share of its clump (0 for a lone sphere), see the module docstring
    volume: np.ndarray  # (B,) V, overlaps counted once
    centre: np.ndarray  # (B, 2) centre of mass (x, z) as placed
    inertia: np.ndarray  # (B, 3, 3) per unit density about the centre, as placed
    area: np.ndarray  # (B, AREA_ANGLES) A_p at flow directions k pi / AREA_ANGLES, as placed
    axis: np.ndarray  # (B, 2) the two atom rows whose line follows the clump's turn
    heading: np.ndarray  # (B,) that line's direction as placed (rad)

    @property
    def count(self) -> int:
        return int(self.volume.size)

    def save(self, path: Path) -> None:
        save_npz(path, **{k: getattr(self, k) for k in self.__dataclass_fields__})

    @classmethod
    def load(cls, path: Path) -> Bodies:
        with np.load(path) as data:
            return cls(**{k: data[k] for k in cls.__dataclass_fields__})

    @classmethod
    def beside(cls, state: Path) -> Bodies | None:
        """The clumps of the state file ``state`` (:func:`bodies_path`); None where its particles are all spheres."""
        path = bodies_path(state)
        return cls.load(path) if path.is_file() else None

    @property
    def radius(self) -> np.ndarray:
        """(B,) the radius of the sphere of each clump's volume: what D_n50 (eq. M2) and the metrics take."""
        return (3.0 * self.volume / (4.0 * math.pi)) ** (1.0 / 3.0)

    def labels(self) -> np.ndarray:
        """(N,) one label per body: the clump's index for its atoms, one of its own for every lone sphere."""
        return np.where(self.body != LONE, self.body, self.count + np.arange(self.body.size))

    def state(self, x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(centre (B, 2), velocity (B, 2), turn (B,) since placed) of the clumps from their atoms' x and v ((N, 2),
        rows in id order)."""
        return self.centres(x), self.centres(v), self.turn(x)

    def centres(self, x: np.ndarray) -> np.ndarray:
        """sum w_i x_i per clump (B, 2): its centre of mass from its atoms' positions, its velocity from theirs."""
        member = self.body != LONE
        out = np.zeros((self.count, 2))
        np.add.at(out, self.body[member], self.weights[member, None] * x[member])
        return out

    def stone_centres(self, x: np.ndarray) -> np.ndarray:
        """(N, 2) the centre of each atom's stone: its clump's centre of mass, or its own for a lone sphere."""
        out = np.array(x, dtype=float)
        member = self.body != LONE
        out[member] = self.centres(x)[self.body[member]]
        return out

    def contact_masses(self, x: np.ndarray, radius: np.ndarray, stiffness_ratio: float) -> np.ndarray:
        """(B,) per unit density the smallest mass a contact on each clump moves
        (:func:`orchestrator.physics.shapes.contact_mass`), from its atoms at ``x`` (N, 2) of ``radius``."""
        member = np.flatnonzero(self.body != LONE)
        b = self.body[member]
        distance = np.hypot(*(x[member] - self.centres(x)[b]).T)
        per_atom = shapes.contact_mass(distance, radius[member], self.volume[b], self.inertia[b, 1, 1],
                                       stiffness_ratio)
        out = np.full(self.count, np.inf)
        np.minimum.at(out, b, per_atom)
        return out

    def turn(self, x: np.ndarray) -> np.ndarray:
        """Each clump's rotation about y since placed (rad, x towards z positive)."""
        now = x[self.axis[:, 1]] - x[self.axis[:, 0]]
        return np.arctan2(now[:, 1], now[:, 0]) - self.heading

    def flow_area(self, turn: np.ndarray, direction: np.ndarray) -> np.ndarray:
        """A_p of each clump normal to the flow direction ``direction`` (rad, in the x-z plane), turned by ``turn``."""
        k = np.mod(direction - turn, math.pi) / math.pi * AREA_ANGLES
        low = np.floor(k).astype(int) % AREA_ANGLES
        w = k - np.floor(k)
        rows = np.arange(self.count)
        return (1 - w) * self.area[rows, low] + w * self.area[rows, (low + 1) % AREA_ANGLES]

    def subset(self, keep: np.ndarray) -> Bodies:
        """The bodies of the atoms ``keep`` (a mask) selects, which must hold whole clumps, numbered afresh."""
        member = self.body != LONE
        kept_atoms = np.bincount(self.body[member & keep], minlength=self.count)
        if np.any((kept_atoms > 0) & (kept_atoms < np.bincount(self.body[member], minlength=self.count))):
            raise ValueError("a clump can only be kept whole")
        kept = kept_atoms > 0
        number = np.cumsum(kept) - 1
        row = np.cumsum(keep) - 1
        return Bodies(np.where(self.body[keep] == LONE, LONE, number[np.where(member, self.body, 0)][keep]),
                      self.weights[keep], self.volume[kept], self.centre[kept], self.inertia[kept], self.area[kept],
                      row[self.axis[kept]], self.heading[kept])

    def tops(self, x: np.ndarray, radius: np.ndarray) -> np.ndarray:
        """The row of each clump's highest sphere (the largest z + r) among atoms at ``x`` (N, 2) of ``radius``."""
        rows = np.flatnonzero(self.body != LONE)
        top = x[rows, 1] + radius[rows]
        order = np.lexsort((top, self.body[rows]))
        last = np.r_[np.diff(self.body[rows][order]) != 0, True]
        return rows[order][last]

    def spread(self, force: np.ndarray) -> np.ndarray:
        """Each atom's part of its clump's force (B, 2) -> (N, 2), lone spheres 0."""
        out = np.zeros((self.body.size, 2))
        member = self.body != LONE
        out[member] = self.weights[member, None] * force[self.body[member]]
        return out


def centre_weights(centres: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """The least-norm w with sum w_i = 1 and sum w_i c_i = ``centre`` over the sphere centres ``centres`` (n, 2)."""
    system = np.vstack([np.ones(len(centres)), np.asarray(centres, dtype=float).T])
    w = np.linalg.lstsq(system, np.array([1.0, *centre]), rcond=None)[0]
    if not np.allclose(system @ w, [1.0, *centre], atol=1e-9 * max(1.0, float(np.abs(centres).max()))):
        raise ValueError("a clump's centre of mass is off the line of its collinear spheres")
    return w


def clump_bodies(clumps: list[tuple[np.ndarray, np.ndarray]], lone: int = 0,
                 known: list[tuple[shapes.Body, np.ndarray]] | None = None) -> tuple[Bodies, np.ndarray, np.ndarray]:
    """The bodies of ``lone`` spheres of their own (first) followed by the ``clumps`` ((centres (n, 2), radii (n,))
    each, 2 or more spheres), with the atoms' centres (N, 2) and radii (N,) of the clumps in that order. ``known``:
    each clump's rigid body and area table where they are known (:func:`orchestrator.physics.shapes.turned`)."""
    body, weights, atoms, radii = [LONE] * lone, [0.0] * lone, [], []
    volume, centre, inertia, area, axis, heading = [], [], [], [], [], []
    for index, (c, r) in enumerate(clumps):
        c, r = np.asarray(c, dtype=float).reshape(-1, 2), np.asarray(r, dtype=float)
        if len(r) < 2:
            raise ValueError(f"clump {index} has {len(r)} sphere: a clump has two or more")
        rigid, table = known[index] if known is not None else (shapes.rigid_body(c, r), shapes.area_table(c, r))
        first = lone + len(atoms)
        body += [index] * len(r)
        weights += list(centre_weights(c, rigid.centre))
        atoms += list(c)
        radii += list(r)
        volume.append(rigid.volume)
        centre.append(rigid.centre)
        inertia.append(rigid.inertia)
        area.append(table)
        far = np.linalg.norm(c[:, None] - c[None], axis=2)
        i, j = np.unravel_index(int(np.argmax(far)), far.shape)
        axis.append((first + i, first + j))
        heading.append(math.atan2(c[j, 1] - c[i, 1], c[j, 0] - c[i, 0]))
    found = Bodies(np.array(body), np.array(weights), np.array(volume), np.array(centre).reshape(-1, 2),
                   np.array(inertia).reshape(-1, 3, 3), np.array(area).reshape(-1, AREA_ANGLES),
                   np.array(axis, dtype=int).reshape(-1, 2), np.array(heading))
    return found, np.array(atoms).reshape(-1, 2), np.array(radii)


def bodies_path(state: Path) -> Path:
    """Where the clumps of the state file ``state`` (``<name>.npz``) are kept: ``<name>_bodies.npz`` beside it."""
    return state.with_name(f"{state.stem}_bodies.npz")


def stones(state: ParticleState, bodies: Bodies | None) -> ParticleState:
    """The particles as stones: each clump one stone at its centre of mass (y 0), moving with it, of the radius of
    its volume (:attr:`Bodies.radius`), with its first atom's id, type and flag; lone spheres as they are (all of
    them without ``bodies``). Rows in id order."""
    if bodies is None:
        return state
    if bodies.body.size != state.count:
        raise ValueError(f"the clumps hold {bodies.body.size} atoms, the particle state {state.count}")
    lone = np.flatnonzero(bodies.body == LONE)
    first = np.full(bodies.count, state.count)
    np.minimum.at(first, bodies.body[bodies.body != LONE], np.flatnonzero(bodies.body != LONE))
    rows = np.concatenate([lone, first])
    order = np.argsort(state.id[rows], kind="stable")

    def planar(values: np.ndarray) -> np.ndarray:
        return np.column_stack([values[:, 0], np.zeros(len(values)), values[:, 1]])

    x = np.vstack([state.x[lone], planar(bodies.centres(state.x[:, ::2]))])
    v = np.vstack([state.v[lone], planar(bodies.centres(state.v[:, ::2]))])
    radius = np.concatenate([state.radius[lone], bodies.radius])
    return ParticleState(state.id[rows][order], x[order], v[order], state.omega[rows][order], radius[order],
                         state.type[rows][order], state.flag[rows][order], state.t)
