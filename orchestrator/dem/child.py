"""The child process of a DEM job: ``python -m orchestrator.dem.child JOB.json`` (under ``mpirun`` when the case
asks for ranks) runs the job that :func:`orchestrator.dem.job.prepare_job` described, on LIGGGHTS in this process
and in the job's folder, whose files :mod:`orchestrator.dem.job` lists. LIGGGHTS ends its process on any error:
the parent (:func:`orchestrator.dem.job.run_job`) survives that and reports it.
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from orchestrator.case.config import Case
from orchestrator.coupling import forces, turbulence
from orchestrator.coupling.particles import FLAG_FIXED, ParticleState
from orchestrator.coupling.porosity import PorosityField, case_porosity
from orchestrator.coupling.profile import mound_change, mound_dn50, profile_grid, state_profile
from orchestrator.coupling.bodies import LONE, Bodies, bodies_path
from orchestrator.dem.job import CHECKPOINT, PROGRESS_TAG, DemJob, MoundCheck, render
from orchestrator.dem.liggghts import Liggghts
from orchestrator.flow.kinematics import Kinematics
from orchestrator.runtime.environment import SolverError
from orchestrator.runtime.npz import save_npz


def _write_vtu(path: Path, x: np.ndarray, point_data: dict[str, np.ndarray]) -> None:
    # meshio, not pyvista: LIGGGHTS is linked to Debian's VTK 9.1 and pyvista's VTK in the same
    # process segfaults. ParaView reads the .vtu point clouds through the .pvd collection.
    import meshio

    n = x.shape[0]
    cells = [("vertex", np.arange(n).reshape(-1, 1))]
    meshio.write(path, meshio.Mesh(np.ascontiguousarray(x, dtype=float), cells, point_data=point_data))


def _write_pvd(path: Path, entries: list[tuple[float, str]]) -> None:
    rows = "\n".join(f'    <DataSet timestep="{t:.9g}" part="0" file="{f}"/>' for t, f in entries)
    path.write_text(f'<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n  <Collection>\n'
                    f"{rows}\n  </Collection>\n</VTKFile>\n")


def _write_text_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


def _scatter(base: np.ndarray, rows: np.ndarray, values: np.ndarray) -> np.ndarray:
    """A copy of ``base`` with ``values`` in the ``rows`` (a mask) it selects."""
    out = base.copy()
    out[rows] = values
    return out


class _MoundWatch:
    """The child's side of a :class:`MoundCheck`: the mound's change since the reference, and whether it is too much."""

    def __init__(self, check: MoundCheck, bodies: Bodies | None) -> None:
        self.check, self.bodies = check, bodies
        self.case = Case.model_validate_json(Path(check.case).read_text())
        assert self.case.mound is not None
        reference = ParticleState.load(Path(check.reference_state))
        self.x_grid = profile_grid(self.case.mound)
        self.profile = lambda state: state_profile(state, self.case.mound.trapezoid, self.x_grid, bodies)
        self.profile0 = self.profile(reference)
        self.dn50 = mound_dn50(reference, bodies)
        self.porosity0 = PorosityField.load(Path(check.reference_porosity)).porosity

    def change(self, state: ParticleState) -> dict[str, float]:
        porosity = case_porosity(self.case, state, self.check.kappa, self.bodies).porosity
        return mound_change(self.porosity0, porosity, self.profile0, self.profile(state), self.dn50)

    def exceeded(self, change: dict[str, float], t: float) -> dict[str, float | str] | None:
        """The first criterion above its tolerance, with its value (None: the record still holds)."""
        tolerances = {"porosity": self.check.porosity_tolerance, "profile": self.check.profile_tolerance}
        for criterion, tolerance in tolerances.items():
            if change[criterion] > tolerance:
                return {"criterion": criterion, "value": change[criterion], "tolerance": tolerance, "t": t}
        return None


@dataclass(frozen=True)
class _Rows:
    """The moving stones' rows among one rank's atoms ``ids`` (``nlocal`` local ones first, then ghosts)."""

    ids: np.ndarray
    nlocal: int
    moving: np.ndarray  # rows of every moving stone, local and ghost
    mobile: np.ndarray  # rows of the local ones, which this rank forces: the first of ``moving``
    moving_ids: np.ndarray


class _Child:
    def __init__(self, job: DemJob, folder: Path) -> None:
        self.job, self.folder = job, folder
        # Under mpirun every rank runs this; rank 0 writes the files and talks to the parent.
        self.root = int(os.environ.get("OMPI_COMM_WORLD_RANK", os.environ.get("PMI_RANK", "0"))) == 0
        self.ranks = int(os.environ.get("OMPI_COMM_WORLD_SIZE", os.environ.get("PMI_SIZE", "1")))
        self.lmp = Liggghts(folder / "log.liggghts")
        self.template = ParticleState.load(Path(job.flags))
        with np.load(job.flags) as data:
            self.extra = {k: data[k] for k in data.files if k.startswith("class_")}
        self.field = self.previous = None
        if job.forcing.mode == "water" and job.forcing.kinematics is not None:
            self.field = forces.FlowField.from_kinematics(Kinematics.load(Path(job.forcing.kinematics)))
            if job.forcing.previous is not None and job.forcing.join > 0:
                self.previous = forces.FlowField.from_kinematics(Kinematics.load(Path(job.forcing.previous)))
        self.turbulence = None
        if job.forcing.turbulence_seed is not None:
            self.turbulence = turbulence.Fluctuations(job.forcing.turbulence_seed, job.forcing.reference_height)
        self.bodies = Bodies.load(Path(job.forcing.bodies)) if job.forcing.bodies is not None else None
        if self.bodies is not None:
            # what the clump forcing needs at every coupling and never changes in a job
            moving = self.template.flag != FLAG_FIXED
            self.moving_rows = np.flatnonzero(moving)
            self.lone = np.flatnonzero((self.bodies.body == LONE) & moving)
            self.clump_ids = np.arange(1, self.bodies.count + 1)
            self.clump_dn = np.cbrt(self.bodies.volume)
            # the lone spheres' C_D, then the clumps' (a stone's), in the order clump_forces stacks them
            clumps_c_d = job.forcing.c_d if job.forcing.body_c_d is None else job.forcing.body_c_d
            self.c_d = np.r_[np.full(self.lone.size, job.forcing.c_d), np.full(self.bodies.count, clumps_c_d)]
        self._rows: _Rows | None = None
        self.run_seconds = 0.0  # inside LIGGGHTS' run commands, the force callbacks included
        self.outline = None
        if job.forcing.sampling == "exposure":
            fixed = self.template.flag == FLAG_FIXED
            self.outline = forces.Outline(self.template.x[fixed][:, [0, 2]], self.template.radius[fixed],
                                          forces.OUTLINE_TOLERANCE * 2.0 * float(self.template.radius[~fixed].min()))

    def create_atoms(self, state: ParticleState) -> None:
        lines = []
        for i in range(state.count):
            x, y, z = (float(c) for c in state.x[i])
            lines.append(f"create_atoms {int(state.type[i])} single {x!r} {y!r} {z!r} units box")
        self.lmp.commands("\n".join(lines))
        if self.lmp.natoms != state.count:
            raise SolverError(f"created {self.lmp.natoms} atoms, expected {state.count} (some outside the box?)")
        # Radius, density and velocity straight into this rank's per-atom arrays (by id): one `set`
        # command per atom would be O(N^2).
        rows = self.lmp.atom("id") - 1
        self.lmp.atom("radius")[:] = state.radius[rows]
        mass = self.job.density * 4.0 / 3.0 * np.pi * state.radius ** 3
        if self.bodies is not None:
            member = self.bodies.body != LONE
            # a clump's atoms carry its true mass between them (fix rigid takes the body's from its infile)
            summed = np.bincount(self.bodies.body[member], weights=mass[member], minlength=self.bodies.count)
            mass[member] *= self.job.density * self.bodies.volume[self.bodies.body[member]] \
                / summed[self.bodies.body[member]]
            # molecule IDs: a clump's index + 1, and one of its own for every lone sphere (a shared one would
            # exclude their contacts)
            molecule = np.where(member, self.bodies.body + 1, self.bodies.count + state.id)
            self.lmp.atom("molecule")[:] = molecule[rows]
        self.lmp.atom("rmass")[:] = mass[rows]
        self.lmp.atom("density")[:] = self.job.density
        self.lmp.atom("v")[:] = state.v[rows]
        self.lmp.atom("omega")[:] = state.omega[rows]

    def gather(self) -> ParticleState:
        """The whole state (all ranks), ordered by id."""
        g = self.lmp.gather
        return ParticleState(np.arange(1, self.template.count + 1), g("x"), g("v"), g("omega"), g("radius"),
                             g("type"), self.template.flag.copy(), self.time)

    @property
    def time(self) -> float:
        return self.lmp.step * self.job.dt

    def update_forces(self, step: int, fext: np.ndarray) -> None:
        """fix external callback: eq. 28-29's external force on every mobile particle at this step."""
        if self.bodies is not None:
            self.clump_forces(step, fext)
            return
        f = self.job.forcing
        nlocal = fext.shape[0]
        # Local atoms first, then the ghosts: under MPI a stone near a subdomain edge is covered by its
        # neighbour rank's atoms too, which shape the outline over it.
        ghosts = self.outline is not None
        ids = self.lmp.atom("id", ghosts=ghosts)
        rows = self.rows(ids, nlocal)
        # Only the moving stones: the fixed bed (most of the paper's particles) needs no force. The mobile local
        # ones lead the moving rows (local atoms come first), the ghosts only shape the outline.
        centres = np.take(self.lmp.atom("x", ghosts=ghosts), rows.moving, axis=0)[:, ::2]
        radii = np.take(self.lmp.atom("radius", ghosts=ghosts), rows.moving)
        xz, radius = centres[:rows.mobile.size], radii[:rows.mobile.size]
        n = xz.shape[0]
        c_l = np.full(n, f.c_l)
        if self.field is None:
            u, dudt, alpha = np.zeros_like(xz), np.zeros_like(xz), np.ones(n)
            submerged = alpha
        else:
            e = references = exposed = None
            if self.outline is not None:
                surface = self.outline.surface(n, rows.moving_ids, centres, radii)
                e = forces.exposure(xz[:, 1] + radius, surface, 2.0 * radius)
                # The flow above the surface only where it counts: a buried stone (e = 0) takes its centre's.
                exposed = e > 0.0
                references = forces.reference_points(xz[exposed], radius[exposed], surface[exposed],
                                                     f.reference_height)
                c_l *= e
            # Time from the whole step count: a continued job samples at exactly the times of an unbroken one.
            t = step * self.job.dt
            u, dudt, alpha, submerged = self.sampled(self.field, t, xz, e, exposed, references)
            since = t - self.job.start_step * self.job.dt
            if self.previous is not None and since < f.join:
                old = self.sampled(self.previous, f.previous_time + since, xz, e, exposed, references)
                u, dudt, alpha, submerged = forces.blend_records(old, (u, dudt, alpha, submerged), since, f.join)
            if self.turbulence is not None and e is not None:
                # the surface stones' near-bed turbulence, on their flow as far as they are exposed to it
                u = u + e[:, None] * self.turbulence(rows.moving_ids[:n], t, u, 2.0 * radius)
        velocity = np.take(self.lmp.atom("v"), rows.mobile, axis=0)[:, ::2]
        force = forces.morison_force(radius, velocity, u, dudt, alpha, f.rho, f.rho_p, f.c_d, f.c_m, c_l, f.g,
                                     submerged=submerged)
        fext[:] = 0.0
        fext[rows.mobile, 0] = force[:, 0]
        fext[rows.mobile, 2] = force[:, 1]

    def clump_forces(self, step: int, fext: np.ndarray) -> None:
        """:meth:`update_forces` of a job with clumps: each clump forced as one body through its centre of mass
        (:mod:`orchestrator.coupling.bodies`), each mobile lone sphere as a sphere at its centre. With exposure
        sampling a clump's exposure is that of its highest sphere's top under the pile's outline, over one D_n of
        the clump, and its flow is sampled ``reference_height`` D_n above that top as a sphere's is; its lift and
        near-bed turbulence act as far as it is exposed. A clump's force needs all of its spheres, which ranks
        may share: on more than one rank every rank gathers all atoms, computes every clump's force and keeps its
        own atoms' shares (the same numbers on every rank)."""
        f, bodies = self.job.forcing, self.bodies
        assert bodies is not None
        order = self.lmp.atom("id") - 1
        if self.ranks > 1:
            x, v = self.lmp.gather("x")[:, ::2], self.lmp.gather("v")[:, ::2]
        else:
            x, v = np.empty((order.size, 2)), np.empty((order.size, 2))
            x[order], v[order] = self.lmp.atom("x")[:, ::2], self.lmp.atom("v")[:, ::2]
        centre, velocity, turn = bodies.state(x, v)
        radius, lone, dn = self.template.radius, self.lone, self.clump_dn
        points = np.concatenate([x[lone], centre])
        t = step * self.job.dt
        e = np.zeros(len(points))
        if self.field is None:
            u, dudt, alpha = np.zeros_like(points), np.zeros_like(points), np.ones(len(points))
            submerged = alpha
        else:
            exposed = references = None
            if self.outline is not None:
                rows = self.moving_rows
                surface = self.outline.surface(rows.size, rows + 1, x[rows], radius[rows])
                top = bodies.tops(x, radius)
                at_top = surface[np.searchsorted(rows, top)]
                e[lone.size:] = forces.exposure(x[top, 1] + radius[top], at_top, dn)
                exposed = e > 0.0
                # a sphere of one D_n whose top is the clump's: its reference point is the clump's
                crown = np.column_stack([x[top, 0], x[top, 1] + radius[top] - 0.5 * dn])
                references = forces.reference_points(np.concatenate([x[lone], crown])[exposed],
                                                     np.r_[radius[lone], 0.5 * dn][exposed],
                                                     np.r_[np.zeros(lone.size), at_top][exposed], f.reference_height)
            u, dudt, alpha, submerged = self.sampled(self.field, t, points, e if exposed is not None else None,
                                                     exposed, references)
            if self.turbulence is not None:
                u[lone.size:] += e[lone.size:, None] * self.turbulence(self.clump_ids, t,
                                                                      u[lone.size:], dn)
        moving = np.concatenate([v[lone], velocity])
        relative = u - moving
        area = np.concatenate([forces.projected_area(radius[lone]),
                               bodies.flow_area(turn, np.arctan2(relative[lone.size:, 1], relative[lone.size:, 0]))])
        vol = np.concatenate([forces.volume(radius[lone]), bodies.volume])
        c_l = f.c_l * (e if self.outline is not None else np.ones(len(points)))
        force = forces.body_force(area, vol, moving, u, dudt, alpha, f.rho, f.rho_p, self.c_d, f.c_m, c_l, f.g,
                                  submerged=submerged)
        per_atom = bodies.spread(force[lone.size:])
        per_atom[lone] = force[:lone.size]
        fext[:] = 0.0
        fext[:, 0], fext[:, 2] = per_atom[order, 0], per_atom[order, 1]

    def rows(self, ids: np.ndarray, nlocal: int) -> _Rows:
        """Where the moving stones are among LIGGGHTS' atoms ``ids`` (local, then ghosts), found again only when the
        atoms have changed places (a re-neighbouring that moved atoms between ranks, a sort)."""
        kept = self._rows
        if kept is None or kept.nlocal != nlocal or not np.array_equal(kept.ids, ids):
            moving = np.flatnonzero(self.template.flag[ids - 1] != FLAG_FIXED)
            kept = self._rows = _Rows(ids.copy(), nlocal, moving, moving[moving < nlocal], ids[moving])
        return kept

    def sampled(self, field: forces.FlowField, t: float, xz: np.ndarray, e: np.ndarray | None,
                exposed: np.ndarray | None, references: np.ndarray | None) -> forces.Flow:
        """The flow of one record at the stones ``xz`` (n, 2), time t: at their centres, or (exposure sampling,
        ``e`` not None) blended by exposure with that at the ``references`` of the ``exposed`` ones, raised above
        the record's own pores."""
        if e is None:
            u, dudt, alpha = field.sample(t, xz)
            return u, dudt, alpha, alpha
        n = xz.shape[0]
        both = field.values(t, np.concatenate([xz, field.above_pores(references)]))
        flow = forces.blend_exposed(e, both[:n], _scatter(both[:n], exposed, both[n:]))
        return flow[:, 0:2], flow[:, 2:4], flow[:, 4], both[:n, 4]

    def command_run(self, steps: int, post: str = "") -> None:
        """LIGGGHTS' ``run``: the outline is computed afresh at its first coupling, as a job continued from a
        checkpoint at this step computes it, so the two stay bit-identical."""
        if self.outline is not None:
            self.outline.forget()
        start = time.perf_counter()
        self.lmp.command(f"run {steps}{post}")
        self.run_seconds += time.perf_counter() - start

    def run(self) -> None:
        job = self.job
        resume = self.last_checkpoint()
        if resume is None:
            self.lmp.commands(job.setup)
            if job.particles is not None:
                self.create_atoms(ParticleState.load(Path(job.particles)))
        else:
            # A killed job goes on from its last checkpoint: atoms, contact history and step count.
            self.lmp.commands(render("restart.in", restart=str(resume["restart"])))
        self.lmp.commands(job.physics)
        if resume is None:
            # LIGGGHTS' step counts the kinematics record's time in steps: the force callback comes every
            # coupling_interval steps of that count, so a continued job keeps an unbroken one's rhythm.
            self.lmp.command(f"reset_timestep {job.start_step}")
        if job.forcing.mode == "water":
            self.lmp.set_external_callback("hydro", self.update_forces)
        expected = self.template.count
        self.command_run(0)
        self.check_count(expected)
        # Whole coupling intervals: every run then starts on a step where the force callback fires
        # (run set-up calls it with full-step velocities), the same in an unbroken and a continued job.
        n_c = job.coupling_interval
        steps_total = max(1, round(job.duration / (job.dt * n_c))) * n_c
        out_every = max(1, round(job.output_interval / (job.dt * n_c))) * n_c
        states_dir = self.folder / "states"
        states_dir.mkdir(exist_ok=True)
        watch = _MoundWatch(job.check, self.bodies) if job.check is not None else None
        if resume is None:
            frames: list[tuple[float, str]] = []
            series: dict[str, list] = {"t": [], "x": [], "v": []}
            checks: list[dict[str, float]] = []
            done = 0
        else:
            frames = [(float(t), str(name)) for t, name in zip(resume["frame_t"], resume["frame_name"])]
            series = {key: list(resume[key]) for key in ("t", "x", "v")}
            checks = json.loads(str(resume["checks"]))
            done = int(resume["done"])
            self.say(f"resumed from {resume['restart']} at t = {self.time:.6g} s")

        def output() -> ParticleState:
            state = self.gather()
            if self.root:
                name = f"particles_{len(frames):05d}.vtu"
                _write_vtu(states_dir / name, state.x, {"id": state.id, "velocity": state.v, "radius": state.radius,
                                                       "type": state.type, "flag": state.flag})
                frames.append((state.t, name))
                _write_pvd(states_dir / "particles.pvd", frames)
                for key in series:
                    series[key].append(getattr(state, key))
            return state

        state = output() if resume is None else self.gather()
        settled, rebuild = False, None
        wall0, cpu0, done0 = time.perf_counter(), time.process_time(), done
        loop0, callback0 = self.run_seconds, self.lmp.callback_seconds
        while done < steps_total:
            n = min(out_every, steps_total - done)
            # One run per output interval: the forces come through the callback inside it.
            self.command_run(n, " post no")
            done += n
            self.check_count(expected)
            state = output()
            ke = self.kinetic_energy(state)
            wall = time.perf_counter() - wall0
            rate = expected * (done - done0) / wall if wall > 0 else 0.0
            self.say(f"{PROGRESS_TAG} {done * job.dt:.6g} {job.duration:.6g} {rate:.4g} {ke:.4g}")
            outputs = done // out_every
            if watch is not None and outputs % job.check.every == 0:
                change = watch.change(state)
                checks.append({"t": done * job.dt, **change})
                rebuild = watch.exceeded(change, done * job.dt)
                if rebuild is not None:
                    self.say(f"rebuild: the mound's {rebuild['criterion']} changed by {rebuild['value']:.3g} "
                             f"(> {rebuild['tolerance']:.3g}) at t = {rebuild['t']:.4g} s")
                    break
            if job.ke_per_particle is not None and done * job.dt >= job.min_duration and ke < job.ke_per_particle:
                settled = True
                self.say(f"settled: mean kinetic energy {ke:.3g} J < {job.ke_per_particle:.3g} J "
                         f"at t = {self.time:.4g} s")
                break
            if job.restart_interval and outputs % job.restart_interval == 0 and done < steps_total:
                self.write_checkpoint(outputs // job.restart_interval % 2, done, frames, series, checks)
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
        loop, callback = self.run_seconds - loop0, self.lmp.callback_seconds - callback0
        self.lmp.command("write_restart final.restart")  # in the job folder, the child's working directory
        if self.root:
            final = self.folder / "final.npz"
            state.save(final, **self.extra)
            if self.bodies is not None:
                self.bodies.save(bodies_path(final))
            np.savez_compressed(self.folder / "states.npz", **{k: np.array(v) for k, v in series.items()},
                                id=state.id, radius=state.radius, flag=state.flag)
            summary = {"t_end": self.time, "steps": done, "wall_seconds": wall, "cpu_seconds": cpu,
                       "particle_steps_per_second": expected * (done - done0) / max(wall, 1e-9),
                       "loop_seconds": loop, "callback_seconds": callback,
                       "callback_share": callback / loop if loop > 0 else 0.0,
                       "kinetic_energy": self.kinetic_energy(state), "settled": settled,
                       "resumed_at_step": done0 if resume is not None else None, "checks": checks,
                       "rebuild": rebuild}
            _write_text_atomic(self.folder / "summary.json", json.dumps(summary, indent=2))
        self.lmp.close()

    def last_checkpoint(self) -> dict[str, np.ndarray] | None:
        path = self.folder / CHECKPOINT
        if not path.is_file():
            return None
        with np.load(path) as data:
            return {k: data[k] for k in data.files}

    def write_checkpoint(self, slot: int, done: int, frames: list[tuple[float, str]], series: dict[str, list],
                         checks: list[dict[str, float]]) -> None:
        """A restart, then (atomically) the record naming it: a kill at any moment leaves a whole checkpoint."""
        restart = f"checkpoint-{slot}.restart"
        self.lmp.command(f"write_restart {restart}")
        if self.root:
            save_npz(self.folder / CHECKPOINT, restart=restart, done=done,
                     frame_t=np.array([t for t, _ in frames]), frame_name=np.array([n for _, n in frames]),
                     checks=json.dumps(checks), **{k: np.array(v) for k, v in series.items()})

    def say(self, line: str) -> None:
        if self.root:
            print(line, flush=True)

    def kinetic_energy(self, state: ParticleState) -> float:
        """Mean translational + rotational kinetic energy of the mobile particles (J)."""
        mobile = state.flag != FLAG_FIXED
        m = self.job.density * 4.0 / 3.0 * np.pi * state.radius**3
        e = 0.5 * m * np.einsum("ij,ij->i", state.v, state.v) + 0.2 * m * state.radius**2 * np.einsum(
            "ij,ij->i", state.omega, state.omega)
        return float(e[mobile].mean()) if mobile.any() else 0.0

    def check_count(self, expected: int) -> None:
        if self.lmp.natoms != expected:
            raise SolverError(f"particles lost: LIGGGHTS holds {self.lmp.natoms} of {expected} "
                              f"at t = {self.time:.6g} s")


def child_main(job_path: Path) -> None:
    job = DemJob.model_validate_json(job_path.read_text())
    os.chdir(job_path.parent)  # LIGGGHTS' restart names are relative to the job folder
    try:
        _Child(job, job_path.parent).run()
    except (SolverError, OSError) as exc:  # OSError: a full or read-only disk, said in one line
        print(f"ERROR: {exc}", flush=True)
        sys.exit(2)


if __name__ == "__main__":
    child_main(Path(sys.argv[1]))
