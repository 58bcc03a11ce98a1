"""DEM jobs on real LIGGGHTS: the closed-form verifications, outputs, refusals and reported failures."""

import json
import re
import subprocess
import sys
import xml.etree.ElementTree as ET

import meshio
import numpy as np
import pytest

from orchestrator.case.config import parse_case
from orchestrator.coupling.particles import FLAG_FIXED, FLAG_MOUND, ParticleState
from orchestrator.dem.job import Forcing, check_timestep, prepare_job, run_dem_stage, run_job
from orchestrator.runtime.environment import SolverError
from orchestrator.verify import registry
from orchestrator.coupling.bodies import clump_bodies
from orchestrator.dem.threshold import shaped
from orchestrator.physics.shapes import STONE_DRAG
from orchestrator.verify.clump_dem import clump_settling_velocity
from orchestrator.verify.dem import DOMAIN, _state, _tables, current_force, incipient_speed


@pytest.mark.parametrize("name", ["contact", "sliding", "settling", "morison", "incipient-motion", "clump-settling",
                                  "clump-incipient-motion"])
def test_verification_meets_its_bound(name, tmp_path):
    figure = registry()[name](tmp_path)
    assert figure.passed, figure.details
    assert figure.line.startswith(f"{name}: ")


def test_a_stone_on_larger_supports_needs_a_stronger_current(tmp_path):
    """The threshold follows the pocket's pivot angle: deeper pockets (larger bed stones) hold longer."""
    shallow, predicted_shallow = incipient_speed(tmp_path / "a", radius=0.02, bed_radius=0.01)
    deep, predicted_deep = incipient_speed(tmp_path / "b", radius=0.02, bed_radius=0.02)
    assert predicted_deep > 1.15 * predicted_shallow
    assert shallow == pytest.approx(predicted_shallow, rel=0.02)
    assert deep == pytest.approx(predicted_deep, rel=0.02)


def test_a_falling_clump_does_not_turn(tmp_path):
    """The water's force on a clump goes through its centre of mass: nothing turns it as it falls."""
    measured, exact, turn = clump_settling_velocity(tmp_path)
    assert measured == pytest.approx(exact, rel=0.02)
    assert abs(turn) < 1e-6


def test_a_clump_falls_at_the_terminal_velocity_of_a_stones_drag(tmp_path):
    """A clump takes its own drag coefficient (a stone's, STONE_DRAG times a sphere's), not the spheres' C_D of the
    same job: at the spheres' it would fall sqrt(STONE_DRAG) ~ 9 % faster."""
    drag = 0.5 * STONE_DRAG
    measured, exact, _ = clump_settling_velocity(tmp_path, drag=drag)
    assert measured == pytest.approx(exact, rel=0.02)
    spheres_drag, _, _ = clump_settling_velocity(tmp_path / "spheres")
    assert measured / spheres_drag == pytest.approx(STONE_DRAG**-0.5, rel=0.02)


def test_superficial_export_drives_the_pore_velocity(tmp_path):
    measured, at_pore_speed = current_force(tmp_path, speed=0.4, porosity=0.4, velocity="superficial")
    assert measured == pytest.approx(at_pore_speed, rel=1e-3)


def _falling_pair(tmp_path, **kw):
    state = _state([[0.3, 0, 0.5], [0.6, 0, 0.5]], [[0, 0, 0], [0, 0, 0]])
    defaults = dict(dt=1e-4, duration=0.1, forcing=Forcing(mode="water"), coupling_interval=10, output_interval=0.02)
    defaults.update(kw)
    return state, prepare_job(tmp_path, state, _tables(1e4, 0.3, 0.5, 1.0), DOMAIN, **defaults)


def test_outputs_series_final_state_and_restart(tmp_path):
    state, job = _falling_pair(tmp_path)
    result = run_job(job, tmp_path, show_progress=False)
    collection = ET.parse(result.pvd).getroot().find("Collection")
    files = [d.get("file") for d in collection]
    assert len(files) == 6  # t = 0, 0.02, ..., 0.1
    frame = meshio.read(result.pvd.parent / files[-1])
    final = ParticleState.load(result.final_state)
    assert np.allclose(frame.points, final.x)
    series = np.load(result.states)
    assert series["x"].shape == (6, 2, 3) and series["t"][-1] == pytest.approx(0.1)
    assert final.count == 2 and np.array_equal(final.id, [1, 2])
    assert final.v[0, 2] < 0 and final.x[0, 1] == 0.0  # sinks, stays in the plane
    assert result.restart.is_file() and (tmp_path / "log.liggghts").is_file()
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["steps"] == 1000
    # the loop times its force callback (100 calls): a share of the loop, neither nothing nor all of it
    assert 0.0 < summary["callback_seconds"] < summary["loop_seconds"] <= summary["wall_seconds"]
    assert summary["callback_share"] == pytest.approx(summary["callback_seconds"] / summary["loop_seconds"])


def test_finished_job_is_not_overwritten(tmp_path):
    _, job = _falling_pair(tmp_path, duration=0.01)
    run_job(job, tmp_path, show_progress=False)
    with pytest.raises(FileExistsError):
        run_job(job, tmp_path, show_progress=False)


def test_liggghts_error_is_reported_with_its_log(tmp_path):
    state, job = _falling_pair(tmp_path)
    broken = job.model_copy(update={"physics": job.physics.replace("nve/sphere", "nve/nosuchstyle")})
    with pytest.raises(SolverError, match="nve/nosuchstyle") as info:
        run_job(broken, tmp_path, show_progress=False)
    assert "log.liggghts" in str(info.value) and "ERROR" in str(info.value)


def test_particle_outside_the_box_is_caught(tmp_path):
    state = _state([[0.3, 0, 0.5], [5.0, 0, 0.5]], [[0, 0, 0], [0, 0, 0]])
    job = prepare_job(tmp_path, state, _tables(1e4, 0.3, 0.5, 1.0), DOMAIN, dt=1e-4, duration=0.01,
                      forcing=Forcing(mode="water"))
    with pytest.raises(SolverError, match="created 1 atoms, expected 2"):
        run_job(job, tmp_path, show_progress=False)


def _case(**contact):
    return parse_case({
        "name": "t", "flume": {"length": 2.0, "height": 0.7, "depth": 0.5, "dx": 0.02, "dz": 0.005},
        "waves": {"height": 0.05, "period": 1.5},
        "mound": {"toe": 0.7, "height": 0.1, "crest_width": 0.2, "offshore_slope": 1.5, "onshore_slope": 1.5,
                  "gradation": [{"radius": 0.02, "count": 4}], "bed_radius": 0.01, "bed_count": 10, "porosity": 0.38},
        "contact": contact, "stages": {"duration": 0.1, "wave_duration": 5.0},
    })


def test_time_step_above_the_sampled_stiffness_limit_is_refused_before_the_run(tmp_path):
    case = _case(timestep=1e-4)  # fine for the case's own K_n = 1e4 N/m
    n = 3
    start = tmp_path / "start" / "final.npz"
    start.parent.mkdir()
    state = ParticleState(np.arange(1, n + 1), np.array([[1.0, 0, 0.01], [1.1, 0, 0.01], [1.0, 0, 0.1]]),
                          np.zeros((n, 3)), np.zeros((n, 3)), np.array([0.01, 0.01, 0.02]), np.ones(n, dtype=np.int32),
                          np.array([FLAG_FIXED, FLAG_FIXED, FLAG_MOUND]))
    # a state whose sampled stiffness is 100x the case's mean: the step must be 10x smaller
    state.save(start, class_stiffness=np.array([1e6]), class_friction_angle=np.array([30.0]))
    start.with_name("final.restart").write_text("never read")
    with pytest.raises(ValueError, match="contact.timestep = 0.0001 s is above the stable limit"):
        run_dem_stage(case, None, start, tmp_path / "stage", show_progress=False)
    assert not (tmp_path / "stage").exists()


def test_check_timestep_names_the_limit():
    state = _state([[0.3, 0, 0.5]], [[0, 0, 0]])
    tables = _tables(1e4, 0.3, 0.5, 1.0)
    check_timestep(1e-4, state, tables, 2650.0)
    with pytest.raises(ValueError, match="K_max = 1e\\+04 N/m"):
        check_timestep(1e-3, state, tables, 2650.0)


@pytest.mark.slow
def test_two_mpi_ranks_give_the_serial_result(tmp_path):
    state = _state([[0.3, 0, 0.5], [0.32, 0, 0.6], [0.7, 0, 0.5]], [[0, 0, 0], [0, 0, -0.5], [0.2, 0, 0]])
    finals = []
    for ranks in (1, 2):
        folder = tmp_path / f"ranks{ranks}"
        job = prepare_job(folder, state, _tables(1e4, 0.3, 0.5, 1.0), DOMAIN, dt=1e-4, duration=0.3,
                          forcing=Forcing(mode="water"), coupling_interval=10, output_interval=0.1)
        finals.append(ParticleState.load(run_job(job, folder, ranks=ranks, show_progress=False).final_state))
    serial, parallel = finals
    assert np.abs(serial.x - state.x).max() > 0.01
    assert np.allclose(serial.x, parallel.x, rtol=0, atol=1e-12)
    assert np.allclose(serial.v, parallel.v, rtol=0, atol=1e-10)


def test_paths_with_liggghts_metacharacters_never_reach_its_input(tmp_path):
    """A restart from a folder named like a LIGGGHTS command is continued, and nothing else is run."""
    hostile = tmp_path / "a#b$c" / "x\nshell touch PWNED\n#"
    state, job = _falling_pair(hostile / "first")
    first = run_job(job, hostile / "first", show_progress=False)
    second = hostile / "second#"
    job = prepare_job(second, ParticleState.load(first.final_state), _tables(1e4, 0.3, 0.5, 1.0), DOMAIN, dt=1e-4,
                      duration=0.05, forcing=Forcing(mode="water"), coupling_interval=10, restart=first.restart)
    assert "shell" not in job.setup + job.physics and str(tmp_path) not in job.setup + job.physics
    result = run_job(job, second, show_progress=False)
    assert result.restart.is_file() and result.restart.parent == second.resolve()
    before, after = ParticleState.load(first.final_state), ParticleState.load(result.final_state)
    assert after.count == 2 and after.x[0, 2] < before.x[0, 2]  # continued, still sinking
    assert re.search(r"^read_restart\s+start.restart$", (second / "log.liggghts").read_text(), re.M)
    assert not list(tmp_path.rglob("PWNED")) and not list(tmp_path.parent.glob("PWNED"))


def test_the_child_starts_without_pandas_matplotlib_or_vtk():
    # pyvista's VTK in the process beside the one LIGGGHTS is linked to segfaults; pandas and matplotlib would
    # slow the start of every DEM job. meshio: the child writes its .vtu frames with it.
    script = ("import sys, orchestrator.dem.child, meshio; "
              "print(sorted({m.split('.')[0] for m in sys.modules} & {'pandas', 'matplotlib', 'vtk', 'vtkmodules', "
              "'pyvista'}))")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


@pytest.mark.slow
def test_clumps_on_two_mpi_ranks_give_the_serial_result(tmp_path):
    """Two clumps falling in still water onto a bed sphere, the upper across the ranks' boundary at z = 1 (the
    domain splits along its longest side): every rank forces every clump from all of its spheres."""
    placed = [shaped("tapered", 0.03, 0.4, (0.5, 1.0)), shaped("long", 0.03, -0.3, (0.51, 0.12))]
    bodies, atoms, radius = clump_bodies(placed, lone=1)
    bodies.save(tmp_path / "bodies.npz")
    n = 1 + radius.size
    state = ParticleState(np.arange(1, n + 1), np.column_stack([np.r_[0.5, atoms[:, 0]], np.zeros(n),
                                                               np.r_[0.01, atoms[:, 1]]]),
                          np.zeros((n, 3)), np.zeros((n, 3)), np.r_[0.01, radius], np.ones(n, dtype=np.int32),
                          np.r_[FLAG_FIXED, np.full(radius.size, FLAG_MOUND)])
    finals = []
    for ranks in (1, 2):
        folder = tmp_path / f"ranks{ranks}"
        forcing = Forcing(mode="water", rho=1000.0, rho_p=2650.0, c_d=0.5, bodies=str(tmp_path / "bodies.npz"))
        job = prepare_job(folder, state, _tables(1e4, 0.3, 0.5, 1.0), DOMAIN, dt=5e-5, duration=2.0,
                          forcing=forcing, coupling_interval=10, output_interval=0.5)
        finals.append(ParticleState.load(run_job(job, folder, ranks=ranks, show_progress=False).final_state))
    serial, parallel = finals
    centres = [bodies.centres(s.x[:, ::2]) for s in (state, serial, parallel)]
    assert centres[0][0, 1] - centres[1][0, 1] > 0.5  # the upper clump fell onto the lower one
    np.testing.assert_allclose(parallel.x, serial.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(parallel.v, serial.v, rtol=0, atol=1e-7)
