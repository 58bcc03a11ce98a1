"""``vofdem verify empty-flume``: wave height and reflection in the empty flume (cases/empty-flume).

The case is written, run and exported by the wave stage's own functions. Over the last
``ANALYSIS_PERIODS`` wave periods (the ramp and the first reflection from the outlet are over by
then), each gauge x of a mid-flume stretch one wavelength long gets its wave height H(x) (mean
crest-to-trough height per period of eta(x, t)). A partial standing wave modulates the heights as

    H(x) = H_i (1 + K_r cos(2 k x + phi))       (to first order in the reflection coefficient K_r)

so a least-squares fit of A + B cos 2kx + C sin 2kx gives H_i = A and K_r = sqrt(B^2 + C^2) / A
(the envelope method, Kr = (Hmax - Hmin) / (Hmax + Hmin), with the extremes taken from the fit).
Over one wavelength the modulation averages out, so the mean of H(x) is the incident height too.
The figure is the error of the mean height against ``waves.height``; both bounds must hold.

``vofdem verify waves`` runs the same empty flume for the regular waves of ``MATRIX`` (kh 0.5-2,
steepness H/L 0.01-0.05, Stokes to cnoidal range) at the cells a case gets with ``dx = dz = "auto"``
(orchestrator.case.limits: ``CELLS_PER_WAVE_HEIGHT`` per H, ``CELLS_PER_WAVELENGTH`` per L), each in a flume of
``MATRIX_LENGTH`` wavelengths of which the last is the sponge, plus the empty-flume case as it ships (run as long).
For each: the height error over the last wavelength before the sponge (>= 2 L from the inlet, where a
structure would stand) and the loss of height per wavelength along the flume
(:func:`orchestrator.post.postprocessing.height_decay`, from L / 2 to the sponge; the first harmonic's loss is shown
beside it, :func:`~orchestrator.post.postprocessing.first_harmonic_heights`: a free second harmonic beating with the
bound one moves a shallow wave's crest-to-trough height along the flume without any loss; the free one's amplitude
in % of the bound one's, :func:`~orchestrator.post.postprocessing.second_harmonics`, says how much of it there is), over
the last ``ANALYSIS_PERIODS`` periods of a run that goes on ``SETTLE_PERIODS`` periods after the full train's nominal
arrival at the sponge (ramp + travel at the group velocity): the train's front is higher than the waves behind
it (a dispersive front, and in shallow water a steepening one) and takes periods to pass, so a window right
after the arrival measures the front, not the wave. The same figures over the window ``ANALYSIS_PERIODS``
earlier show how far the train still changes. Figure: the worst height error; bound: every wave within
+-``HEIGHT_BOUND`` % and losing or gaining <= ``DECAY_BOUND`` % per wavelength.
Each wave is one resumable step of its own run folder in the work folder, ``MATRIX_WORKERS`` at a time.
"""

from __future__ import annotations

import math
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Sequence


from orchestrator.case.config import Case, load_case, parse_case
from orchestrator.case.limits import PROPAGATION_BOUND
from orchestrator.case.shipped import shipped
from orchestrator.flow.case_writing import write_wave_case
from orchestrator.flow.field_export import export_kinematics
from orchestrator.flow.kinematics import Kinematics
from orchestrator.flow.wave_run import run_wave_case
from orchestrator.physics import relations
from orchestrator.physics.theory import wave_regime
from orchestrator.post.postprocessing import (
    first_harmonic_heights,
    gauge_heights,
    height_decay,
    second_harmonics,
    standing_fit,
)
from orchestrator.runtime.runfolder import RunFolder, RunLayout
from orchestrator.verify import Figure, verification

CASE = shipped("cases") / "empty-flume"
HEIGHT_BOUND = PROPAGATION_BOUND
"""Largest |mean H - H| / H, in %."""
REFLECTION_BOUND = 0.10
ANALYSIS_PERIODS = 4


def analyse(kin: Kinematics, target: float, period: float, stretch: tuple[float, float]) -> dict[str, float]:
    """Mean height, its error in %, fitted incident height, reflection and mean level over ``stretch``."""
    gauges = (kin.eta_x >= stretch[0]) & (kin.eta_x <= stretch[1])
    x = kin.eta_x[gauges]
    heights = gauge_heights(kin.eta[:, gauges], kin.surface_times, period, ANALYSIS_PERIODS)
    k = 2 * math.pi / relations.wavelength(period, kin.depth)
    incident, reflection = standing_fit(x, heights, k)
    mean = float(heights.mean())
    per = int(round(period / kin.dt))
    setup = float(kin.eta[-per * ANALYSIS_PERIODS :, gauges].mean())
    return {
        "gauges": float(x.size),
        "mean_height": mean,
        "height_error": 100 * (mean - target) / target,
        "incident_height": incident,
        "reflection": reflection,
        "min_height": float(heights.min()),
        "max_height": float(heights.max()),
        "setup": setup,
    }


def mid_flume(case: Case) -> tuple[float, float]:
    """The gauges of ``empty-flume``: one wavelength centred between the inlet and the sponge."""
    length = relations.wavelength(case.waves.period, case.flume.depth)
    middle = 0.5 * (case.flume.length - case.flume.sponge_length)
    return middle - length / 2, middle + length / 2


@verification("empty-flume")
def empty_flume(workdir: Path) -> Figure:
    case = load_case(CASE)
    flume, waves = case.flume, case.waves
    run = Path(workdir) / time.strftime("run-%Y%m%d-%H%M%S")
    started = time.perf_counter()
    info = write_wave_case(case, run / "case")
    run_wave_case(run / "case", case.resources.openfoam_ranks, run / "log.interFoam")
    solver_seconds = time.perf_counter() - started
    kin = export_kinematics(run / "case", case, run / "kinematics.npz")

    stretch = mid_flume(case)
    length = stretch[1] - stretch[0]
    r = analyse(kin, waves.height, waves.period, stretch)
    passed = abs(r["height_error"]) <= HEIGHT_BOUND and r["reflection"] < REFLECTION_BOUND
    details = "\n".join([
        f"case {CASE / 'case.toml'}: H = {waves.height} m, T = {waves.period} s, h = {flume.depth} m, "
        f"{info.theory} (Ur = {info.ursell:.3g}, kh = {info.kh:.3g}), {len(info.x_edges) - 1} x "
        f"{len(info.z_edges) - 1} cells, sponge {flume.sponge_length} m; run in {run}",
        f"wave run + sampling: {solver_seconds:.0f} s wall; analysis over the last {ANALYSIS_PERIODS} periods, "
        f"{int(r['gauges'])} gauges at x = {stretch[0]:.2f} .. {stretch[1]:.2f} m (one wavelength L = {length:.3f} m)",
        f"mean wave height {r['mean_height']:.4f} m (gauges {r['min_height']:.4f} .. {r['max_height']:.4f} m), "
        f"error {r['height_error']:+.2f} % (bound +-{HEIGHT_BOUND:g} %)",
        f"envelope fit: incident height {r['incident_height']:.4f} m, reflection coefficient "
        f"{r['reflection']:.3f} (bound < {REFLECTION_BOUND:g}); mean water level {1000 * r['setup']:+.1f} mm "
        f"against h (the net mass the inlet and the outlet exchanged)",
    ])
    return Figure(
        name="empty-flume",
        value=r["height_error"],
        unit="%",
        bound=f"|height error| <= {HEIGHT_BOUND:g} % and reflection < {REFLECTION_BOUND:g}",
        passed=passed,
        details=details,
    )


MATRIX_DEPTH = 0.4
MATRIX_LENGTH = 4
"""Flume length in wavelengths: 3 of open flume, then 1 of sponge."""
DECAY_BOUND = 1.0
"""Largest loss (or gain) of wave height per wavelength, in %."""
MATRIX_WORKERS = 2
FRAMES_PER_PERIOD = 20
SETTLE_PERIODS = 9
"""Periods from the full train's nominal arrival at the sponge to the analysis window: measured here, the front
of the lowest long wave (kh 0.5, H/L 0.01) stood 10 % above the train behind it and took ~4 periods to pass the
last gauges; linear dispersion alone leaves the kh 2 front > 1 % off for ~4 periods. Twice that, as the trains
still change behind their fronts (the earlier window shows by how much)."""


def settled_duration(case: Case) -> float:
    """The matrix's run length for ``case``: ramp, travel over the working length at the group velocity,
    SETTLE_PERIODS and ANALYSIS_PERIODS periods, in whole sampling intervals (interFoam's adjustable step lands on
    them, and on the end)."""
    waves, flume = case.waves, case.flume
    travel = (flume.length - flume.sponge_length) / relations.group_velocity(waves.period, flume.depth)
    interval = case.stages.export_interval
    return math.ceil((waves.ramp_time + travel + (SETTLE_PERIODS + ANALYSIS_PERIODS) * waves.period) / interval) * interval


@dataclass(frozen=True)
class MatrixWave:
    """A regular wave of the matrix by its kh and steepness H / L (linear L) on ``MATRIX_DEPTH``."""

    kh: float
    steepness: float

    @property
    def name(self) -> str:
        return f"kh{self.kh:g}-s{self.steepness:g}"

    def case(self, base: Case, cells_per_wavelength: float | None = None,
             cells_per_height: float | None = None) -> Case:
        """``base`` (the empty-flume case) resized to this wave, its cells chosen by the case's own "auto" rule
        (orchestrator.case.limits.CELLS_PER_WAVELENGTH, CELLS_PER_WAVE_HEIGHT), or L / ``cells_per_wavelength`` along
        the flume and H / ``cells_per_height`` up it (the same arithmetic as the "auto" rule's, so that a probe at
        the default resolution is the very case ``vofdem verify waves`` runs); the propagation check is off, as
        what it judges is measured here."""
        h = MATRIX_DEPTH
        k = self.kh / h
        length = 2 * math.pi / k
        period = 2 * math.pi / math.sqrt(relations.GRAVITY * k * math.tanh(self.kh))
        height = self.steepness * length
        data = base.model_dump(mode="json")
        data["name"] = f"waves-{self.name}"
        data["flume"].update(length=MATRIX_LENGTH * length, sponge_length=length, depth=h,
                             height=h + 2 * height + 0.05,
                             dz=height / cells_per_height if cells_per_height else "auto",
                             dx=relations.wavelength(period, h) / cells_per_wavelength if cells_per_wavelength
                             else "auto",
                             courant="auto", check_propagation=False)
        data["waves"].update(height=height, period=period, ramp_time=2 * period)
        data["stages"].update(export_interval=period / FRAMES_PER_PERIOD)
        case = parse_case(data, f"the wave matrix's {self.name}")
        return _lasting(case, settled_duration(case))


def settled(case: Case) -> Case:
    """``case`` run at least :func:`settled_duration` long."""
    return _lasting(case, max(case.wave_time, settled_duration(case)))


def _lasting(case: Case, duration: float) -> Case:
    return case.changed("stages", wave_duration=duration)


MATRIX = (MatrixWave(0.5, 0.01), MatrixWave(0.5, 0.02), MatrixWave(1.0, 0.02), MatrixWave(1.0, 0.04),
          MatrixWave(2.0, 0.02), MatrixWave(2.0, 0.05))


def propagation(kin: Kinematics, case: Case, earlier: int = 0) -> dict[str, float]:
    """Height error over the last wavelength before the sponge and, from L / 2 on, the loss per wavelength of the
    crest-to-trough height (``decay``, what the bound judges) and of the first harmonic (``first_harmonic_decay``),
    and the free second harmonic in % of the bound one (``free_second_harmonic``), over the ANALYSIS_PERIODS
    periods that end ``earlier`` periods before the run's end."""
    waves, flume = case.waves, case.flume
    if earlier:
        stop = kin.eta.shape[0] - earlier * int(round(waves.period / kin.dt))
        kin = replace(kin, eta=kin.eta[:stop], eta_t=kin.surface_times[:stop])
    length = relations.wavelength(waves.period, flume.depth)
    end = flume.length - flume.sponge_length
    r = analyse(kin, waves.height, waves.period, (end - length, end))
    along = (kin.eta_x >= length / 2) & (kin.eta_x <= end)
    for key, heights in (("decay", gauge_heights), ("first_harmonic_decay", first_harmonic_heights)):
        along_heights = heights(kin.eta[:, along], kin.surface_times, waves.period, ANALYSIS_PERIODS)
        r[key] = 100 * length * height_decay(kin.eta_x[along], along_heights, 2 * math.pi / length)
    bound, free = second_harmonics(kin.eta_x[along], kin.eta[:, along], kin.surface_times, waves.period,
                                   ANALYSIS_PERIODS, flume.depth)
    r["free_second_harmonic"] = 100 * free / bound
    return r


def _run_row(workdir: Path, name: str, case: Case) -> tuple[dict[str, float], dict[str, float]]:
    """The row's figures over the last window and over the one ANALYSIS_PERIODS before it."""
    def work(folder: Path) -> dict[str, float]:
        write_wave_case(case, folder / "case")
        run_wave_case(folder / "case", 1, folder / "log.interFoam", progress=False)
        export_kinematics(folder / "case", case, folder / RunLayout.KINEMATICS)
        return {}

    folder = RunFolder(Path(workdir) / name, case).step("waves", work)
    kin = Kinematics.load(folder / RunLayout.KINEMATICS)
    return propagation(kin, case), propagation(kin, case, earlier=ANALYSIS_PERIODS)


def run_matrix(workdir: Path, cells_per_wavelength: float | None = None, flume: dict[str, object] | None = None,
               waves: Sequence[str] | None = None, cells_per_height: float | None = None,
               ) -> tuple[dict[str, Case], dict[str, tuple[dict[str, float], dict[str, float]]]]:
    """Every row's case and its (last, earlier) windows, run in ``workdir``, MATRIX_WORKERS at a time; the
    matrix waves at the "auto" cells or ``cells_per_wavelength`` / ``cells_per_height``, the empty flume as it
    ships but run as long;
    ``flume``: [flume] keys set in every row (e.g. ``crank_nicolson``, ``courant``, ``solver``); ``waves``: the
    names of the rows to run (default: all)."""
    base = load_case(CASE)
    rows = {w.name: w.case(base, cells_per_wavelength, cells_per_height) for w in MATRIX}
    rows["empty-flume"] = settled(base)
    # set after each row's "auto" values are chosen, so that an override such as the Courant number holds
    rows = {name: case.changed("flume", **flume) if flume else case for name, case in rows.items()
            if waves is None or name in waves}
    with ThreadPoolExecutor(MATRIX_WORKERS) as pool:
        windows = dict(zip(rows, pool.map(lambda item: _run_row(workdir, *item), rows.items())))
    return rows, windows


@verification("waves")
def wave_matrix(workdir: Path) -> Figure:
    rows, windows = run_matrix(workdir)
    results = {name: last for name, (last, _) in windows.items()}
    lines = [f"{'wave':<14} {'H (m)':>7} {'T (s)':>6} {'h (m)':>5} {'kh':>5} {'H/L':>6} {'Ur':>6} {'cells/H':>7} "
             f"{'cells/L':>7} {'Co':>4} {'H error %':>9} {'loss %/L':>8} {'1st harm.':>9} {'free a2 %':>9} {'K_r':>5} "
             f"{'before: H error %':>17} {'loss %/L':>8}"]
    for name, case in rows.items():
        w, f, (r, before) = case.waves, case.flume, windows[name]
        regime = wave_regime(w.height, w.period, f.depth)
        lines.append(f"{name:<14} {w.height:7.4f} {w.period:6.3f} {f.depth:5.2f} {regime.kh:5.2f} "
                     f"{w.height / regime.wavelength:6.3f} {regime.ursell:6.2f} {w.height / f.dz:7.1f} "
                     f"{regime.wavelength / f.dx:7.1f} {f.courant:4.2f} {r['height_error']:+9.2f} {r['decay']:8.2f} "
                     f"{r['first_harmonic_decay']:9.2f} {r['free_second_harmonic']:9.1f} {r['reflection']:5.3f} "
                     f"{before['height_error']:+17.2f} {before['decay']:8.2f}")
    worst = max(results.values(), key=lambda r: abs(r["height_error"]))["height_error"]
    # a wave that grows is as wrong as one that decays (Crank-Nicolson's side of the balance)
    passed = all(abs(r["height_error"]) <= HEIGHT_BOUND and abs(r["decay"]) <= DECAY_BOUND for r in results.values())
    lines.append(f"height error over the last wavelength before the sponge; loss of height per wavelength from L/2 "
                 f"to the sponge (negative: growth; '1st harm.': the loss of the first harmonic, which a free second "
                 f"harmonic's beat leaves as it is; 'free a2': the free second harmonic in % of the bound one); over "
                 f"the last {ANALYSIS_PERIODS} periods, {SETTLE_PERIODS} after "
                 f"the train's nominal arrival at the sponge ('before': the {ANALYSIS_PERIODS} periods before those); "
                 f"'Co': the Courant number; interFoam's ddt Crank-Nicolson "
                 f"psi = {rows['empty-flume'].flume.crank_nicolson:g} (0: Euler); runs in {workdir}")
    return Figure(
        name="waves",
        value=worst,
        unit="%",
        bound=f"every wave: |height error| <= {HEIGHT_BOUND:g} % and |loss| <= {DECAY_BOUND:g} % "
              f"per wavelength",
        passed=passed,
        details="\n".join(lines),
    )
