"""Clumps in LIGGGHTS against closed forms: rigid clumps of overlapping spheres (``fix rigid``) forced as one body each
(:mod:`orchestrator.coupling.bodies`).

clump-settling  a clump of the table's ``tapered`` shape, turned off its axes, released at rest in still water: its
                centre's terminal velocity against the balance of its buoyant weight and its drag on the area it
                projects normal to the fall, w = sqrt(2 (rho_s - rho) g V / (rho C_D A_p)) (2 %), with V its
                volume and A_p its shadow on the horizontal plane, overlaps counted once; the force acts through
                its centre of mass, so it falls without turning.
clump-incipient-motion
                the clump settled on a fixed row of spheres, in a slowly rising uniform current: the current at which
                it tips out of its rest against the moment balance about its downstream contact with drag and lift
                through its centre of mass (2 %), and where that lies against Izbash's band 0.86 ... 1.20
                sqrt(2 g Delta D_n) (reported: the shape and the bed set it, not a fitted resistance; no rolling
                resistance, the clump's shape holds it).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from orchestrator.case.sections import Morison
from orchestrator.coupling import forces
from orchestrator.coupling.particles import FLAG_FIXED, FLAG_MOUND, ParticleState
from orchestrator.physics import shapes
from orchestrator.coupling.bodies import Bodies, clump_bodies
from orchestrator.dem.job import Forcing, prepare_job, run_job
from orchestrator.physics.relations import GRAVITY
from orchestrator.verify import Figure, verification
from orchestrator.verify.dem import DENSITY, DOMAIN, STIFFNESS, _new_folder, _tables, ramped_current

SHAPE = "tapered"
DN = 0.02
TURNED = 0.4
"""rad: the clump's turn about y as released, so that no axis of it is vertical."""
WATER = 1000.0
DRAG = 0.5
BED_RADIUS = 0.012
FRICTION = 0.9
"""Coulomb coefficient of the incipient test: high enough that the clump tips over its pivot before it slides."""
MOVED = 1e-3
"""m the clump's centre moves from rest when it has started to move."""
AT_REST = 1e-4
"""m/s: the fastest a sphere of the clump may move when it has come to rest on the bed."""
LAID = 0.0
"""rad: the clump's turn as it is laid on the bed (its long axis along the current; it comes to rest on two bed
spheres, its centre of mass between them)."""


def clump_state(folder: Path, centres: np.ndarray, radii: np.ndarray, bed: np.ndarray | None = None,
                bed_radius: float = 0.0) -> tuple[ParticleState, Path]:
    """A clump at rest (sphere centres (n, 2), radii) after a fixed row of bed spheres at x ``bed`` on the floor:
    the atoms' state and the bodies file written into ``folder``."""
    bed = np.zeros(0) if bed is None else bed
    bodies, atoms, radius = clump_bodies([(centres, radii)], lone=bed.size)
    folder.mkdir(parents=True, exist_ok=True)
    bodies.save(folder / "bodies.npz")
    xz = np.vstack([np.column_stack([bed, np.full(bed.size, bed_radius)]), atoms])
    n = xz.shape[0]
    state = ParticleState(np.arange(1, n + 1), np.column_stack([xz[:, 0], np.zeros(n), xz[:, 1]]), np.zeros((n, 3)),
                          np.zeros((n, 3)), np.r_[np.full(bed.size, bed_radius), radius], np.ones(n, dtype=np.int32),
                          np.r_[np.full(bed.size, FLAG_FIXED), np.full(radius.size, FLAG_MOUND)])
    return state, folder / "bodies.npz"


def shaped(shape: str, dn: float, turned: float, at: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """The centres (n, 2) and radii of a clump of ``shape`` turned by ``turned``, its centre of mass at ``at``."""
    centres, radii = shapes.scaled(shapes.SHAPES[shape], dn)
    centres = shapes.rotated(centres, turned)
    return centres + np.asarray(at) - shapes.rigid_body(centres, radii).centre, radii


def clump_settling_velocity(folder: Path, dt: float = 1e-4) -> tuple[float, float, float]:
    """(measured terminal velocity, closed form, the clump's turn at the end in rad)."""
    centres, radii = shaped(SHAPE, DN, TURNED, (0.5, 1.8))
    state, path = clump_state(folder, centres, radii)
    forcing = Forcing(mode="water", rho=WATER, rho_p=DENSITY, c_d=DRAG, bodies=str(path))
    job = prepare_job(folder, state, _tables(STIFFNESS, 0.3, 0.5, 1.0), DOMAIN, dt=dt, duration=1.0,
                      forcing=forcing, coupling_interval=10)
    result = run_job(job, folder, label="clump settling", show_progress=False)
    final = ParticleState.load(result.final_state)
    bodies = Bodies.load(path)
    _, velocity, turn = bodies.state(final.x[:, ::2], final.v[:, ::2])
    body = shapes.rigid_body(centres, radii)
    area = shapes.projected_area(centres, radii, math.pi / 2)
    exact = math.sqrt(2 * (DENSITY - WATER) * GRAVITY * body.volume / (WATER * DRAG * area))
    return -float(velocity[0, 1]), exact, float(turn[0])


@verification("clump-settling")
def clump_settling(workdir: Path) -> Figure:
    measured, exact, turn = clump_settling_velocity(_new_folder(workdir, "clump-settling"))
    details = (f"a {SHAPE} clump of D_n = {DN} m (rho_s = {DENSITY}, C_D = {DRAG}, added mass C_M - 1 = 0.5), turned "
               f"{TURNED} rad, released at rest: terminal velocity {measured:.6g} m/s vs {exact:.6g} m/s; "
               f"turned by {turn:.2e} rad while falling")
    return Figure.relative_error("clump-settling", measured, exact, 2, details)


def _resting(folder: Path, shape: str, dn: float, turned: float, bed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The clump dropped onto the bed row in still water and left to come to rest: its sphere centres and radii."""
    centres, radii = shaped(shape, dn, turned, (0.5, 0.0))
    clear = BED_RADIUS * 2 + float(np.max(radii - centres[:, 1])) + 1e-3
    centres[:, 1] += clear
    state, path = clump_state(folder, centres, radii, bed, BED_RADIUS)
    forcing = Forcing(mode="water", rho=WATER, rho_p=DENSITY, c_d=DRAG, bodies=str(path))
    job = prepare_job(folder, state, _tables(STIFFNESS, 0.3, FRICTION, 1.0), DOMAIN, dt=2e-5, duration=1.0,
                      forcing=forcing, coupling_interval=10, rolling=False)
    final = ParticleState.load(run_job(job, folder, label="clump at rest", show_progress=False).final_state)
    speed = float(np.abs(final.v[bed.size:]).max())
    if speed > AT_REST:
        raise ValueError(f"the clump has not come to rest on the bed ({speed:.3g} m/s > {AT_REST:g} m/s)")
    return final.x[bed.size:, ::2], radii


def pivot(centres: np.ndarray, radii: np.ndarray, bed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(the clump's centre of mass, its downstream contact with the bed row (x, z)): of the touching pairs, the
    contact point furthest along the current."""
    points = []
    for c, r in zip(centres, radii):
        for b in bed:
            gap = np.array([b, BED_RADIUS]) - c
            if np.linalg.norm(gap) < r + BED_RADIUS + 1e-9:
                points.append(c + gap / np.linalg.norm(gap) * r)
    if not points:
        raise ValueError("the clump does not rest on the bed row")
    return shapes.rigid_body(centres, radii).centre, max(points, key=lambda p: p[0])


def clump_incipient_speed(folder: Path, shape: str = SHAPE, dn: float = DN, turned: float = LAID,
                          rate: float = 0.01, turbulence_seed: int | None = None,
                          start_fraction: float = 0.75) -> tuple[float, float]:
    """(measured, predicted) current at which a clump at rest on a fixed row of spheres starts to move."""
    bed = 0.5 + BED_RADIUS * (2 * np.arange(-4, 5) + 1)
    centres, radii = _resting(folder / "rest", shape, dn, turned, bed)
    centre, contact = pivot(centres, radii, bed)
    area = shapes.projected_area(centres, radii, 0.0)
    weight = (DENSITY - WATER) * GRAVITY * shapes.union_volume(centres, radii)
    morison = Morison()
    predicted = forces.body_pivot_threshold(weight, area, float(contact[0] - centre[0]), float(centre[1] - contact[1]),
                                            WATER, DRAG, morison.lift)
    start, end = start_fraction * predicted, 1.25 * predicted
    duration = (end - start) / rate
    ramp = folder / "ramp"
    kin = ramped_current(ramp / "current.npz", start, rate, duration)
    state, path = clump_state(ramp, centres, radii, bed, BED_RADIUS)
    forcing = Forcing(mode="water", kinematics=str(kin), rho=WATER, rho_p=DENSITY, c_d=DRAG, c_l=morison.lift,
                      bodies=str(path), sampling="exposure", reference_height=morison.reference_height,
                      turbulence_seed=turbulence_seed)
    job = prepare_job(ramp, state, _tables(STIFFNESS, 0.3, FRICTION, 1.0), DOMAIN, dt=2e-5, duration=0.98 * duration,
                      forcing=forcing, coupling_interval=10, output_interval=0.02, rolling=False)
    result = run_job(job, ramp, label="clump incipient motion", show_progress=False)
    bodies = Bodies.load(path)
    with np.load(result.states) as frames:
        t, xs = frames["t"], frames["x"][:, :, ::2]
    moved = np.array([np.linalg.norm(bodies.state(x, x)[0][0] - bodies.state(xs[0], xs[0])[0][0]) for x in xs])
    if not np.any(moved > MOVED):
        raise ValueError(f"the clump did not move up to {end:.3f} m/s (predicted threshold {predicted:.3f} m/s)")
    return start + rate * float(t[int(np.argmax(moved > MOVED))] - t[0]), predicted


@verification("clump-incipient-motion")
def clump_incipient_motion(workdir: Path) -> Figure:
    measured, predicted = clump_incipient_speed(_new_folder(workdir, "clump-incipient"))
    error = abs(measured / predicted - 1) * 100
    low, high = forces.izbash_band(DN, DENSITY, WATER)
    coefficient = measured / math.sqrt(2 * GRAVITY * (DENSITY / WATER - 1) * DN)
    details = (f"a {SHAPE} clump of D_n = {DN} m laid at {LAID} rad, at rest on a fixed row of r = {BED_RADIUS} m "
               f"spheres (friction {FRICTION}, no rolling resistance), C_D = {DRAG}, C_L = {Morison().lift}, current "
               f"rising 0.01 m/s^2:\nthreshold {measured:.4f} m/s vs moment balance {predicted:.4f} m/s "
               f"({error:.2f} %)\nIzbash band 0.86 ... 1.20 sqrt(2 g Delta D_n): {low:.3f} ... {high:.3f} m/s; "
               f"this clump's C = {coefficient:.3f}")
    return Figure("clump-incipient-motion", error, "%", "< 2 %", error < 2.0, details)
