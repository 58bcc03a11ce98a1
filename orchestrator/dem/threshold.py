"""The threshold of motion of one clump in its pocket, measured on LIGGGHTS: the clump is dropped onto a fixed row of
bed spheres in still water and left to come to rest, then a uniform current along x rises slowly over it; the
threshold is the current at which its centre has moved ``MOVED`` from its rest. Beside it, the moment balance of its
drag and lift through its centre of mass about its downstream contact
(:func:`orchestrator.coupling.forces.body_pivot_threshold`, no rolling resistance).

``vofdem verify clump-incipient-motion`` runs it with fixed coefficients against that balance; ``vofdem calibrate``
runs it with a case's own stones, contacts and forcing, to fit a mound of clumps to Izbash's band.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from orchestrator.coupling import forces
from orchestrator.coupling.bodies import Bodies, clump_bodies
from orchestrator.coupling.particles import FLAG_FIXED, FLAG_MOUND, ParticleState
from orchestrator.dem.job import Domain, Forcing, prepare_job, run_job
from orchestrator.flow.kinematics import Kinematics
from orchestrator.physics import shapes
from orchestrator.physics.relations import GRAVITY

POCKET_DOMAIN = Domain(xlo=0.0, xhi=1.0, zlo=0.0, zhi=2.0, half_width=0.03)
"""The box of one stone's tests: a metre of floor, the bed row centred at x = 0.5."""
MOVED = 1e-3
"""m the clump's centre moves from rest when it has started to move."""
AT_REST = 1e-4
"""m/s: the fastest a sphere of the clump may move when it has come to rest on the bed."""
BED_ROW = 2 * np.arange(-4, 5) + 1
"""The fixed bed row: nine touching spheres at x = 0.5 + r (2k + 1), k = -4 ... 4 (a pocket at x = 0.5)."""


@dataclass(frozen=True)
class Pocket:
    """A clump's material, its bed row and the forcing it feels (SI units)."""

    density: float
    water: float
    drag: float
    lift: float
    inertia: float  # C_M; LIGGGHTS carries C_M - 1 of it as added mass
    reference_height: float  # D_n above the clump's top where its flow is sampled
    bed_radius: float
    tables: dict[str, np.ndarray]  # one contact class (orchestrator.dem.properties.pair_tables)
    dt: float
    rest_time: float = 1.0  # s the dropped clump is given to come to rest
    at_rest: float = AT_REST  # m/s its fastest sphere may then move (rolling resistance, undamped, rocks it)

    @property
    def bed(self) -> np.ndarray:
        return 0.5 + self.bed_radius * BED_ROW

    @property
    def rolling(self) -> bool:
        """The contacts' rolling resistance is on: the tables give one."""
        return bool(np.max(self.tables["rolling"]) > 0)


def ramped_current(path: Path, start: float, rate: float, duration: float, domain: Domain = POCKET_DOMAIN) -> Path:
    """A kinematics file of a uniform current along x rising linearly from ``start`` at ``rate`` (m/s^2)."""
    x, z = np.linspace(domain.xlo, domain.xhi, 11), np.linspace(domain.zlo, domain.zhi, 11)
    t = np.linspace(0.0, duration, 2)
    u = np.zeros((2, 11, 11, 2))
    u[..., 0] = (start + rate * t)[:, None, None]
    dudt = np.zeros_like(u)
    dudt[..., 0] = rate
    kin = Kinematics(x=x, z=z, t=t, U=u, dUdt=dudt, alpha=np.ones((2, 11, 11)), porosity=np.ones((11, 11)),
                     eta_x=np.array([0.0]), eta=np.zeros((2, 1)), velocity="pore", depth=domain.zhi)
    path.parent.mkdir(parents=True, exist_ok=True)
    kin.save(path)
    return path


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


def _forcing(pocket: Pocket, bodies: Path, **more: object) -> Forcing:
    return Forcing(mode="water", rho=pocket.water, rho_p=pocket.density, c_d=pocket.drag, c_m=pocket.inertia,
                   bodies=str(bodies), **more)


def resting(folder: Path, shape: str, dn: float, turned: float, pocket: Pocket) -> tuple[np.ndarray, np.ndarray]:
    """The clump dropped onto the bed row in still water and left to come to rest: its sphere centres and radii."""
    centres, radii = shaped(shape, dn, turned, (0.5, 0.0))
    centres[:, 1] += pocket.bed_radius * 2 + float(np.max(radii - centres[:, 1])) + 1e-3
    bed = pocket.bed
    state, path = clump_state(folder, centres, radii, bed, pocket.bed_radius)
    job = prepare_job(folder, state, pocket.tables, POCKET_DOMAIN, dt=pocket.dt, duration=pocket.rest_time,
                      forcing=_forcing(pocket, path), coupling_interval=10, rolling=pocket.rolling)
    final = ParticleState.load(run_job(job, folder, label="clump at rest", show_progress=False).final_state)
    speed = float(np.abs(final.v[bed.size:]).max())
    if speed > pocket.at_rest:
        raise ValueError(f"the clump has not come to rest on the bed ({speed:.3g} m/s > {pocket.at_rest:g} m/s)")
    return final.x[bed.size:, ::2], radii


def pivot(centres: np.ndarray, radii: np.ndarray, bed: np.ndarray, bed_radius: float) -> tuple[np.ndarray, np.ndarray]:
    """(the clump's centre of mass, its downstream contact with the bed row (x, z)): of the touching pairs, the
    contact point furthest along the current."""
    points = []
    for c, r in zip(centres, radii):
        for b in bed:
            gap = np.array([b, bed_radius]) - c
            if np.linalg.norm(gap) < r + bed_radius + 1e-9:
                points.append(c + gap / np.linalg.norm(gap) * r)
    if not points:
        raise ValueError("the clump does not rest on the bed row")
    return shapes.rigid_body(centres, radii).centre, max(points, key=lambda p: p[0])


def clump_threshold(folder: Path, shape: str, dn: float, turned: float, pocket: Pocket, rate: float = 0.01,
                    turbulence_seed: int | None = None,
                    span: tuple[float, float] = (0.75, 1.25)) -> tuple[float | None, float]:
    """(measured, moment balance) current at which a clump of ``shape`` and D_n ``dn``, laid turned by ``turned``
    and come to rest on the bed row, starts to move (None: it held up to ``span[1]`` times the balance). The current
    rises at ``rate`` from ``span[0]`` to ``span[1]`` times the balance; ``turbulence_seed``: the clump feels the
    near-bed turbulence of :mod:`orchestrator.coupling.turbulence` as far as it is exposed."""
    bed = pocket.bed
    centres, radii = resting(folder / "rest", shape, dn, turned, pocket)
    centre, contact = pivot(centres, radii, bed, pocket.bed_radius)
    area = shapes.projected_area(centres, radii, 0.0)
    weight = (pocket.density - pocket.water) * GRAVITY * shapes.union_volume(centres, radii)
    predicted = forces.body_pivot_threshold(weight, area, float(contact[0] - centre[0]), float(centre[1] - contact[1]),
                                            pocket.water, pocket.drag, pocket.lift)
    start = span[0] * predicted
    duration = (span[1] * predicted - start) / rate
    ramp = folder / "ramp"
    kin = ramped_current(ramp / "current.npz", start, rate, duration)
    state, path = clump_state(ramp, centres, radii, bed, pocket.bed_radius)
    forcing = _forcing(pocket, path, kinematics=str(kin), c_l=pocket.lift, sampling="exposure",
                       reference_height=pocket.reference_height, turbulence_seed=turbulence_seed)
    job = prepare_job(ramp, state, pocket.tables, POCKET_DOMAIN, dt=pocket.dt, duration=0.98 * duration,
                      forcing=forcing, coupling_interval=10, output_interval=0.02, rolling=pocket.rolling)
    result = run_job(job, ramp, label="clump incipient motion", show_progress=False)
    bodies = Bodies.load(path)
    with np.load(result.states) as frames:
        t, xs = frames["t"], frames["x"][:, :, ::2]
    rest = bodies.centres(xs[0])[0]
    moved = np.array([np.linalg.norm(bodies.centres(x)[0] - rest) for x in xs])
    if not np.any(moved > MOVED):
        return None, predicted
    return start + rate * float(t[int(np.argmax(moved > MOVED))] - t[0]), predicted

