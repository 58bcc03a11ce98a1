"""One DEM job on LIGGGHTS, the parent's side: render, check, start and report it (the child's side, which runs
it, is :mod:`orchestrator.dem.child`).

A job runs in a child process (``python -m orchestrator.dem.child JOB.json``, or under ``mpirun``
when the case asks for ranks): LIGGGHTS ends its process on any error, and the orchestrator must
survive that and report LIGGGHTS' own words (the tail of ``log.liggghts``).

Files of a job's folder::

    job.json            what the child was asked to do
    in.setup            the LIGGGHTS input rendered from templates/liggghts/
    log.liggghts        LIGGGHTS' log;  screen.liggghts: its screen output;  dem.log: the child's stdout
    start.restart       the restart a continued job starts from (a copy: LIGGGHTS sees relative names only)
    states/             particles_NNNNN.vtu at every output interval + particles.pvd (ParaView)
    states.npz          the same frames, compact: t, x (nf, N, 3), v (nf, N, 3)
    final.npz           the final ParticleState (plus the contact class tables)
    final.restart       LIGGGHTS restart: a later job continues from it bit for bit
    summary.json        what the job measured (written last: the job is finished when it exists)
    initial_bodies.npz, final_bodies.npz   a job with clumps: its clumps as it started and as it ended
    checkpoint.npz      the last checkpoint (every ``restart_interval`` outputs): the restart it names,
    checkpoint-0|1.restart  alternately, and the outputs up to it; a killed job resumes from it
"""

from __future__ import annotations

import json
import math
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path
from string import Template
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict

from orchestrator.case.config import Case
from orchestrator.case.limits import DEM_DT_SAFETY
from orchestrator.case.sections import Mound
from orchestrator.case.shipped import shipped
from orchestrator.coupling.forces import inertial_density
from orchestrator.coupling.particles import FLAG_FIXED, ParticleState
from orchestrator.coupling.bodies import LONE, Bodies, bodies_path
from orchestrator.dem.liggghts import SCREEN
from orchestrator.dem.properties import pair_tables
from orchestrator.physics.relations import sphere_mass
from orchestrator.physics.shapes import STONE_DRAG
from orchestrator.runtime.environment import SolverError, log_tail, mpi_prefix, run_logged

TEMPLATES = shipped("templates") / "liggghts"
PROGRESS_TAG = "@progress"
ForcingMode = Literal["none", "gravity", "water"]


class Forcing(BaseModel):
    """What drives the particles besides contacts.

    ``none``: nothing; ``gravity``: LIGGGHTS' own gravity (dry); ``water``: the buoyant weight and the
    Morison forces of :mod:`orchestrator.coupling.forces` through ``fix external``, from ``kinematics`` (None:
    still water everywhere) -- the particles' mass then includes the added mass.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)
    mode: ForcingMode
    kinematics: str | None = None
    rho: float = 1000.0
    rho_p: float = 2650.0
    c_d: float = 0.5
    body_c_d: float | None = None  # C_D of the rigid clumps (``bodies``); None: c_d, as the spheres'
    c_m: float = 1.5
    c_l: float = 0.0
    g: float = 9.81
    sampling: Literal["exposure", "centre"] = "centre"
    reference_height: float = 0.5  # stone diameters above a surface stone's top (orchestrator.coupling.forces)
    # A storm's join (orchestrator.coupling.forces.blend_records): the record of the realisation before this
    # job's, where in it that realisation's DEM ended (s), and how long the two are joined at this job's start.
    previous: str | None = None
    previous_time: float = 0.0
    join: float = 0.0
    turbulence_seed: int | None = None  # near-bed turbulence on surface stones (orchestrator.coupling.turbulence)
    bodies: str | None = None  # the job's rigid clumps (orchestrator.coupling.bodies), forced each as one body


class MoundCheck(BaseModel):
    """Adaptive staging: how much the mound may change before its wave record is computed again.

    Every ``every`` output intervals the child rebuilds the porosity (:func:`orchestrator.coupling.porosity.
    case_porosity`, with ``kappa``) and the profile (:func:`orchestrator.coupling.profile.state_profile`)
    from the particles and compares them with those the record was computed on: ``reference_porosity``
    (a porosity.npz) and the profile of ``reference_state``; above either tolerance the job ends there.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)
    case: str  # the variant's case (JSON of Case) whose flume grid and mound the porosity is rebuilt on
    kappa: float
    reference_porosity: str
    reference_state: str
    every: int
    porosity_tolerance: float
    profile_tolerance: float  # in D_n50


CHECKPOINT = "checkpoint.npz"
"""The last checkpoint of a job: the LIGGGHTS restart it names (alternately checkpoint-0/1.restart, so a
kill while one is written leaves the other) and the outputs up to it. Written atomically after its restart."""


class DemJob(BaseModel):
    """Everything the child needs; written as job.json in the job's folder."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    setup: str  # rendered LIGGGHTS input of the domain (or restart) part
    physics: str  # rendered LIGGGHTS input issued after the particles exist
    particles: str | None  # ParticleState file to create atoms from (None: continue a restart)
    flags: str  # ParticleState file whose flags/class tables the outputs carry
    forcing: Forcing
    density: float  # density LIGGGHTS integrates with (rho_p, or rho_p + C_a rho in water)
    dt: float
    duration: float
    coupling_interval: int
    output_interval: float
    start_step: int = 0  # the kinematics record's time at this job's first step, in DEM steps
    ke_per_particle: float | None = None  # stop early once the mobile particles' mean KE is below (J)
    min_duration: float = 0.0
    restart_interval: int = 0  # output intervals between checkpoints (LIGGGHTS restarts) a killed job resumes from
    check: MoundCheck | None = None  # stop early once the mound has changed more than its tolerances


@dataclass(frozen=True)
class DemResult:
    """Outputs of a finished job (paths) and what it measured."""

    folder: Path
    final_state: Path
    restart: Path
    pvd: Path
    states: Path
    t_end: float
    steps: int
    wall_seconds: float
    cpu_seconds: float
    particle_steps_per_second: float
    kinetic_energy: float  # mean per mobile particle at the end (J)
    settled: bool  # stopped early because the kinetic energy fell below ``ke_per_particle``
    resumed_at_step: int | None = None  # steps done before a kill, continued from a checkpoint
    rebuild: dict | None = None  # stopped early by a MoundCheck: criterion, value, tolerance, t
    checks: tuple[dict, ...] = ()  # every MoundCheck: t and the mound's change then


def render(name: str, **values: object) -> str:
    """templates/liggghts/NAME with ${key} filled in (a missing key is an error, not a blank)."""
    return Template((TEMPLATES / name).read_text()).substitute({k: str(v) for k, v in values.items()})


def pair_table(matrix: np.ndarray) -> str:
    """A K x K table as LIGGGHTS' peratomtypepair list (row-major, full precision)."""
    return " ".join(repr(float(v)) for v in np.asarray(matrix, dtype=float).ravel())


@dataclass(frozen=True)
class Domain:
    """The DEM box (m): x along the flume between its end walls, z up from the floor wall at zlo."""

    xlo: float
    xhi: float
    zlo: float
    zhi: float
    half_width: float  # the box spans y in [-half_width, half_width]; particles stay at y = 0


START_RESTART = "start.restart"
"""The restart a job continues, copied into its folder: LIGGGHTS reads and writes restarts by names
relative to the job folder (its working directory), so that no path of the user's (with a '#', a '$'
or a line break) ever becomes part of a LIGGGHTS input line."""


BODIES_INFILE = "bodies.txt"
"""The clumps' masses, centres and inertia for ``fix rigid`` (:func:`rigid_infile`)."""


def setup_input(domain: Domain, ntypes: int, restart: bool, clumps: bool = False) -> str:
    if restart:
        return render("restart.in", restart=START_RESTART)
    # a clump's spheres share a molecule ID, which atom style granular does not carry
    return render("domain.in", xlo=domain.xlo, xhi=domain.xhi, ylo=-domain.half_width, yhi=domain.half_width,
                  zlo=domain.zlo, zhi=domain.zhi, ntypes=ntypes,
                  atom_style="hybrid sphere molecular" if clumps else "granular")


def physics_input(domain: Domain, tables: dict[str, np.ndarray], state: ParticleState, dt: float,
                  forcing: Forcing, rolling: bool, coupling_interval: int, thermo: int = 1000,
                  clumps: Bodies | None = None) -> str:
    """physics.in for these contact tables (``properties.pair_tables``) and particles; ``clumps``: the atoms after
    its lone spheres are rigid clumps, integrated by ``fix rigid`` and never in contact within one clump."""
    n, nf = state.count, state.fixed_count
    if nf == n:
        raise ValueError("every particle is fixed: nothing to simulate")
    exclude = f"group fixed id <> 1 {nf}\nneigh_modify exclude group fixed fixed" if nf else ""
    integrate = "fix             integrate mobile nve/sphere"
    if clumps is not None:
        first = int(np.count_nonzero(clumps.body == LONE)) + 1
        exclude += "\nneigh_modify exclude molecule all"
        integrate = (f"group           clumps id <> {first} {n}\ngroup           loose subtract mobile clumps\n"
                     f"fix             integrate loose nve/sphere\nfix             bodies clumps rigid molecule "
                     f"infile {BODIES_INFILE} force * on off on torque * off on off")
    lines = {"none": "", "gravity": f"fix gravity mobile gravity {forcing.g!r} vector 0.0 0.0 -1.0",
             "water": f"fix hydro all external pf/callback {coupling_interval} 1"}
    return render("physics.in", skin=0.25 * float(state.radius.min()), exclude=exclude,
                  ntypes=tables["kn"].shape[0], **{k: pair_table(v) for k, v in tables.items()},
                  rolling_model="rolling_friction epsd2" if rolling else "", limit_force="on", dt=repr(dt),
                  zlo=domain.zlo, xlo=domain.xlo, xhi=domain.xhi, mobile=f"id <> {nf + 1} {n}",
                  forcing=lines[forcing.mode], integrate=integrate, thermo=thermo)


def rigid_infile(bodies: Bodies, density: float, x: np.ndarray) -> str:
    """LIGGGHTS 3.8's ``fix rigid ... infile`` for the clumps with their atoms at ``x`` (N, 2): the count, then per
    body (molecule ID = index + 1) ``ID mass xcm ycm zcm ixx iyy izz ixy ixz iyz`` at ``density``, the inertia turned
    as the clump has turned since placed. LIGGGHTS takes the mass, centre and inertia from it instead of summing its
    spheres (which counts their overlaps twice)."""
    centre, turn = bodies.centres(x), bodies.turn(x)
    lines = [str(bodies.count)]
    for b in range(bodies.count):
        c, s = math.cos(turn[b]), math.sin(turn[b])
        rotation = np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])
        i = density * rotation @ bodies.inertia[b] @ rotation.T
        values = [density * bodies.volume[b], centre[b, 0], 0.0, centre[b, 1], i[0, 0], i[1, 1], i[2, 2], i[0, 1],
                  i[0, 2], i[1, 2]]
        lines.append(f"{b + 1} " + " ".join(repr(float(v)) for v in values))
    return "\n".join(lines) + "\n"


def prepare_job(folder: Path, state: ParticleState, tables: dict[str, np.ndarray], domain: Domain, *, dt: float,
                duration: float, forcing: Forcing, coupling_interval: int = 100, output_interval: float | None = None,
                restart: Path | None = None, rolling: bool = True, ke_per_particle: float | None = None,
                min_duration: float = 0.0, t_start: float = 0.0, restart_interval: int = 0,
                check: MoundCheck | None = None, extra: dict[str, np.ndarray] | None = None) -> DemJob:
    """Write ``state`` as ``folder/initial.npz`` and describe a job that starts from it.

    With ``restart`` the atoms come from that LIGGGHTS restart (``state`` then only gives flags and
    the expected count); otherwise they are created from ``state``. ``forcing.mode == "water"`` makes
    LIGGGHTS integrate with the added mass included (:func:`orchestrator.coupling.forces.inertial_density`).
    ``duration``, ``output_interval`` and ``t_start`` are rounded to whole coupling intervals of steps.
    """
    # The child runs in ``folder``: every path it is given is absolute.
    folder = folder.resolve()
    restart = restart.resolve() if restart is not None else None
    forcing = forcing.model_copy(update={key: str(Path(getattr(forcing, key)).resolve())
                                         for key in ("kinematics", "previous", "bodies")
                                         if getattr(forcing, key) is not None})
    folder.mkdir(parents=True, exist_ok=True)
    if restart is not None:
        shutil.copyfile(restart, folder / START_RESTART)
    initial = folder / "initial.npz"
    state.save(initial, **(extra or {}))
    density = (inertial_density(forcing.rho_p, forcing.rho, forcing.c_m) if forcing.mode == "water"
               else forcing.rho_p)
    clumps = None
    if forcing.bodies is not None:
        clumps = Bodies.load(Path(forcing.bodies))
        (folder / BODIES_INFILE).write_text(rigid_infile(clumps, density, state.x[:, ::2]))
    return DemJob(setup=setup_input(domain, tables["kn"].shape[0], restart is not None, clumps is not None),
                  physics=physics_input(domain, tables, state, dt, forcing, rolling, coupling_interval,
                                        clumps=clumps),
                  particles=None if restart is not None else str(initial), flags=str(initial), forcing=forcing,
                  density=density, dt=dt, duration=duration, coupling_interval=coupling_interval,
                  output_interval=output_interval if output_interval is not None else duration,
                  start_step=round(t_start / (dt * coupling_interval)) * coupling_interval,
                  ke_per_particle=ke_per_particle, min_duration=min_duration, restart_interval=restart_interval,
                  check=check)


# ---------------------------------------------------------------------------------------------
# a case's DEM runs


def case_domain(case: Case, state: ParticleState | None = None) -> Domain:
    """The whole flume (higher if ``state`` has particles above it), one largest sphere wide each side of y = 0."""
    assert case.mound is not None
    r_max = max(case.mound.radii)
    top = case.flume.height if state is None else max(case.flume.height, float(state.x[:, 2].max()) + 2 * r_max)
    return Domain(0.0, case.flume.length, 0.0, top, 2 * r_max)


@dataclass(frozen=True)
class Join:
    """How a storm's realisation takes over from the one before: that realisation's record, where in it its DEM
    ended (s), and the seconds over which the two flows are joined (:func:`orchestrator.coupling.forces.
    blend_records`)."""

    previous: Path
    time: float
    length: float


def case_forcing(case: Case, kinematics: Path | None, join: Join | None = None, stage: int = 0) -> Forcing:
    """The water's forcing of a DEM stage of ``case`` (0-based ``stage``, whose turbulence has a seed of its own)."""
    assert case.mound is not None
    joined = {} if join is None else {"previous": str(join.previous), "previous_time": join.time,
                                      "join": join.length}
    if case.morison.turbulence != "none":
        joined["turbulence_seed"] = turbulence_seed(case.monte_carlo.seed, stage)
    return Forcing(mode="water", kinematics=None if kinematics is None else str(kinematics), rho=case.fluid.density,
                   rho_p=case.mound.density, c_d=case.morison.drag, body_c_d=clump_drag(case), c_m=case.morison.inertia,
                   c_l=case.morison.lift, sampling=case.morison.sampling,
                   reference_height=case.morison.reference_height, **joined)


def clump_drag(case: Case) -> float | None:
    """C_D of the case's clumps: ``morison.drag`` (a sphere's) times a stone's drag over a sphere's
    (:data:`orchestrator.physics.shapes.STONE_DRAG`); None for a mound of spheres."""
    assert case.mound is not None
    return case.morison.drag * STONE_DRAG if case.mound.shape == "clump" else None


def turbulence_seed(seed: int, stage: int) -> int:
    """The seed of a DEM stage's near-bed turbulence: drawn from the case's ``monte_carlo.seed`` and the stage."""
    return int(np.random.SeedSequence(seed, spawn_key=(TURBULENCE_KEY, stage)).generate_state(1, dtype=np.uint32)[0])


TURBULENCE_KEY = 1
"""The spawn key that sets the turbulence's seeds apart from the other draws made from ``monte_carlo.seed``."""


def reference_reduced_mass(mound: Mound) -> float:
    """m* of two stones of the mound's mean (count-weighted) mass: the pair whose restitution is exact."""
    masses = [float(sphere_mass(g.radius, mound.density)) * g.count for g in mound.gradation]
    return 0.5 * sum(masses) / sum(g.count for g in mound.gradation)


def class_arrays(path: Path) -> dict[str, np.ndarray]:
    """The contact class tables stored with a particle state file (``class_stiffness``, ``class_friction_angle``)."""
    with np.load(path) as data:
        missing = {"class_stiffness", "class_friction_angle"} - set(data.files)
        if missing:
            raise ValueError(f"{path} holds no contact classes ({', '.join(sorted(missing))}): "
                             "not a DEM state written by vofdem")
        return {"class_stiffness": data["class_stiffness"], "class_friction_angle": data["class_friction_angle"]}


def case_tables(case: Case, classes: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    assert case.mound is not None
    return pair_tables(classes["class_stiffness"], classes["class_friction_angle"], case.contact,
                       reference_reduced_mass(case.mound))


def check_timestep(dt: float, state: ParticleState, tables: dict[str, np.ndarray], density: float,
                   field: str = "contact.timestep", bodies: Bodies | None = None) -> None:
    """Refuse a DEM step above DEM_DT_SAFETY sqrt(m_min / K_max) of the sampled stiffnesses (m_min of the
    mobile stones: held-fixed ones are not integrated; of ``bodies``' clumps, the smallest mass a contact on one
    moves, :meth:`Bodies.contact_masses`)."""
    mobile = state.flag != FLAG_FIXED
    if bodies is not None:
        mobile &= bodies.body == LONE
    masses = [sphere_mass(state.radius[mobile], density)]
    if bodies is not None:
        ratio = float(np.max(tables["kt"] / tables["kn"]))
        masses.append(density * bodies.contact_masses(state.x[:, ::2], state.radius, ratio))
    m_min = float(np.concatenate(masses).min())
    k_max = float(tables["kn"].max())
    limit = DEM_DT_SAFETY * math.sqrt(m_min / k_max)
    # a clump's mass is computed from its atoms as they now stand, the case's limit from the table's shapes
    if dt > limit * (1 + 1e-6):
        raise ValueError(f"{field} = {dt:.4g} s is above the stable limit {DEM_DT_SAFETY} * sqrt(m_min / K_max) = "
                         f"{limit:.4g} s of the sampled stiffnesses (K_max = {k_max:.4g} N/m, m_min = {m_min:.4g} kg)")


def run_dem_stage(case: Case, kinematics: Path | None, start: Path, run_dir: Path, duration: float | None = None,
                  stage: int = 0, t_start: float = 0.0, show_progress: bool = True, resume: bool = False,
                  check: MoundCheck | None = None, join: Join | None = None) -> DemResult:
    """Run one DEM stage of ``case`` under the waves of ``kinematics`` (None: still water).

    ``start`` is a ``final.npz`` of :func:`orchestrator.dem.mound.build_mound` or of an earlier stage; the
    LIGGGHTS restart ``final.restart`` beside it is continued bit for bit. ``duration`` defaults to
    ``case.stage_durations[stage]``; ``t_start`` is the time in the kinematics record at the first
    step (0: the record's start; the record repeats when the stage is longer). Durations, output
    interval and ``t_start`` are rounded to whole coupling intervals of DEM steps, so a stage
    continued from another with ``t_start`` = its ``t_end`` repeats an unbroken run bit for bit.
    Outputs in ``run_dir`` (see the module docstring); the returned :class:`DemResult` names them.
    The time step (``case.dem_timestep``) is checked against the sampled stiffnesses before
    anything starts (ValueError naming ``contact.timestep``). The job writes a checkpoint every
    ``case.stages.restart_interval`` output intervals; ``resume`` continues one left in ``run_dir``
    by a killed job (:func:`run_job`). ``check`` ends the stage early once the mound has changed
    more than its tolerances (adaptive staging). ``join``: the stage is a storm's realisation taking over from
    the one before (:class:`Join`).
    """
    if case.mound is None:
        raise ValueError("case has no [mound] section: there is no DEM stage to run")
    restart = start.with_name("final.restart")
    if not restart.is_file():
        raise FileNotFoundError(f"{restart} not found: the start state {start} must come with its LIGGGHTS restart")
    if kinematics is not None and not Path(kinematics).is_file():
        raise FileNotFoundError(f"kinematics file {kinematics} not found")
    state = ParticleState.load(start)
    classes = class_arrays(start)
    tables = case_tables(case, classes)
    check_timestep(case.dem_timestep, state, tables, case.mound.density, bodies=Bodies.beside(start))
    duration = case.stage_durations[stage] if duration is None else duration
    forcing = case_forcing(case, kinematics, join, stage)
    if bodies_path(start).is_file():
        forcing = forcing.model_copy(update={"bodies": str(bodies_path(start))})
    job = prepare_job(run_dir, state, tables, case_domain(case), dt=case.dem_timestep, duration=duration,
                      forcing=forcing,
                      coupling_interval=case.stages.coupling_interval,
                      output_interval=case.stages.output_interval, restart=restart,
                      rolling=case.contact.rolling_friction > 0, t_start=t_start,
                      restart_interval=case.stages.restart_interval, check=check, extra=classes)
    return run_job(job, run_dir, ranks=case.resources.liggghts_ranks, label=f"DEM stage {stage + 1}",
                   show_progress=show_progress, resume=resume)


# ---------------------------------------------------------------------------------------------
# running a job in its child process


def run_job(job: DemJob, folder: Path, ranks: int = 1, label: str = "DEM", show_progress: bool = True,
            resume: bool = False) -> DemResult:
    """Run ``job`` in a child process in ``folder`` (created; must not hold a finished job).

    ``resume``: ``folder`` may hold this job killed part-way; it goes on from its last checkpoint
    (``job.restart_interval``), or is returned as it is if it had finished. Shows a progress bar of
    simulated time with particle-steps/s. A failed child raises :class:`SolverError` with the tails
    of its stdout and of LIGGGHTS' log.
    """
    folder = folder.resolve()
    folder.mkdir(parents=True, exist_ok=True)
    text = job.model_dump_json(indent=2)
    if resume and (folder / "job.json").is_file() and (folder / "job.json").read_text() != text:
        # Another job's checkpoint cannot be continued by this one.
        for stale in (CHECKPOINT, "summary.json", "final.npz"):
            (folder / stale).unlink(missing_ok=True)
    if resume and (folder / "summary.json").is_file():
        return _result(folder)
    if not resume and (folder / "final.npz").exists():
        raise FileExistsError(f"{folder} already holds a finished DEM job; choose a new folder")
    (folder / "job.json").write_text(text)
    (folder / "in.setup").write_text(job.setup + "\n# --- particles created here ---\n" + job.physics)
    cmd = [*mpi_prefix(ranks), sys.executable, "-m", "orchestrator.dem.child", str(folder / "job.json")]
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(TextColumn("{task.description}"), BarColumn(),
                  TextColumn("t = {task.completed:.3f} / {task.total:.3f} s"),
                  TextColumn("{task.fields[rate]}"), TimeElapsedColumn(), disable=not show_progress,
                  transient=True) as bar:
        task = bar.add_task(label, total=job.duration, rate="")

        def on_line(line: str) -> None:
            if line.startswith(PROGRESS_TAG):
                t, _, rate = (float(v) for v in line.split()[1:4])
                bar.update(task, completed=t, rate=f"{rate:.3g} particle-steps/s")

        try:
            run_logged(cmd, folder, folder / "dem.log", on_line=on_line, fail_patterns=("ERROR",))
        except SolverError as exc:
            log, screen = folder / "log.liggghts", folder / SCREEN
            raise SolverError(f"{exc}\nlast lines of {log}:\n{log_tail(log)}\n"
                              f"last lines of {screen}:\n{log_tail(screen, 10)}") from None
    return _result(folder)


def _result(folder: Path) -> DemResult:
    summary = json.loads((folder / "summary.json").read_text())
    return DemResult(folder, folder / "final.npz", folder / "final.restart", folder / "states" / "particles.pvd",
                     folder / "states.npz", summary["t_end"], summary["steps"], summary["wall_seconds"],
                     summary["cpu_seconds"], summary["particle_steps_per_second"], summary["kinetic_energy"],
                     summary["settled"], summary.get("resumed_at_step"), summary.get("rebuild"),
                     tuple(summary.get("checks", [])))
