"""A mound of clumps (``mound.shape = "clump"``): each stone of the gradation a rigid clump of the table's shapes
(:data:`orchestrator.physics.shapes.SHAPES`), of its grade's mass, placed and trimmed by the builder
(:mod:`orchestrator.dem.mound`) as a whole.

A grade of radius r keeps meaning stone mass: its clumps have the nominal diameter of the sphere of that radius,
D_n = (4/3 pi)^(1/3) r, so D_n50 = (M50 / rho_s)^(1/3) of the clumps is that of the spheres the gradation names.
Each stone draws its shape (uniformly over the table) and its turn about y (uniformly) from the case seed, in the
order the stones are placed; its contact class is drawn per clump and shared by its spheres.
"""

from __future__ import annotations


import numpy as np

from orchestrator.coupling.particles import FLAG_MOUND, ParticleState
from orchestrator.coupling.bodies import Bodies, clump_bodies
from orchestrator.physics import shapes

SHAPE_KEY = 2
"""The spawn key that sets the clumps' shapes and turns apart from the other draws made from ``monte_carlo.seed``."""


Clump = tuple[np.ndarray, np.ndarray, shapes.Body, np.ndarray]
"""A clump about its centre of mass at the origin: centres (n, 2), radii, rigid body, area table."""


def drawn_clumps(radii: np.ndarray, rng: np.random.Generator) -> list[Clump]:
    """A clump for each stone of radius ``radii`` (in placement order), turned by a whole number of the area
    table's steps (:func:`orchestrator.physics.shapes.turned`; 0.5 deg apart, uniform over the turn)."""
    names = list(shapes.SHAPES)
    return [shapes.turned(names[int(rng.integers(len(names)))], shapes.NOMINAL_PER_RADIUS * float(r),
                          int(rng.integers(2 * shapes.AREA_ANGLES))) for r in radii]


def reach(clump: Clump) -> float:
    """The radius of the smallest circle about the clump's centre of mass that holds it."""
    centres, radii = clump[:2]
    return float(np.max(np.linalg.norm(centres, axis=1) + radii))


def clump_state(fixed: ParticleState, clumps: list[Clump], at: np.ndarray,
                klass: np.ndarray) -> tuple[ParticleState, Bodies]:
    """The fixed particles ``fixed`` (bed, formwork) followed by the ``clumps`` with their centres of mass at ``at``
    ((n, 3) as x, y, z) and the contact class ``klass`` of each clump, and their bodies."""
    xz = np.asarray(at, dtype=float)[:, [0, 2]]
    placed = [(c + p, r) for (c, r, _, _), p in zip(clumps, xz)]
    known = [(shapes.Body(b.volume, b.centre + p, b.inertia), area) for (_, _, b, area), p in zip(clumps, xz)]
    bodies, atoms, radius = clump_bodies(placed, lone=fixed.count, known=known)
    per_atom = np.asarray(klass)[bodies.body[fixed.count:]]
    n = fixed.count + radius.size
    x = np.column_stack([atoms[:, 0], np.zeros(len(atoms)), atoms[:, 1]])
    state = ParticleState(np.arange(1, n + 1), np.vstack([fixed.x, x]), np.zeros((n, 3)), np.zeros((n, 3)),
                          np.r_[fixed.radius, radius], np.r_[fixed.type, per_atom + 1].astype(np.int32),
                          np.r_[fixed.flag, np.full(radius.size, FLAG_MOUND)])
    return state, bodies
