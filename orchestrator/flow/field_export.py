"""Export of a finished wave run: U, dU/dt, alpha.water on the regular x-z grid, as :class:`Kinematics`.

Public API
----------
``export_kinematics(case_dir, case, out_path) -> Kinematics``
    Read the probes' output (``postProcessing/{kinematics,surface}/<start time>/<field>``,
    written at every ``stages.export_interval`` by the case of
    :func:`orchestrator.flow.case_writing.write_wave_case`: the grid from the frame before full waves on, the
    gauges over the whole run), assemble the arrays of
    :mod:`orchestrator.flow.kinematics` and save them to ``out_path`` (``.npz``). The record holds the
    phase average of the whole wave periods (:func:`record_window`, :func:`phase_average`; t[-1] - t[0] = T, the
    DEM repeats it; a spectrum's whole sea, T_R = ``waves.record_length``) of full waves over the whole mound (``Case.full_waves_time``), on the grid of :func:`orchestrator.flow.case_writing.export_grid` (with a mound only
    around the mound); eta at the surface gauges (full alpha columns along the whole flume) over the whole run.
``record_window(t, period, full_time) -> (first, frames per period, periods)``
    The sampled frames the record is made of: whole periods of full waves (``Case.full_waves_time``).
``phase_average(values, first, per_period, periods) -> ndarray``
    The mean period of those: the record the DEM repeats.
``remove_drift(U, dUdt, alpha, period) -> (U, dUdt, alpha)``
    The mean period made exactly periodic (its remaining drift taken out linearly, and reported).
``record_continuity(U, alpha) -> float``
    The jump between the record's last and first frames, relative to its largest speed.
``surface_elevation(alpha, dz, depth) -> ndarray``
    eta(x, t) from the water fraction of each column of cells.
``read_probes(path, count, width) -> (t, values)``
    One probes output file of OpenFOAM.
``onto_heights(values, z_from, z) -> ndarray``
    Cell-centre values interpolated linearly onto the export's equally spaced heights.
``time_derivative(U, t) -> ndarray``
    dU/dt by central differences in time.

U is the cell velocity of the wave model: the pore velocity with the geometric porosity (the
staircase mesh's cells hold only the pores), the superficial velocity with ``porosity_model =
"drag-only"``; ``Kinematics.velocity`` says which. The probes read the cells' own values at their centres; U
and alpha are interpolated linearly in z from those onto the export's equally spaced heights (the same values
where the cells are uniform, whose centres are those heights). Porosity at a grid point is that of the cell it
lies in.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pandas as pd

from orchestrator.case.config import Case
from orchestrator.flow.case_writing import KINEMATICS_PROBES, POROSITY_FILE, SURFACE_PROBES, WaveCase
from orchestrator.flow.kinematics import Kinematics

TIME_TOLERANCE = 1e-6
"""Relative tolerance of a probed time off its multiple of the export interval (written to 8 digits)."""


def surface_elevation(alpha: np.ndarray, dz: np.ndarray, depth: float) -> np.ndarray:
    """eta = sum_k alpha_k dz_k - h over each column of cells (alpha shaped (..., nz, nx), dz (nz,)).

    The gauges probe every cell of a column at its centre, so the sum is the water depth of the column, the
    volume of fluid itself.
    """
    return np.tensordot(np.clip(alpha, 0.0, 1.0), dz, axes=([-2], [0])) - depth


def onto_heights(values: np.ndarray, z_from: np.ndarray, z: np.ndarray) -> np.ndarray:
    """``values`` (nt, n_from, ...) at the heights ``z_from`` interpolated linearly onto ``z`` (axis 1).

    Held at the end values beyond ``z_from``. A height equal to one of ``z_from`` takes its value exactly.
    """
    if z_from.size == 1:
        return np.repeat(values, z.size, axis=1)
    i = np.clip(np.searchsorted(z_from, z) - 1, 0, z_from.size - 2)
    w = np.clip((z - z_from[i]) / (z_from[i + 1] - z_from[i]), 0.0, 1.0)
    w = w.reshape(-1, *([1] * (values.ndim - 2)))
    return values[:, i] * (1.0 - w) + values[:, i + 1] * w


def time_derivative(U: np.ndarray, t: np.ndarray) -> np.ndarray:
    """dU/dt along axis 0: second-order central differences inside, one-sided at the two ends."""
    if t.size < 2:
        return np.zeros_like(U)
    return np.gradient(U, t, axis=0, edge_order=2 if t.size > 2 else 1)


def record_window(t: np.ndarray, period: float, full_time: float) -> tuple[int, int, int]:
    """(first, frames per period p, periods k) of the exported record: the last k whole periods of full waves.

    The DEM repeats the record past its end (orchestrator.coupling.forces), so it must hold whole wave periods of
    full waves (t >= ``full_time``, ``Case.full_waves_time``), or the stones would spend part of every
    repetition under the ramp's weak waves. The record is made of the largest number k of whole periods
    that end at the run's last frame and start after ``full_time``. ``T / export interval`` must be a
    whole number of frames p (``validate`` checks it); fewer than one whole period of full waves is an
    error (``validate`` refuses such a wave_duration). t equally spaced.
    """
    dt = float(t[1] - t[0]) if t.size > 1 else period
    per_period = int(round(period / dt))
    if abs(per_period * dt - period) > 1e-6 * period:
        raise ValueError(f"the wave period T = {period} s is not a whole number of export intervals ({dt} s)")
    starts = np.flatnonzero(t >= full_time - 1e-9)
    k = (t.size - 1 - starts[0]) // per_period if starts.size else 0
    if k < 1:
        raise ValueError(f"the wave run ends at t = {t[-1]:.4g} s, less than one period T = {period:.4g} s after "
                         f"full waves reach the mound (t = {full_time:.4g} s): raise stages.wave_duration")
    return int(t.size - 1 - k * per_period), per_period, int(k)


def phase_average(values: np.ndarray, first: int, per_period: int, periods: int) -> np.ndarray:
    """The mean period of ``periods`` whole periods from frame ``first``: frames 0..p of one period (axis 0).

    Phase averaging (the usual way a regular-wave flume's periodic response is read) keeps the wave
    the stones see the same in every repetition; the jump at the wrap becomes |U(t0 + kT) - U(t0)| / k,
    the drift of the not yet perfectly steady wave train over the k periods spread over one.
    """
    frames = first + np.arange(periods)[:, None] * per_period + np.arange(per_period + 1)[None, :]
    return values[frames].mean(axis=0)


def remove_drift(U: np.ndarray, dUdt: np.ndarray, alpha: np.ndarray,
                 period: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The phase-averaged period made exactly periodic: its drift D = U(T) - U(0) taken out linearly.

    U'(t) = U(t) - (t - t0) / T D, so that U'(T) = U'(0), and dU'/dt = dU/dt - D / T (the frames span one
    period T equally, axis 0); alpha likewise, clipped to [0, 1]. D is what the wave train still changed
    over the averaged periods (reflections still building up): it is reported (``Kinematics.drift``, of
    the largest speed), a longer ``stages.wave_duration`` makes it smaller, and removing it keeps the
    stones from feeling a jump at every repetition of the record.
    """
    ramp = np.linspace(0.0, 1.0, U.shape[0]).reshape(-1, *([1] * (alpha.ndim - 1)))
    drift_u, drift_a = U[-1] - U[0], alpha[-1] - alpha[0]
    return (U - ramp[..., None] * drift_u, dUdt - drift_u / period,
            np.clip(alpha - ramp * drift_a, 0.0, 1.0))


def record_continuity(U: np.ndarray, alpha: np.ndarray) -> float:
    """max |U_last - U_first| / max |U| over the water of the record's window (U (nt, nz, nx, 2)).

    The DEM wraps the record from its last frame to its first: for a steady periodic wave both are the
    same phase, and this ratio is the size of the jump the stones feel at each wrap. Points where either
    frame is mostly air (alpha < 0.5) are left out: the air's velocity does not reach the stones.
    """
    wet = (alpha[0] >= 0.5) & (alpha[-1] >= 0.5)
    if not wet.any():
        return 0.0
    speed = float(np.sqrt((U[:, wet] ** 2).sum(axis=-1)).max())
    jump = float(np.sqrt(((U[-1][wet] - U[0][wet]) ** 2).sum(axis=-1)).max())
    return jump / max(speed, 1e-12)


def read_probes(path: Path, count: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """One probes file of OpenFOAM (``# Probe`` header lines, then ``time value ...`` rows, vectors in
    parentheses): its times (nt,) and values (nt, count, width). A probe OpenFOAM did not find in any cell, a
    short or empty file is an error naming the file (never NaN in the record)."""
    if not path.is_file():
        raise FileNotFoundError(f"{path}: missing probed field (did the wave run finish?)")
    text = path.read_text()
    missed = text.count("# Not Found")
    if missed:
        raise ValueError(f"{path}: {missed} of {count} probes lie in no cell of the mesh")
    # pandas' C parser reads the rows once the vectors' parentheses are spaces
    try:
        data = pd.read_csv(io.StringIO(text.translate(_PARENTHESES)), sep=r"\s+", header=None, comment="#",
                           dtype=np.float64, engine="c").to_numpy()
    except pd.errors.EmptyDataError:
        raise ValueError(f"{path}: an empty probed field (the wave run was cut short?)") from None
    if data.shape[1] != 1 + count * width:
        raise ValueError(f"{path}: {data.shape[1] - 1} values a row, expected {count} probes of {width}")
    return data[:, 0], data[:, 1:].reshape(-1, count, width)


_PARENTHESES = str.maketrans("()", "  ")


def _probed(root: Path, name: str, field: str, shape: tuple[int, int], width: int,
            interval: float) -> tuple[np.ndarray, np.ndarray]:
    """A probes function object's field: times (checked every ``interval``) and values (nt, nz, nx, width)."""
    folder = root / name
    starts = sorted(folder.iterdir()) if folder.is_dir() else []
    if len(starts) != 1:
        raise FileNotFoundError(f"{folder}: expected one start-time folder of probes, found {len(starts)}")
    path = starts[0] / field
    written, values = read_probes(path, shape[0] * shape[1], width)
    if written.size < 2:
        raise ValueError(f"{path}: fewer than two probed times")
    # The probes write their times to writePrecision digits only; the steps land on the multiples k * interval
    # exactly (adjustableRunTime), so those are the times.
    k = np.rint(written / interval)
    off = np.abs(written - k * interval).max()
    if off > TIME_TOLERANCE * max(1.0, float(written[-1])) or np.any(np.diff(k) != 1):
        steps = np.diff(written)
        raise ValueError(f"{path}: probed times are not every {interval} s "
                         f"(steps {steps.min():.6g} .. {steps.max():.6g} s, {off:.3g} s off the multiples)")
    return k * interval, values.reshape(written.size, *shape, width)


def export_kinematics(case_dir: Path, case: Case, out_path: Path) -> Kinematics:
    """Assemble the sampled fields of the wave run in ``case_dir`` into ``out_path`` (npz)."""
    case_dir, out_path = Path(case_dir), Path(out_path)
    info = WaveCase.load(case_dir)
    xs, zs, probe_z = (np.asarray(v) for v in (info.sample_x, info.sample_z, info.probe_z))
    gx, gz = np.asarray(info.gauge_x), np.asarray(info.gauge_z)
    root = case_dir / "postProcessing"
    interval = info.export_interval
    t, U = _probed(root, KINEMATICS_PROBES, "U", (probe_z.size, xs.size), 3, interval)
    _, alpha = _probed(root, KINEMATICS_PROBES, "alpha.water", (probe_z.size, xs.size), 1, interval)
    # From the frame before full waves on, so that dU/dt is a central difference at the record's first frame.
    full = max(int(np.searchsorted(t, case.full_waves_time - 1e-9)) - 1, 0)
    t = t[full:]
    U = onto_heights(U[full:, ..., [0, 2]], probe_z, zs)
    alpha = np.clip(onto_heights(alpha[full:, ..., 0], probe_z, zs), 0.0, 1.0)
    dUdt = time_derivative(U, t)
    first, per_period, periods = record_window(t, case.waves.record_period, case.full_waves_time)
    U, dUdt, alpha = (phase_average(v, first, per_period, periods) for v in (U, dUdt, alpha))
    drift = record_continuity(U, alpha)
    U, dUdt, alpha = remove_drift(U, dUdt, alpha, case.waves.record_period)
    # The gauges keep the whole run (arrival, ramp, every period): what a flume's wave gauges record.
    eta_t, columns = _probed(root, SURFACE_PROBES, "alpha.water", (gz.size, gx.size), 1, interval)
    dz = np.diff(np.asarray(info.z_edges))
    kin = Kinematics(
        x=xs,
        z=zs,
        t=t[first:first + per_period + 1],
        U=U,
        dUdt=dUdt,
        alpha=alpha,
        porosity=_grid_porosity(case_dir, info, xs, zs),
        eta_x=gx,
        eta=surface_elevation(columns[..., 0], dz, case.flume.depth),
        drift=drift,
        eta_t=eta_t,
        velocity=info.velocity,
        depth=case.flume.depth,
    )
    out_path.parent.mkdir(parents=True, exist_ok=True)
    kin.save(out_path)
    return kin


def _grid_porosity(case_dir: Path, info: WaveCase, xs: np.ndarray, zs: np.ndarray) -> np.ndarray:
    cells = np.load(case_dir / POROSITY_FILE)
    x_edges, z_edges = np.asarray(info.x_edges), np.asarray(info.z_edges)
    ix = np.clip(np.searchsorted(x_edges, xs, side="right") - 1, 0, cells.shape[1] - 1)
    iz = np.clip(np.searchsorted(z_edges, zs, side="right") - 1, 0, cells.shape[0] - 1)
    return cells[np.ix_(iz, ix)]
