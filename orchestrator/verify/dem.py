"""DEM verifications: real LIGGGHTS runs (through :mod:`orchestrator.dem.job`) against closed forms.

contact   two equal spheres meeting head on: contact duration pi sqrt(m*/k) (undamped) and the
          restitution the dashpot was chosen for (damped, no tension), both within 1 %
sliding   a sphere launched without spin along the floor: deceleration mu g while it slides (1 %)
settling  a stone settling in still water: terminal velocity from the buoyant weight = drag
          balance, sqrt(8 r g (rho_p - rho) / (3 rho C_D)) (2 %)
morison   a free stone at rest in a uniform current read from a kinematics file: force on it
          = 1/2 rho A C_D U^2 (1 %)
incipient-motion
          one stone on a fixed bed of smaller stones in a slowly increasing uniform current: the
          velocity at which it rolls out of its pocket against the moment balance about the downstream
          contact (2 %), and inside Izbash's band 0.86 ... 1.20 sqrt(2 g Delta D_n)
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from orchestrator.case.sections import LIFT_COEFFICIENT, Contact, Morison
from orchestrator.coupling import forces
from orchestrator.coupling.particles import FLAG_FIXED, FLAG_MOUND, ParticleState
from orchestrator.dem import properties
from orchestrator.dem.job import Forcing, prepare_job, run_job
from orchestrator.dem.threshold import POCKET_DOMAIN, ramped_current
from orchestrator.flow.kinematics import Kinematics
from orchestrator.physics.relations import GRAVITY, NOMINAL_PER_DIAMETER, sphere_mass
from orchestrator.verify import Figure, verification

RADIUS = 0.01
DENSITY = 2650.0
STIFFNESS = 1.0e4
DOMAIN = POCKET_DOMAIN


def _new_folder(parent: Path, name: str) -> Path:
    """parent/name, or name-2, name-3 ... when an earlier verification run is there (kept, not overwritten)."""
    folder, k = parent / name, 1
    while folder.exists():
        k += 1
        folder = parent / f"{name}-{k}"
    return folder


def _state(x: list[list[float]], v: list[list[float]], radius: float = RADIUS) -> ParticleState:
    n = len(x)
    return ParticleState(np.arange(1, n + 1), np.array(x, dtype=float), np.array(v, dtype=float), np.zeros((n, 3)),
                         np.full(n, radius), np.ones(n, dtype=np.int32), np.full(n, FLAG_MOUND))


def _tables(stiffness: float, restitution: float, friction: float, reduced_mass: float) -> dict[str, np.ndarray]:
    """One-class tables by the project's pair rule (properties.pair_tables), no rolling resistance."""
    contact = Contact(stiffness=stiffness, stiffness_ratio=0.25, restitution=restitution,
                      friction_angle=math.degrees(math.atan(friction)), rolling_friction=0.0)
    return properties.pair_tables(np.array([stiffness]), np.array([contact.friction_angle]), contact, reduced_mass)


def impact(folder: Path, restitution: float, dt: float = 1e-6) -> tuple[float, float, float, float]:
    """(measured duration, closed-form duration, measured restitution, target restitution)."""
    m_star = float(sphere_mass(RADIUS, DENSITY)) / 2
    gap, speed = 1e-4, 0.1
    x_mid = 0.5 * (DOMAIN.xlo + DOMAIN.xhi)
    state = _state([[x_mid - RADIUS - gap / 2, 0, 0.5], [x_mid + RADIUS + gap / 2, 0, 0.5]],
                   [[speed, 0, 0], [-speed, 0, 0]])
    job = prepare_job(folder, state, _tables(STIFFNESS, restitution, 0.5, m_star), DOMAIN, dt=dt, duration=5e-3,
                      forcing=Forcing(mode="none", rho_p=DENSITY), rolling=False)
    result = run_job(job, folder, label="impact", show_progress=False)
    final = ParticleState.load(result.final_state)
    exit_speed = final.v[1, 0] - final.v[0, 0]
    # After the contact both move uniformly: the gap left gives back when the overlap closed.
    duration = result.t_end - gap / (2 * speed) - (final.x[1, 0] - final.x[0, 0] - 2 * RADIUS) / exit_speed
    zeta = properties.damping_ratio(restitution)
    return duration, properties.contact_duration(zeta, STIFFNESS, m_star), exit_speed / (2 * speed), restitution


@verification("contact")
def contact(workdir: Path) -> Figure:
    t_el, t_el_exact, e_el, _ = impact(_new_folder(workdir, "elastic"), 1.0)
    t_d, t_d_exact, e_d, e_target = impact(_new_folder(workdir, "damped"), 0.3)
    m_star = float(sphere_mass(RADIUS, DENSITY)) / 2
    errors = {"elastic duration": t_el / t_el_exact - 1, "elastic restitution": e_el - 1,
              "damped duration": t_d / t_d_exact - 1, "damped restitution": e_d / e_target - 1}
    worst = max(abs(v) for v in errors.values()) * 100
    details = (f"two spheres r = {RADIUS} m, k = {STIFFNESS} N/m, m* = {m_star:.4g} kg\n"
               f"elastic: duration {t_el:.6g} s vs pi sqrt(m*/k) = {t_el_exact:.6g} s, restitution {e_el:.5f}\n"
               f"damped (e = {e_target}): duration {t_d:.6g} s vs {t_d_exact:.6g} s, restitution {e_d:.5f}\n"
               + "\n".join(f"  {k}: {100 * v:+.3f} %" for k, v in errors.items()))
    return Figure("contact", worst, "%", "< 1 %", worst < 1.0, details)


def sliding_deceleration(folder: Path, mu: float = math.tan(math.radians(30.0)),
                         dt: float = 2e-6) -> tuple[float, float]:
    """(measured deceleration, mu g) of a sphere sliding on the floor for 0.6 of its sliding time."""
    mass = float(sphere_mass(RADIUS, DENSITY))
    v0 = 1.0
    settle = mass * GRAVITY / STIFFNESS  # start at the static overlap: no bounce
    sliding_time = 2 * v0 / (7 * mu * GRAVITY)  # a solid sphere rolls without slipping after this
    duration = round(0.6 * sliding_time / dt) * dt
    state = _state([[0.2, 0, RADIUS - settle]], [[v0, 0, 0]])
    job = prepare_job(folder, state, _tables(STIFFNESS, 0.3, mu, mass), DOMAIN, dt=dt, duration=duration,
                      forcing=Forcing(mode="gravity", rho_p=DENSITY), rolling=False)
    result = run_job(job, folder, label="sliding", show_progress=False)
    final = ParticleState.load(result.final_state)
    return (v0 - final.v[0, 0]) / result.t_end, mu * GRAVITY


@verification("sliding")
def sliding(workdir: Path) -> Figure:
    measured, exact = sliding_deceleration(_new_folder(workdir, "sliding"))
    details = (f"sphere on the floor wall, mu = tan 30 deg: deceleration {measured:.6g} m/s^2 "
               f"vs mu g = {exact:.6g} m/s^2")
    return Figure.relative_error("sliding", measured, exact, 1, details)


def settling_velocity(folder: Path, c_d: float = 0.5, dt: float = 1e-4) -> tuple[float, float]:
    """(measured, closed-form) terminal velocity of a stone released at rest in still water."""
    forcing = Forcing(mode="water", rho_p=DENSITY, c_d=c_d)
    state = _state([[0.5, 0, 1.8]], [[0, 0, 0]])
    job = prepare_job(folder, state, _tables(STIFFNESS, 0.3, 0.5, 1.0), DOMAIN, dt=dt, duration=1.0,
                      forcing=forcing, coupling_interval=10)
    result = run_job(job, folder, label="settling", show_progress=False)
    final = ParticleState.load(result.final_state)
    return -final.v[0, 2], forces.terminal_velocity(RADIUS, DENSITY, forcing.rho, c_d)


@verification("settling")
def settling(workdir: Path) -> Figure:
    measured, exact = settling_velocity(_new_folder(workdir, "settling"))
    details = (f"r = {RADIUS} m, rho_p = {DENSITY}, C_D = 0.5, added mass C_M - 1 = 0.5: "
               f"terminal velocity {measured:.6g} m/s vs {exact:.6g} m/s")
    return Figure.relative_error("settling", measured, exact, 2, details)


def uniform_current(path: Path, speed: float, porosity: float = 1.0, velocity: str = "pore") -> Path:
    """A kinematics file of a steady uniform current along x over the verification box."""
    x, z, t = np.linspace(DOMAIN.xlo, DOMAIN.xhi, 11), np.linspace(DOMAIN.zlo, DOMAIN.zhi, 11), np.array([0.0, 1.0])
    u = np.zeros((2, 11, 11, 2))
    u[..., 0] = speed * (porosity if velocity == "superficial" else 1.0)
    kin = Kinematics(x=x, z=z, t=t, U=u, dUdt=np.zeros_like(u), alpha=np.ones((2, 11, 11)),
                     porosity=np.full((11, 11), porosity), eta_x=np.array([0.0]), eta=np.zeros((2, 1)),
                     velocity=velocity, depth=DOMAIN.zhi)  # type: ignore[arg-type]
    path.parent.mkdir(parents=True, exist_ok=True)
    kin.save(path)
    return path


def current_force(folder: Path, speed: float = 0.5, c_d: float = 0.5, dt: float = 1e-5,
                  porosity: float = 1.0, velocity: str = "pore") -> tuple[float, float]:
    """(force measured from the stone's momentum over one coupling interval, 1/2 rho A C_D U^2)."""
    kin = uniform_current(folder / "current.npz", speed, porosity, velocity)
    forcing = Forcing(mode="water", kinematics=str(kin), rho_p=DENSITY, c_d=c_d)
    interval = 100
    state = _state([[0.5, 0, 1.0]], [[0, 0, 0]])
    job = prepare_job(folder, state, _tables(STIFFNESS, 0.3, 0.5, 1.0), DOMAIN, dt=dt, duration=interval * dt,
                      forcing=forcing, coupling_interval=interval)
    result = run_job(job, folder, label="morison", show_progress=False)
    final = ParticleState.load(result.final_state)
    mass = job.density * forces.volume(RADIUS)
    return mass * final.v[0, 0] / result.t_end, 0.5 * forcing.rho * forces.projected_area(RADIUS) * c_d * speed**2


@verification("morison")
def morison(workdir: Path) -> Figure:
    measured, exact = current_force(_new_folder(workdir, "morison"))
    details = (f"stone r = {RADIUS} m at rest in a 0.5 m/s current (kinematics file, pore velocity): "
               f"F_x = {measured:.6g} N vs 1/2 rho A C_D U^2 = {exact:.6g} N")
    return Figure.relative_error("morison", measured, exact, 1, details)


def incipient_speed(folder: Path, radius: float = 0.02, bed_radius: float = 0.015, rate: float = 0.01,
                    moved: float = 1e-3, rolling_friction: float | None = None,
                    turbulence_seed: int | None = None, start_fraction: float = 0.75) -> tuple[float, float]:
    """(measured, predicted) threshold speed of one stone on a row of fixed smaller stones.

    The current rises from ``start_fraction`` to 1.25 x the predicted threshold (the moment balance of the mean
    current) at ``rate``; the threshold is the current when the stone has moved ``moved`` (m) from its rest
    position. Past the threshold the pivot is unstable and the rolling grows within tenths of a second, so the
    figure errs high by a few thousandths of the speed (rate x that time). ``turbulence_seed``: the stone feels
    the near-bed turbulence of orchestrator.coupling.turbulence on the current, and moves with one of its peaks.
    """
    contact, morison = Contact(), Morison()
    if rolling_friction is not None:
        contact = contact.model_copy(update={"rolling_friction": rolling_friction})
    predicted = forces.pivot_threshold(radius, bed_radius, DENSITY, 1000.0, morison.drag, morison.lift,
                                contact.rolling_friction)
    start, end = start_fraction * predicted, 1.25 * predicted
    duration = (end - start) / rate
    kin = ramped_current(folder / "current.npz", start, rate, duration)
    bed_x = 0.5 + bed_radius * (2 * np.arange(-3, 4) + 1)          # touching row, a gap centred at x = 0.5
    rest_z = bed_radius + math.sqrt((radius + bed_radius) ** 2 - bed_radius**2)
    n_bed = bed_x.size
    x = np.array([[bx, 0.0, bed_radius] for bx in bed_x] + [[0.5, 0.0, rest_z]])
    state = ParticleState(np.arange(1, n_bed + 2), x, np.zeros((n_bed + 1, 3)), np.zeros((n_bed + 1, 3)),
                          np.r_[np.full(n_bed, bed_radius), radius], np.ones(n_bed + 1, dtype=np.int32),
                          np.r_[np.full(n_bed, FLAG_FIXED), FLAG_MOUND])
    mass = float(sphere_mass(radius, forces.inertial_density(DENSITY, 1000.0, morison.inertia)))
    tables = properties.pair_tables(np.array([contact.stiffness]), np.array([contact.friction_angle]), contact, mass)
    forcing = Forcing(mode="water", kinematics=str(kin), rho_p=DENSITY, c_d=morison.drag, c_m=morison.inertia,
                      c_l=morison.lift, sampling="exposure", reference_height=morison.reference_height,
                      turbulence_seed=turbulence_seed)
    dt = 0.05 * math.sqrt(mass / contact.stiffness)
    job = prepare_job(folder, state, tables, DOMAIN, dt=dt, duration=0.98 * duration, forcing=forcing,
                      coupling_interval=10, output_interval=0.02)
    result = run_job(job, folder, label="incipient motion", show_progress=False)
    with np.load(result.states) as frames:
        t, xs = frames["t"], frames["x"][:, -1, :]
    shift = np.linalg.norm(xs - xs[0], axis=1)
    if not np.any(shift > moved):
        raise ValueError(f"the stone did not move up to {end:.3f} m/s (predicted threshold {predicted:.3f} m/s)")
    first = int(np.argmax(shift > moved))
    return start + rate * float(t[first] - t[0]), predicted


@verification("incipient-motion")
def incipient_motion(workdir: Path) -> Figure:
    radius, bed_radius = 0.02, 0.015
    measured, predicted = incipient_speed(_new_folder(workdir, "incipient"), radius, bed_radius)
    error = abs(measured / predicted - 1) * 100
    d_n = NOMINAL_PER_DIAMETER * 2 * radius
    low, high = forces.izbash_band(d_n, DENSITY, 1000.0)
    inside = low <= measured <= high
    details = (f"stone r = {radius} m on a row of fixed r = {bed_radius} m stones, C_D = {Morison().drag}, "
               f"C_L = {LIFT_COEFFICIENT}, rolling resistance {Contact().rolling_friction}, current rising 0.01 m/s^2:\n"
               f"threshold {measured:.4f} m/s vs moment balance {predicted:.4f} m/s ({error:.2f} %)\n"
               f"Izbash band 0.86 ... 1.20 sqrt(2 g Delta D_n), D_n = {d_n:.4f} m: {low:.3f} ... {high:.3f} m/s "
               f"-> {'inside' if inside else 'OUTSIDE'}")
    return Figure("incipient-motion", error, "%", "< 2 % and inside Izbash's band", error < 2.0 and inside, details)
