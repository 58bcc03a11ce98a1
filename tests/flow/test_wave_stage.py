"""The wave stage on real interFoam: template -> run -> export, a porous mound, failures, the empty flume."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from foamlib import FoamFile

from orchestrator.case.config import parse_case
from orchestrator.flow.case_writing import write_wave_case
from orchestrator.flow.field_export import (
    _probed,
    export_kinematics,
    onto_heights,
    phase_average,
    record_continuity,
    read_probes,
    record_window,
    remove_drift,
    surface_elevation,
    time_derivative,
)
from orchestrator.flow.kinematics import Kinematics
from orchestrator.flow.wave_run import run_wave_case, simulated_time
from orchestrator.physics import relations
from orchestrator.post.postprocessing import wave_coefficients
from orchestrator.runtime.environment import SolverError
from tests.flow import test_case_writing as case_writing_test

# 80 x 40 cells, 4 s of waves (Ur = 14: Stokes II), ~20-40 s of interFoam each
COARSE = {
    **case_writing_test.BASE,
    "name": "coarse-flume",
    "waves": {**case_writing_test.BASE["waves"], "ramp_time": 1.0},
    # the shortest run whose record holds one period of full waves over the flume (ramp + travel + T)
    "stages": {"duration": 1.0, "wave_duration": 5.2, "export_interval": 0.05},
}
MOUND = {**case_writing_test.MOUND, "height": 0.12, "crest_width": 0.3}


def _case(mound: bool, form: str = "geometric", solver: str = "interFoam"):
    data = copy.deepcopy(COARSE)
    data["flume"]["porosity_model"] = form
    data["flume"]["solver"] = solver
    if mound:
        data["mound"] = MOUND
    return parse_case(data)


def _run(tmp_path_factory, mound: bool, form: str = "geometric", solver: str = "interFoam") -> tuple[Kinematics, object]:
    folder = tmp_path_factory.mktemp(f"mound-{form}-{solver}" if mound else "open")
    case = _case(mound, form, solver)
    write_wave_case(case, folder / "case")
    run_wave_case(folder / "case", 1, folder / f"log.{solver}", progress=False)
    return export_kinematics(folder / "case", case, folder / "kinematics.npz"), folder


@pytest.fixture(scope="module")
def open_run(tmp_path_factory):
    return _run(tmp_path_factory, mound=False)


@pytest.fixture(scope="module")
def geometric_run(tmp_path_factory):
    return _run(tmp_path_factory, mound=True)


@pytest.fixture(scope="module", params=["geometric", "drag-only"])
def mound_run(tmp_path_factory, request):
    if request.param == "geometric":
        return request.getfixturevalue("geometric_run")
    return _run(tmp_path_factory, mound=True, form=request.param)


def test_time_lines_are_parsed():
    assert simulated_time("Time = 1.2345\n") == 1.2345
    assert simulated_time("ExecutionTime = 3 s  ClockTime = 3 s") is None
    assert simulated_time("deltaT = 0.01") is None


def test_surface_elevation_is_the_water_column_minus_the_depth():
    dz = np.r_[np.full(6, 0.1), np.full(4, 0.1)]   # ten 0.1 m cells from the bed to 1 m
    alpha = np.zeros((2, 10, 3))
    alpha[0, :6] = 1.0                        # 0.6 m of water everywhere
    alpha[1, :6, 0], alpha[1, 6, 0] = 1.0, 0.5  # 0.65 m in the first column
    eta = surface_elevation(alpha, dz, depth=0.6)
    assert np.allclose(eta[0], 0.0) and eta[1, 0] == pytest.approx(0.05) and np.allclose(eta[1, 1:], -0.6)
    # cells of other heights count by their own height
    graded = surface_elevation(alpha, np.r_[np.full(6, 0.1), np.full(4, 0.2)], depth=0.6)
    assert graded[1, 0] == pytest.approx(0.1)


def test_cell_values_are_interpolated_onto_the_export_heights():
    z_from = np.array([0.006, 0.018, 0.030, 0.0415])
    values = np.stack([3.0 * z_from + 1.0, -z_from], axis=-1)[None, :, None, :].repeat(2, axis=2)  # (1, 4, 2, 2)
    z = np.array([0.0, 0.018, 0.025, 0.05])
    out = onto_heights(values, z_from, z)
    assert out.shape == (1, 4, 2, 2)
    # linear inside, the cells' own value at a centre, held at the ends
    assert np.allclose(out[0, :, 0, 0], [3 * 0.006 + 1, 3 * 0.018 + 1, 3 * 0.025 + 1, 3 * 0.0415 + 1])
    assert out[0, 1, 1, 1] == values[0, 1, 1, 1]


def test_time_derivative_is_exact_for_a_quadratic():
    t = np.linspace(0.0, 1.0, 11)
    U = np.stack([t**2, 3 * t], axis=-1)[:, None, None, :]
    dUdt = time_derivative(U, t)
    assert np.allclose(dUdt[..., 0].ravel(), 2 * t) and np.allclose(dUdt[..., 1], 3.0)


def _wave(t, growth=0.0):
    """A regular wave record on two points (U (nt, 1, 2, 2)), its amplitude optionally growing."""
    omega = 2 * np.pi / 2.0
    u = (1 + growth * t[:, None]) * np.cos(omega * t[:, None] + np.array([0.0, 1.0])[None, :])
    U = np.stack([u, 0.2 * u], axis=-1)[:, None]
    return U, np.ones(U.shape[:-1])


def test_record_is_whole_periods_of_full_waves():
    t = np.round(np.arange(1, 401) * 0.05, 10)           # 0.05 .. 20 s
    U, alpha = _wave(t)
    first, per_period, periods = record_window(t, period=2.0, full_time=2.0)
    assert (per_period, periods) == (40, 9) and t[first] >= 2.0            # 9 whole periods
    first, per_period, periods = record_window(t, period=2.0, full_time=13.3)
    assert periods == 3 and t[first] >= 13.3
    with pytest.raises(ValueError, match="wave_duration"):
        record_window(t[:30], period=2.0, full_time=1.0)   # under one period of full waves


def test_phase_averaged_record_wraps_k_times_more_smoothly():
    """A wave train still growing: one raw period jumps at the wrap, the average of k periods by 1/k of it."""
    t = np.round(np.arange(0, 401) * 0.05, 10)
    U, alpha = _wave(t, growth=0.02)
    first, p, k = record_window(t, period=2.0, full_time=2.0)
    raw = record_continuity(U[first:first + k * p + 1], alpha[first:first + k * p + 1])
    mean = phase_average(U, first, p, k)
    assert mean.shape[0] == p + 1
    averaged = record_continuity(mean, phase_average(alpha, first, p, k))
    assert raw > 0.05 and averaged < raw / k * 1.5


def test_drift_removal_makes_the_period_wrap_and_keeps_its_shape():
    t = np.linspace(0.0, 2.0, 41)
    U, alpha = _wave(t, growth=0.05)                       # grows by 10 % over the period
    dUdt = np.gradient(U, t, axis=0)
    fixed, fixed_dudt, fixed_alpha = remove_drift(U, dUdt, alpha, period=2.0)
    assert record_continuity(U, alpha) > 0.05
    assert record_continuity(fixed, fixed_alpha) < 1e-12
    np.testing.assert_allclose(fixed[0], U[0])             # the start is kept; the drift goes linearly
    np.testing.assert_allclose(fixed_dudt, dUdt - (U[-1] - U[0]) / 2.0)
    assert np.abs(fixed - U).max() <= np.abs(U[-1] - U[0]).max() + 1e-12


def test_full_waves_reach_the_mound_at_ramp_plus_travel_at_the_group_velocity():
    case = _case(True)
    reach = case.mound.trapezoid.heel
    c_g = relations.group_velocity(case.waves.period, case.flume.depth)
    assert case.full_waves_time == pytest.approx(case.waves.ramp_time + reach / c_g)
    # shallow water: c_g -> sqrt(g h); deep water: c_g -> c / 2
    assert relations.group_velocity(60.0, 0.5) == pytest.approx(np.sqrt(9.81 * 0.5), rel=1e-3)
    assert relations.group_velocity(1.0, 50.0) == pytest.approx(9.81 / (4 * np.pi), rel=1e-6)


def test_record_continuity_is_the_wrap_jump_over_the_water():
    U = np.zeros((5, 2, 3, 2))
    U[:, :, :, 0] = 1.0
    U[-1, 0, 0, 0] = 1.1
    alpha = np.ones((5, 2, 3))
    assert record_continuity(U, alpha) == pytest.approx(0.1 / 1.1)
    alpha[:, 0, 0] = 0.0                                   # the jump is in the air: ignored
    assert record_continuity(U, alpha) == 0.0


def test_a_probes_file_is_read_and_a_missed_probe_is_named(tmp_path):
    """OpenFOAM's probes format ("# Probe i (x y z)" lines, then a row per time, vectors in parentheses) into
    (times, values (nt, count, width)); a probe outside the mesh, a short or an empty file is an error naming
    the file (never NaN in the record)."""
    header = "# Probe 0 (0 0 0.05)\n# Probe 1 (0.1 0 0.05)\n#  Probe  0  1\n#  Time\n"
    path = tmp_path / "U"
    path.write_text(header + "  0.02  (1 2 3)  (4 5 6)\n  0.04  (7 8 9)  (10 11 12)\n")
    t, values = read_probes(path, 2, 3)
    assert np.array_equal(t, [0.02, 0.04]) and values.shape == (2, 2, 3)
    assert np.array_equal(values[1, 1], [10, 11, 12])
    path.write_text(header + "  0.02  (1 2 3)\n")
    with pytest.raises(ValueError, match="U: 3 values a row, expected 2 probes of 3"):
        read_probes(path, 2, 3)
    path.write_text(header.replace("(0.1 0 0.05)", "(9 0 0.05)  # Not Found") + "  0.02  (1 2 3)\n")
    with pytest.raises(ValueError, match="U: 1 of 2 probes lie in no cell"):
        read_probes(path, 2, 3)
    path.write_text(header)
    with pytest.raises(ValueError, match="U: an empty probed field"):
        read_probes(path, 2, 3)


def test_probed_times_are_the_multiples_of_the_interval_the_steps_landed_on(tmp_path):
    """The probes write their times to 8 digits; an interval of T / 20 is no short decimal, and the record's
    period must still be a whole number of its steps."""
    interval = 2.6394553008015906 / 20
    folder = tmp_path / "kinematics" / "0"
    folder.mkdir(parents=True)
    rows = "".join(f"{k * interval:.8g}  0.5\n" for k in range(100, 140))
    (folder / "alpha.water").write_text("# Probe 0 (0 0 0.05)\n#  Probe  0\n#  Time\n" + rows)
    t, values = _probed(tmp_path, "kinematics", "alpha.water", (1, 1), 1, interval)
    assert np.array_equal(t, np.arange(100, 140) * interval) and values.shape == (40, 1, 1, 1)
    with pytest.raises(ValueError, match="probed times are not every"):
        _probed(tmp_path, "kinematics", "alpha.water", (1, 1), 1, interval * 1.001)


@pytest.mark.slow
def test_exported_kinematics_of_a_real_run(open_run):
    kin, folder = open_run
    case = _case(False)
    assert (folder / "log.interFoam").read_text().rstrip().endswith("End")
    assert (folder / "case" / "case.foam").is_file()
    # the record: one phase-averaged period of full waves (the DEM repeats it)
    assert np.allclose(np.diff(kin.t), case.stages.export_interval)
    assert kin.t[0] >= case.full_waves_time - 1e-9 and kin.t[-1] <= 5.2 + 1e-9
    assert kin.t[-1] - kin.t[0] == pytest.approx(case.waves.period)
    nt = kin.t.size
    assert kin.U.shape == (nt, 40, 80, 2) and kin.dUdt.shape == kin.U.shape
    assert kin.alpha.shape == (nt, 40, 80) and np.allclose(kin.eta_x, kin.x)
    # the gauges keep the whole run, every export interval from the first to the end time
    assert kin.eta.shape == (kin.surface_times.size, 80) and kin.surface_times[-1] == pytest.approx(5.2)
    assert kin.surface_times[0] < case.waves.ramp_time
    for name in ("U", "dUdt", "alpha", "eta", "porosity"):
        assert np.all(np.isfinite(getattr(kin, name))), name
    assert kin.velocity == "pore" and np.all(kin.porosity == 1.0)
    assert np.all(kin.alpha[:, 0, :] > 0.99)      # water at the bed
    assert np.all(kin.alpha[:, -1, :] < 0.01)     # air at the top
    water = kin.alpha > 0.99          # in the water, not in the interface cells (their air moves fast)
    speed = np.linalg.norm(kin.U, axis=-1)
    # linear theory: orbital speed at the crest ~ pi H / T coth(kh) = 0.26 m/s; bounded well below 1 m/s
    assert speed[water].max() < 1.0 and speed[water].max() > 0.05
    # waves arrive: the surface moves by about H at mid-flume in the last period
    mid = np.argmin(np.abs(kin.eta_x - 1.5))
    last = kin.surface_times > kin.surface_times[-1] - case.waves.period
    height = np.ptp(kin.eta[last, mid])
    assert 0.5 * case.waves.height < height < 1.5 * case.waves.height
    # dU/dt is the time derivative of the exported U
    i = kin.t.size // 2
    central = (kin.U[i + 1] - kin.U[i - 1]) / (kin.t[i + 1] - kin.t[i - 1])
    assert np.allclose(kin.dUdt[i], central)
    again = Kinematics.load(folder / "kinematics.npz")
    assert np.array_equal(again.U, kin.U) and again.velocity == "pore"


@pytest.mark.slow
def test_mound_slows_the_flow_inside_it(open_run, mound_run):
    open_kin, _ = open_run
    mound_kin, _ = mound_run
    # the mound run exports only around the mound: its grid is a window of the open run's
    ix = np.searchsorted(open_kin.x, mound_kin.x)
    iz = np.searchsorted(open_kin.z, mound_kin.z)
    assert np.allclose(open_kin.x[ix], mound_kin.x) and np.allclose(open_kin.z[iz], mound_kin.z)
    assert mound_kin.x.size < open_kin.x.size and mound_kin.eta_x.size == open_kin.eta_x.size
    # each record is one phase-averaged period (of full waves over the mound, or over the whole flume)
    assert mound_kin.t[-1] - mound_kin.t[0] == pytest.approx(open_kin.t[-1] - open_kin.t[0])
    porous = mound_kin.porosity < 1
    assert porous.sum() > 20 and np.all(open_kin.porosity == 1)
    # U is the pore velocity (geometric form) or the superficial one (drag-only): slower either way
    assert mound_kin.velocity in ("pore", "superficial")
    open_speed = np.linalg.norm(open_kin.U[:, iz][:, :, ix], axis=-1)[:, porous].mean()
    mound_speed = np.linalg.norm(mound_kin.U, axis=-1)[:, porous].mean()
    assert mound_speed < 0.7 * open_speed, (mound_speed, open_speed)
    # the record starts when full waves cover the mound, its drift is measured, and it wraps without a jump
    assert mound_kin.t[0] >= _case(True).full_waves_time - 1e-9
    assert 0.0 < mound_kin.drift < 0.5
    assert record_continuity(mound_kin.U, mound_kin.alpha) <= 0.05


@pytest.mark.slow
def test_interIsoFoam_runs_the_porous_geometry_and_keeps_the_wave(tmp_path_factory, geometric_run):
    # flume.solver = "interIsoFoam" on the staircase porosity mesh: the incident wave at the mound, its reflection
    # and the pore flow inside it as interFoam gives them (measured: H_i 0.0776 / 0.0789 m for H = 0.08 m, K_r 0.14 /
    # 0.13, pore speed +5 %; what differs is the transmitted wave, K_t 1.10 / 0.84: docs/method/waves.md)
    case = _case(True)
    found = []
    for solver, (kin, folder) in (("interFoam", geometric_run),
                                  ("interIsoFoam", _run(tmp_path_factory, mound=True, solver="interIsoFoam"))):
        assert (folder / f"log.{solver}").read_text().rstrip().endswith("End")
        found.append({**wave_coefficients(kin.surface_times, kin.eta_x, kin.eta, case.waves.period, case.flume.depth,
                                          case.mound.trapezoid, since=case.full_waves_time,
                                          end=case.flume.length - case.flume.sponge_length),
                      "pore_speed": np.linalg.norm(kin.U, axis=-1)[:, kin.porosity < 1].mean()})
    foam, iso = found
    assert iso["incident_height"] == pytest.approx(case.waves.height, rel=0.05), found
    assert iso["reflection"] == pytest.approx(foam["reflection"], abs=0.05), found
    assert iso["pore_speed"] == pytest.approx(foam["pore_speed"], rel=0.15), found


@pytest.mark.slow
def test_failed_run_quotes_the_log_and_keeps_the_case(tmp_path):
    case = _case(False)
    write_wave_case(case, tmp_path / "case")
    waves = FoamFile(tmp_path / "case" / "constant" / "waveProperties")
    waves["inlet"]["waveModel"] = "noSuchWaveModel"
    with pytest.raises(SolverError) as info:
        run_wave_case(tmp_path / "case", 1, tmp_path / "log.interFoam", progress=False)
    assert "noSuchWaveModel" in str(info.value) and "log.interFoam" in str(info.value)
    assert (tmp_path / "log.interFoam").is_file()
    assert (tmp_path / "case" / "0" / "alpha.water").is_file() and (tmp_path / "case" / "vofdem_case.json").is_file()


@pytest.mark.slow
def test_parallel_run_matches_serial(tmp_path):
    data = copy.deepcopy(COARSE)
    # the shortest run whose export holds one period of full waves (ramp + travel to the sponge + T)
    data["waves"]["ramp_time"] = 0.3
    data["stages"].update(wave_duration=4.2, export_interval=0.05)
    exports = {}
    for ranks in (1, 2):
        case = parse_case({**data, "resources": {"openfoam_ranks": ranks}})
        root = tmp_path / f"np{ranks}"
        write_wave_case(case, root / "case")
        run_wave_case(root / "case", ranks, root / "log", progress=False)
        exports[ranks] = export_kinematics(root / "case", case, root / "kin.npz")
    assert (tmp_path / "np2" / "case" / "processor1").is_dir()
    serial, parallel = exports[1], exports[2]
    # the decomposed pressure solve converges to its tolerance differently: equal to ~1e-4 of H, not bitwise
    # the whole run's gauges: equal to a few 1e-4 of H = 0.08 m
    assert np.abs(serial.eta - parallel.eta).max() < 5e-4, np.abs(serial.eta - parallel.eta).max()
    # in the water (not in the interface cells, whose speed follows the interface's exact position)
    water = (serial.alpha > 0.99) & (parallel.alpha > 0.99)
    difference = np.abs(serial.U - parallel.U)
    # below the troughs, everywhere: measured 3.1e-3 m/s at most (Euler 3.2e-3); orbital speed 0.26 m/s
    below = np.broadcast_to((serial.z < case.flume.depth - case.waves.height / 2)[None, :, None], water.shape)
    assert difference[below].max() < 1e-2, difference[below].max()
    # up to the crests: 1.8e-3 m/s at the 99th percentile; at single points under a crest the decomposed
    # solve drifts further (measured 0.13 m/s at one point with Crank-Nicolson psi = 0.3, 0.04 with Euler)
    assert np.percentile(difference[water], 99) < 5e-3, np.percentile(difference[water], 99)


@pytest.mark.slow
def test_irregular_sea_enters_the_flume_at_its_height_and_peak(tmp_path):
    data = copy.deepcopy(COARSE)
    # 8 components of 0.7-2.3 s, repeating after 7 s; the record starts when the slowest has crossed the flume
    data["waves"].update(spectrum="jonswap", record_length=7.0)
    data["stages"].update(wave_duration=13.5, export_interval=0.05)
    case = parse_case(data)
    write_wave_case(case, tmp_path / "case")
    assert FoamFile(tmp_path / "case" / "constant" / "waveProperties")["inlet"]["waveModel"] == "irregularMultiDirectional"
    run_wave_case(tmp_path / "case", 1, tmp_path / "log.interFoam", progress=False)
    kin = export_kinematics(tmp_path / "case", case, tmp_path / "kin.npz")
    assert kin.t[0] >= case.full_waves_time - 1e-9
    assert kin.t[-1] - kin.t[0] == pytest.approx(7.0)                     # one whole sea, repeated by the DEM
    # the sea's own jump over one T_R, before its removal: a sea that did not repeat after T_R would jump by
    # about its largest speed (measured: 0.27 on this coarse grid)
    assert 0.0 < kin.drift < 0.5
    last = kin.surface_times > kin.surface_times[-1] - 7.0 + 1e-9
    gauges = (kin.eta_x > 0.0) & (kin.eta_x < 2.5)
    hm0 = 4 * kin.eta[last][:, gauges].std(axis=0)
    # the inlet makes H_m0 = 4 sqrt(m0) of the sea asked (heights read as amplitudes would give twice it);
    # on this coarse grid (15 cells per wavelength of the 0.7 s component) the short components then decay:
    # measured 0.073-0.080 m (mean 0.077) over the first 0.6 m, 0.059 m 1.5 m on (the wave-propagation issue's)
    near = kin.eta_x[gauges] < 0.6
    assert abs(hm0[near].mean() / 0.08 - 1) < 0.05, hm0[near]
    assert 0.6 < hm0.min() / 0.08 and hm0.max() / 0.08 < 1.1, hm0
    spectrum = np.abs(np.fft.rfft(kin.eta[last][:, gauges] - kin.eta[last][:, gauges].mean(axis=0), axis=0)) ** 2
    peak = np.fft.rfftfreq(int(last.sum()), 0.05)[np.argmax(spectrum.sum(axis=1))]
    assert abs(peak - 1 / 1.4) <= 1.5 / 7.0, peak                         # within a bin or so of f_p


@pytest.mark.slow
def test_empty_flume_verification(tmp_path):
    from orchestrator.case.config import load_case
    from orchestrator.flow.kinematics import Kinematics
    from orchestrator.verify.flume import CASE, DECAY_BOUND, empty_flume, propagation

    figure = empty_flume(tmp_path)
    assert figure.passed, figure.details
    # the wave keeps its height along the flume too (Euler's time scheme lost ~4 % per wavelength here)
    (kinematics,) = tmp_path.glob("run-*/kinematics.npz")
    change = propagation(Kinematics.load(kinematics), load_case(CASE))["decay"]
    assert abs(change) <= DECAY_BOUND, f"{change:+.2f} % of the height per wavelength"


def test_jonswap_sea_has_its_height_peak_and_repeats_after_its_record():
    from orchestrator.case.sections import Waves

    waves = Waves(height=0.12, period=2.0, spectrum="jonswap", record_length=40.0)
    heights, periods, phases = waves.components()
    t = np.arange(0.0, 80.0, 0.02)
    eta = (heights[:, None] / 2 * np.cos(2 * np.pi / periods[:, None] * t + phases[:, None])).sum(axis=0)
    one = t < 40.0
    assert 4 * eta[one].std() == pytest.approx(0.12, rel=1e-6)               # H_m0 = 4 sqrt(m0)
    assert np.allclose(eta[~one], eta[one], atol=1e-12)                      # the sea repeats after T_R
    assert periods[np.argmax(heights)] == pytest.approx(2.0, rel=0.06)      # the peak at T_p
    assert periods.min() >= 2.0 / relations.JONSWAP_BAND[1] - 1e-12 and periods.max() <= 2.0 / relations.JONSWAP_BAND[0]
    # waves are counted by T_m02, shorter than T_p; the record's arrival is the shortest component's
    assert 1.4 < waves.mean_period < 2.0 and waves.arrival_period == pytest.approx(periods.min())
    other = Waves(height=0.12, period=2.0, spectrum="jonswap", record_length=40.0, phase_seed=2).components()
    assert np.array_equal(other[0], heights) and not np.allclose(other[2], phases)
    regular = Waves(height=0.12, period=2.0)
    assert regular.record_period == regular.mean_period == regular.arrival_period == 2.0


def test_reflection_fit_recovers_a_partial_standing_wave():
    from orchestrator.verify.flume import gauge_heights, standing_fit

    period, k, incident, kr = 2.0, 2 * np.pi / 4.0, 0.2, 0.08
    t = np.arange(1, 161) * 0.05
    x = np.linspace(1.0, 5.0, 81)
    phase_in = k * x[None, :] - 2 * np.pi / period * t[:, None]
    phase_out = k * x[None, :] + 2 * np.pi / period * t[:, None] + 0.7
    eta = incident / 2 * (np.cos(phase_in) + kr * np.cos(phase_out))
    heights = gauge_heights(eta, t, period, periods=4)
    fitted_incident, fitted_kr = standing_fit(x, heights, k)
    assert fitted_incident == pytest.approx(incident, rel=0.01)
    assert fitted_kr == pytest.approx(kr, abs=0.005)


def test_the_wave_matrix_spans_the_waves_a_study_asks_for():
    from orchestrator.case.config import load_case
    from orchestrator.case.limits import (
        CELLS_PER_WAVE_HEIGHT,
        CELLS_PER_WAVELENGTH,
        COURANT,
        COURANT_NONLINEAR,
        COURANT_URSELL,
    )
    from orchestrator.physics import relations
    from orchestrator.physics.theory import URSELL_CNOIDAL, URSELL_STOKES_II, wave_regime
    from orchestrator.verify.flume import ANALYSIS_PERIODS, CASE, MATRIX, MATRIX_LENGTH, SETTLE_PERIODS

    regimes = []
    for row in MATRIX:
        case = row.case(load_case(CASE))
        regime = wave_regime(case.waves.height, case.waves.period, case.flume.depth)
        regimes.append(regime)
        assert regime.kh == pytest.approx(row.kh) and case.waves.height / regime.wavelength == pytest.approx(row.steepness)
        assert case.flume.length == pytest.approx(MATRIX_LENGTH * regime.wavelength)
        assert case.flume.length - case.flume.sponge_length >= 3 * regime.wavelength - 1e-9
        assert case.waves.height / case.flume.dz == pytest.approx(CELLS_PER_WAVE_HEIGHT)
        assert regime.wavelength / case.flume.dx == pytest.approx(CELLS_PER_WAVELENGTH)
        # each row's Courant number is the one its own wave gets from "auto", not the base case's
        assert case.flume.courant == (COURANT_NONLINEAR if regime.ursell > COURANT_URSELL else COURANT)
        probe = row.case(load_case(CASE), 100, 12).flume          # a probe's resolution, given per L and per H
        assert (regime.wavelength / probe.dx, case.waves.height / probe.dz) == pytest.approx((100, 12))
        assert row.case(load_case(CASE), CELLS_PER_WAVELENGTH, CELLS_PER_WAVE_HEIGHT) == case   # the probe is the case
        arrival = case.waves.ramp_time + (case.flume.length - case.flume.sponge_length) / relations.group_velocity(
            case.waves.period, case.flume.depth)                 # the analysis window starts after the front
        assert case.wave_time - ANALYSIS_PERIODS * case.waves.period >= arrival + SETTLE_PERIODS * case.waves.period
    kh = [r.kh for r in regimes]
    steepness = [r.ka / math.pi for r in regimes]
    ursell = [r.ursell for r in regimes]
    assert min(kh) <= 0.5 and max(kh) >= 2.0 and min(steepness) <= 0.01 and max(steepness) >= 0.05
    assert min(ursell) < URSELL_STOKES_II / 10 and max(ursell) > 4 * URSELL_CNOIDAL   # deep Stokes to cnoidal
    assert min(ursell) < COURANT_URSELL < max(ursell)                  # both Courant numbers are measured
    assert len(MATRIX) >= 6


@pytest.mark.parametrize("loss", [0.0, 0.01, 0.05])
def test_height_decay_is_told_apart_from_a_partial_standing_wave(loss):
    from orchestrator.post.postprocessing import height_decay

    k, incident, kr = 2 * np.pi / 2.5, 0.1, 0.08
    x = np.linspace(1.25, 7.5, 126)   # 2.5 wavelengths: the modulation does not average out
    heights = incident * (1 - loss * (x - 1.25)) * (1 + kr * np.cos(2 * k * x + 0.7))
    assert height_decay(x, heights, k) == pytest.approx(loss * incident / heights.mean(), abs=2e-4)


SHALLOW_PERIOD, SHALLOW_DEPTH = 2.64, 0.4
"""A shallow nonlinear wave, kh ~0.5 on h = 0.4 m (the matrix's kh 0.5, H/L 0.02)."""


def _shallow_wave(k: float, free: float, loss: float = 0.0, reflected: float = 0.0,
                  bound_phase: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, x, eta) of that wave over 4 periods and L/2 to 3 L: a 44 mm first harmonic at wavenumber ``k``, a 16 mm
    bound second harmonic at 2k, a free one of amplitude ``free`` at 2 omega with its own wavenumber (the dispersion
    relation's), a reflected first harmonic of amplitude ``reflected``, all losing ``loss`` per wavelength."""
    period = SHALLOW_PERIOD
    k2 = 2 * np.pi / relations.wavelength(period / 2, SHALLOW_DEPTH)
    t = np.arange(1, 4 * 264 + 1) * period / 264
    x = np.linspace(0.5, 3.0, 101) * 2 * np.pi / k
    phase = k * x[None, :] - 2 * np.pi / period * t[:, None]
    eta = (1 - loss * k * x[None, :] / (2 * np.pi)) * (
        0.044 * np.cos(phase) + 0.016 * np.cos(2 * phase + bound_phase)
        + free * np.cos(k2 * x[None, :] - 4 * np.pi / period * t[:, None] + 2.4)
        + reflected * np.cos(k * x[None, :] + 2 * np.pi / period * t[:, None] + 1.1))
    return t, x, eta


@pytest.mark.parametrize("loss", [0.0, 0.02])
def test_the_first_harmonic_tells_a_loss_from_a_free_harmonics_beat(loss):
    from orchestrator.post.postprocessing import first_harmonic_heights, gauge_heights, height_decay

    # the free second harmonic beats with the bound one over 2 pi / (k2 - 2k) = 3.6 L; the fitted stretch is half a
    # beat
    k, period = 0.5 / SHALLOW_DEPTH, SHALLOW_PERIOD
    t, x, eta = _shallow_wave(k, free=0.0025, loss=loss)
    first = height_decay(x, first_harmonic_heights(eta, t, period, 4), k) * 2 * np.pi / k
    crest = height_decay(x, gauge_heights(eta, t, period, 4), k) * 2 * np.pi / k
    assert first == pytest.approx(loss, abs=0.001)             # the first harmonic sees the loss, not the beat
    assert first_harmonic_heights(eta, t, period, 4)[0] == pytest.approx(2 * 0.044 * (1 - loss / 2), rel=1e-3)
    assert abs(crest - loss) > 0.005                           # the crest-to-trough height moves with the beat


@pytest.mark.parametrize("free", [0.0, 0.0025])
def test_the_second_harmonic_is_split_into_its_bound_and_free_parts(free):
    from orchestrator.post.postprocessing import second_harmonics

    # the steep shallow wave's k is taken from its own first harmonic: here 3 % longer than a linear wave's
    k = 0.97 * 2 * np.pi / relations.wavelength(SHALLOW_PERIOD, SHALLOW_DEPTH)
    t, x, eta = _shallow_wave(k, free, reflected=0.001, bound_phase=0.3)
    bound, found = second_harmonics(x, eta, t, SHALLOW_PERIOD, 4, SHALLOW_DEPTH)
    assert bound == pytest.approx(0.016, rel=0.01)
    assert found == pytest.approx(free, abs=2e-4)
