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

from orchestrator.case.sections import Morison
from orchestrator.coupling import forces
from orchestrator.coupling.particles import ParticleState
from orchestrator.coupling.bodies import Bodies
from orchestrator.dem.job import Forcing, prepare_job, run_job
from orchestrator.dem.threshold import Pocket, clump_state, clump_threshold, shaped
from orchestrator.physics import shapes
from orchestrator.physics.relations import GRAVITY
from orchestrator.verify import Figure, verification
from orchestrator.verify.dem import DENSITY, DOMAIN, STIFFNESS, _new_folder, _tables

SHAPE = "tapered"
DN = 0.02
TURNED = 0.4
"""rad: the clump's turn about y as released, so that no axis of it is vertical."""
WATER = 1000.0
DRAG = 0.5
BED_RADIUS = 0.012
FRICTION = 0.9
"""Coulomb coefficient of the incipient test: high enough that the clump tips over its pivot before it slides."""
LAID = 0.0
"""rad: the clump's turn as it is laid on the bed (its long axis along the current; it comes to rest on two bed
spheres, its centre of mass between them)."""


def clump_settling_velocity(folder: Path, dt: float = 1e-4, drag: float = DRAG) -> tuple[float, float, float]:
    """(measured terminal velocity, closed form, the clump's turn at the end in rad) of the clump with drag
    coefficient ``drag`` (the spheres' stays DRAG)."""
    centres, radii = shaped(SHAPE, DN, TURNED, (0.5, 1.8))
    state, path = clump_state(folder, centres, radii)
    forcing = Forcing(mode="water", rho=WATER, rho_p=DENSITY, c_d=DRAG, body_c_d=drag, bodies=str(path))
    job = prepare_job(folder, state, _tables(STIFFNESS, 0.3, 0.5, 1.0), DOMAIN, dt=dt, duration=1.0,
                      forcing=forcing, coupling_interval=10)
    result = run_job(job, folder, label="clump settling", show_progress=False)
    final = ParticleState.load(result.final_state)
    bodies = Bodies.load(path)
    _, velocity, turn = bodies.state(final.x[:, ::2], final.v[:, ::2])
    body = shapes.rigid_body(centres, radii)
    area = shapes.projected_area(centres, radii, math.pi / 2)
    exact = math.sqrt(2 * (DENSITY - WATER) * GRAVITY * body.volume / (WATER * drag * area))
    return -float(velocity[0, 1]), exact, float(turn[0])


@verification("clump-settling")
def clump_settling(workdir: Path) -> Figure:
    measured, exact, turn = clump_settling_velocity(_new_folder(workdir, "clump-settling"))
    details = (f"a {SHAPE} clump of D_n = {DN} m (rho_s = {DENSITY}, C_D = {DRAG}, added mass C_M - 1 = 0.5), turned "
               f"{TURNED} rad, released at rest: terminal velocity {measured:.6g} m/s vs {exact:.6g} m/s; "
               f"turned by {turn:.2e} rad while falling")
    return Figure.relative_error("clump-settling", measured, exact, 2, details)


def pocket() -> Pocket:
    """The verification's clump on a bed row: fixed coefficients, no rolling resistance (the shape holds it)."""
    morison = Morison()
    return Pocket(DENSITY, WATER, DRAG, morison.lift, morison.inertia, morison.reference_height, BED_RADIUS,
                  _tables(STIFFNESS, 0.3, FRICTION, 1.0), dt=2e-5)


def clump_incipient_speed(folder: Path, shape: str = SHAPE, dn: float = DN, turned: float = LAID,
                          rate: float = 0.01, turbulence_seed: int | None = None,
                          start_fraction: float = 0.75) -> tuple[float, float]:
    """(measured, predicted) current at which a clump at rest on a fixed row of spheres starts to move."""
    measured, predicted = clump_threshold(folder, shape, dn, turned, pocket(), rate, turbulence_seed,
                                          (start_fraction, 1.25))
    if measured is None:
        raise ValueError(f"the clump did not move up to {1.25 * predicted:.3f} m/s (predicted threshold "
                         f"{predicted:.3f} m/s)")
    return measured, predicted


@verification("clump-incipient-motion")
def clump_incipient_motion(workdir: Path) -> Figure:
    measured, predicted = clump_incipient_speed(_new_folder(workdir, "clump-incipient"))
    error = abs(measured / predicted - 1) * 100
    low, high = forces.izbash_band(DN, DENSITY, WATER)
    coefficient = forces.izbash_coefficient(measured, DN, DENSITY, WATER)
    details = (f"a {SHAPE} clump of D_n = {DN} m laid at {LAID} rad, at rest on a fixed row of r = {BED_RADIUS} m "
               f"spheres (friction {FRICTION}, no rolling resistance), C_D = {DRAG}, C_L = {Morison().lift}, current "
               f"rising 0.01 m/s^2:\nthreshold {measured:.4f} m/s vs moment balance {predicted:.4f} m/s "
               f"({error:.2f} %)\nIzbash band 0.86 ... 1.20 sqrt(2 g Delta D_n): {low:.3f} ... {high:.3f} m/s; "
               f"this clump's C = {coefficient:.3f}")
    return Figure("clump-incipient-motion", error, "%", "< 2 %", error < 2.0, details)
