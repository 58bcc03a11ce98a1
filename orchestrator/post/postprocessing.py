"""Deformation metrics of the mound after a stage: what the paper reads off its Fig. 3-6, as numbers.

Profiles are the mound's upper envelope z_top(x) on a regular x grid (:mod:`orchestrator.coupling.profile`),
with the bed top z_b where no mound stone is. Between a reference profile z_0 (usually the incipient mound)
and a later one z_1:

    A_e = int max(z_0 - z_1, 0) dx,   A_d = int max(z_1 - z_0, 0) dx                       (M1)

integrated exactly for piecewise-linear profiles (sign changes inside an interval are located).
The metrics' profiles are taken with a round profiler foot of diameter PROBE_DIAMETER * D_n50
(:func:`orchestrator.coupling.profile.mound_profile`). The damage level (Broderick 1983; van der Meer 1988) is

    S = A_e / D_n50^2,   D_n50 = (M_50 / rho_p)^(1/3)                                        (M2)

with M_50 the median of the mound stones' mass distribution (the stone at which the cumulative mass,
stones sorted by size, reaches 50 %); for spheres D_n = (pi / 6)^(1/3) D = 0.806 D. The crest
height is the mean of z_top - z_b over the initial crest [x_c0, x_c1]; its settlement is the drop
from the reference. The regions offshore slope / crest / onshore slope are those of the initial
trapezoid, by each stone's position in the reference state; displacements are matched by particle id.
The damage per segment S_seg integrates eq. M1 over the segment's x range only (the three add up to S).

Wave loading (Van der Meer 1988; Van der Meer, d'Angremond & Gerding 1995), with Delta = rho_p / rho - 1:

    N_s = H / (Delta D_n50),   N_s* = N_s s_op^(-1/3),   s_op = 2 pi H / (g T^2)           (M3)

and the number of waves of a stage N = (DEM time of the stage) / T. Wave heights at gauges are the
mean crest-to-trough height per period; a partial standing wave modulates them along the flume as
H(x) = H_i (1 + K_r cos(2 k x + phi)) (to first order in K_r), so a least-squares fit of
A + B cos 2kx + C sin 2kx over a stretch offshore of the mound gives the incident height H_i = A and
the reflection coefficient K_r = sqrt(B^2 + C^2) / A; the transmission coefficient is
K_t = mean H(x) over a stretch onshore of the mound / H_i.                                     (M4)
An irregular sea (a spectrum, periodic in T_R) is separated frequency by frequency instead (Mansard &
Funke 1980): the Fourier amplitude of the last whole T_R at each gauge, A_j(x) = a_I,j e^(-i k_j x) +
a_R,j e^(i k_j x) fitted by least squares over the offshore stretch, H_m0,i = 4 sqrt(sum |a_I,j|^2 / 2),
K_r = sqrt(sum |a_R,j|^2 / sum |a_I,j|^2), K_t = mean H_m0 (= 4 std eta) onshore / H_m0,i; N_s and N_s*
then take H_m0,i and T_p, and N = (DEM time) / T_m02.                                          (M5)
Particle states are :class:`orchestrator.coupling.particles.ParticleState` (x (N, 3), z in column 2).
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
import numpy as np

from orchestrator.case.geometry import REGIONS, Trapezoid
from orchestrator.case.sections import Waves
from orchestrator.coupling.bodies import Bodies, stones
from orchestrator.coupling.forces import volume
from orchestrator.coupling.particles import ParticleState
from orchestrator.coupling.profile import PROBE_DIAMETER, crest_height, mound_stones, nominal_diameter, state_profile
from orchestrator.physics import relations
from orchestrator.post.definitions import NAME_FIELDS, definition, ordered
from orchestrator.runtime.strict_json import strict


def _positive_part_integral(x: np.ndarray, d: np.ndarray) -> float:
    """int max(d, 0) dx for d linear between the grid points."""
    dx, d0, d1 = np.diff(x), d[:-1], d[1:]
    p0, p1 = np.maximum(d0, 0.0), np.maximum(d1, 0.0)
    same = (d0 >= 0) == (d1 >= 0)
    span = np.abs(d0) + np.abs(d1)
    crossing = 0.5 * dx * np.maximum(p0, p1) ** 2 / np.where(span > 0, span, 1.0)
    return float(np.sum(np.where(same, 0.5 * dx * (p0 + p1), crossing)))


def eroded_deposited(x_grid: np.ndarray, before: np.ndarray, after: np.ndarray) -> tuple[float, float]:
    """(A_e, A_d) of eq. M1, m^2 per metre of flume width."""
    x_grid, before, after = (np.asarray(a, dtype=float) for a in (x_grid, before, after))
    if not (x_grid.shape == before.shape == after.shape) or x_grid.ndim != 1:
        raise ValueError(f"profiles must share the grid's shape {x_grid.shape}, got {before.shape}, {after.shape}")
    if np.any(np.diff(x_grid) <= 0):
        raise ValueError("x_grid must be strictly increasing")
    return _positive_part_integral(x_grid, before - after), _positive_part_integral(x_grid, after - before)


def segment_eroded_areas(x_grid: np.ndarray, before: np.ndarray, after: np.ndarray,
                         trapezoid: Trapezoid) -> dict[str, float]:
    """A_e of eq. M1 over each segment of REGIONS (split at the design crest's edges, which are added to the grid)."""
    x_grid, before, after = (np.asarray(a, dtype=float) for a in (x_grid, before, after))
    edges = [-math.inf, trapezoid.crest_start, trapezoid.crest_end, math.inf]
    out = {}
    for name, lo, hi in zip(REGIONS, edges[:-1], edges[1:]):
        inner = (x_grid > lo) & (x_grid < hi)
        bounds = [b for b in (lo, hi) if x_grid[0] < b < x_grid[-1]]
        x = np.sort(np.concatenate([x_grid[inner], bounds]))
        if x.size < 2:
            out[name] = 0.0
            continue
        out[name] = eroded_deposited(x, np.interp(x, x_grid, before), np.interp(x, x_grid, after))[0]
    return out


DISPLACED = (0.5, 1.0)
"""Displacement thresholds, in D_n50, of the displaced-stone counts."""


def displaced_counts(d: np.ndarray, dn50: float, thresholds: Sequence[float] = DISPLACED) -> dict[float, int]:
    """Number of stones whose displacement |d| (rows of d) exceeds each threshold (in D_n50)."""
    moved = np.linalg.norm(np.asarray(d, dtype=float), axis=1) / dn50
    return {t: int(np.count_nonzero(moved > t)) for t in thresholds}


def stability_numbers(height: float, period: float, rho_p: float, rho: float, dn50: float) -> dict[str, float]:
    """N_s, N_s* and s_op of eq. M3 for regular waves of height H and period T."""
    delta = rho_p / rho - 1.0
    ns = height / (delta * dn50)
    s_op = 2 * math.pi * height / (relations.GRAVITY * period**2)
    return {"stability_number": ns, "stability_number_spectral": ns * s_op ** (-1.0 / 3.0), "steepness_op": s_op}


def _last_periods(eta: np.ndarray, t: np.ndarray, period: float, periods: int) -> np.ndarray:
    """The last ``periods`` whole periods of ``eta`` (nt, ng), shaped (periods, samples per period, ng)."""
    dt = float(t[1] - t[0])
    per = int(round(period / dt))
    if per * periods > t.size:
        raise ValueError(f"the run holds {t.size * dt:.3g} s, the analysis needs {periods} periods of {period} s")
    return eta[-per * periods :].reshape(periods, per, -1)


def gauge_heights(eta: np.ndarray, t: np.ndarray, period: float, periods: int) -> np.ndarray:
    """Mean crest-to-trough height per period over the last ``periods`` periods; eta shaped (nt, ng)."""
    window = _last_periods(eta, t, period, periods)
    return (window.max(axis=1) - window.min(axis=1)).mean(axis=0)


def _harmonics(eta: np.ndarray, t: np.ndarray, period: float, periods: int, order: int) -> np.ndarray:
    """Each gauge's complex amplitude at ``order`` omega, 2/N sum eta e^(-i order omega t) over the last ``periods``
    periods (a wave a cos(k x - omega t) gives a e^(-i k x)); eta shaped (nt, ng)."""
    window = _last_periods(eta, t, period, periods)
    flat = window.reshape(-1, window.shape[-1])
    phase = np.exp(-2j * math.pi * order * t[-flat.shape[0]:] / period)[:, None]
    return 2 * (flat * phase).mean(axis=0)


def first_harmonic_heights(eta: np.ndarray, t: np.ndarray, period: float, periods: int) -> np.ndarray:
    """Twice the amplitude of each gauge's first harmonic over the last ``periods`` periods (H of a linear wave);
    eta shaped (nt, ng). A free second harmonic beating with the bound one (both at 2 omega, at different
    wavenumbers) moves a shallow wave's crest-to-trough height along the flume without any loss; it leaves the
    first harmonic, which carries the wave, as it is."""
    return 2 * np.abs(_harmonics(eta, t, period, periods, 1))


def second_harmonics(x: np.ndarray, eta: np.ndarray, t: np.ndarray, period: float, periods: int,
                     depth: float) -> tuple[float, float]:
    """(bound, free) amplitudes [m] of the second harmonic along the gauges at ``x``, over the last ``periods``
    periods; eta shaped (nt, ng). The gauges' amplitudes at 2 omega are fitted by least squares as
    A_2(x) = a_b e^(-2 i k x) + a_f e^(-i k_2 x) + a_r e^(i k_2 x) (Mansard & Funke's separation, eq. M5, with the
    bound part), k from the slope of the first harmonic's phase along x (a steep wave is longer than a linear one
    and the beat length 2 pi / (k_2 - 2 k) is sensitive to it), k_2 the free wave's at 2 omega from the linear
    dispersion relation. A free second harmonic is what a wave generated out of its permanent form sheds."""
    first = _harmonics(eta, t, period, periods, 1)
    k = -np.polyfit(x, np.unwrap(np.angle(first)), 1)[0]
    k2 = 2 * math.pi / relations.wavelength(period / 2, depth)
    basis = np.exp(-1j * np.outer(x, [2 * k, k2, -k2]))
    (bound, free, _), *_ = np.linalg.lstsq(basis, _harmonics(eta, t, period, periods, 2), rcond=None)
    return float(abs(bound)), float(abs(free))


def standing_fit(x: np.ndarray, heights: np.ndarray, wavenumber: float) -> tuple[float, float]:
    """(H_i, K_r) from H(x) = A + B cos 2kx + C sin 2kx (least squares); K_r = sqrt(B^2 + C^2) / A (eq. M4)."""
    (a, b, c), *_ = np.linalg.lstsq(_standing_basis(x, wavenumber), heights, rcond=None)
    return float(a), float(math.hypot(b, c) / a)


def height_decay(x: np.ndarray, heights: np.ndarray, wavenumber: float) -> float:
    """The relative loss of wave height per metre along ``x``: -D / A of the least-squares fit
    H(x) = A + D (x - mean x) + B cos 2kx + C sin 2kx (the partial standing wave of eq. M4 fitted with it,
    so that its modulation does not pass for a trend)."""
    centred = (x - x.mean())[:, None]
    (a, _, _, d), *_ = np.linalg.lstsq(np.hstack([_standing_basis(x, wavenumber), centred]), heights, rcond=None)
    return float(-d / a)


def _standing_basis(x: np.ndarray, wavenumber: float) -> np.ndarray:
    return np.column_stack([np.ones_like(x), np.cos(2 * wavenumber * x), np.sin(2 * wavenumber * x)])


def gauge_stretches(eta_x: np.ndarray, trapezoid: Trapezoid, length: float, end: float) -> tuple[np.ndarray, np.ndarray]:
    """(offshore, onshore) gauge masks of eq. M4/M5: one wavelength ``length`` ending L / 4 before the toe; from L / 4
    past the heel to ``end``, at most L long."""
    off = (eta_x >= trapezoid.toe - 1.25 * length) & (eta_x <= trapezoid.toe - 0.25 * length)
    on = (eta_x >= trapezoid.heel + 0.25 * length) & (eta_x <= min(trapezoid.heel + 1.25 * length, end))
    return off, on


def wave_coefficients(t: np.ndarray, eta_x: np.ndarray, eta: np.ndarray, period: float, depth: float,
                      trapezoid: Trapezoid, since: float, end: float, periods: int = 4) -> dict[str, float | None]:
    """Incident height H_i, K_r and K_t of eq. M4 from the gauges, over the last whole periods after ``since``.

    Offshore stretch: one wavelength L ending L / 4 before the toe (from the first gauge on); onshore
    stretch: from L / 4 past the heel to ``end`` (e.g. the sponge's start), at most L long. None where a
    stretch holds fewer than 3 gauges or the record less than one period after ``since``.
    """
    none: dict[str, float | None] = {"incident_height": None, "reflection": None, "transmission": None}
    available = int((float(t[-1]) - since) // period)
    if available < 1:
        return none
    k = 2 * math.pi / relations.wavelength(period, depth)
    heights = gauge_heights(eta, t, period, min(periods, available))
    off, on = gauge_stretches(eta_x, trapezoid, 2 * math.pi / k, end)
    if np.count_nonzero(off) < 3:
        return none
    incident, reflection = standing_fit(eta_x[off], heights[off], k)
    transmission = float(heights[on].mean() / incident) if np.count_nonzero(on) >= 3 else None
    return {"incident_height": incident, "reflection": reflection, "transmission": transmission}


SPECTRAL_BAND = (0.5, 2.5)
"""Frequencies f / f_p separated by eq. M5: the generated band (orchestrator.physics.relations.JONSWAP_BAND) with
room for the frequencies the flume's nonlinearity moves energy to."""


def spectral_coefficients(t: np.ndarray, eta_x: np.ndarray, eta: np.ndarray, waves: Waves, depth: float,
                          trapezoid: Trapezoid, since: float, end: float) -> dict[str, float | None]:
    """H_m0,i, K_r and K_t of eq. M5 over the last whole T_R of an irregular sea after ``since`` (stretches as
    :func:`wave_coefficients`, at the peak's wavelength)."""
    none: dict[str, float | None] = {"incident_height": None, "reflection": None, "transmission": None}
    record = waves.record_period
    dt = float(t[1] - t[0])
    n = int(round(record / dt))
    if float(t[-1]) - since < record or n > t.size:
        return none
    off, on = gauge_stretches(eta_x, trapezoid, relations.wavelength(waves.period, depth), end)
    if np.count_nonzero(off) < 3:
        return none
    window = eta[-n:] - eta[-n:].mean(axis=0)
    amplitude = 2.0 * np.fft.rfft(window, axis=0) / n
    f = np.fft.rfftfreq(n, dt)
    fp = 1.0 / waves.period
    incident = reflected = 0.0
    for j in np.flatnonzero((f >= SPECTRAL_BAND[0] * fp) & (f <= SPECTRAL_BAND[1] * fp)):
        k = 2 * math.pi / relations.wavelength(1.0 / f[j], depth)
        basis = np.column_stack([np.exp(-1j * k * eta_x[off]), np.exp(1j * k * eta_x[off])])
        (a_i, a_r), *_ = np.linalg.lstsq(basis, amplitude[j, off], rcond=None)
        incident += abs(a_i) ** 2
        reflected += abs(a_r) ** 2
    h_i = 4.0 * math.sqrt(incident / 2)
    transmission = float(4.0 * window[:, on].std(axis=0).mean() / h_i) if np.count_nonzero(on) >= 3 else None
    return {"incident_height": h_i, "reflection": math.sqrt(reflected / incident), "transmission": transmission}


def sea_coefficients(t: np.ndarray, eta_x: np.ndarray, eta: np.ndarray, waves: Waves, depth: float,
                     trapezoid: Trapezoid, since: float, end: float) -> dict[str, float | None]:
    """H_i, K_r, K_t of the gauges for ``waves``: eq. M4 for regular waves, eq. M5 for a spectrum."""
    if waves.spectrum == "regular":
        return wave_coefficients(t, eta_x, eta, waves.period, depth, trapezoid, since, end)
    return spectral_coefficients(t, eta_x, eta, waves, depth, trapezoid, since, end)


def damage_level(eroded_area: float, dn50: float) -> float:
    """S = A_e / D_n50^2 (eq. M2)."""
    return eroded_area / dn50**2


def centroid(x: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """Mass centroid (x, z) of equal-density spheres, x (N, 3) with z in column 2."""
    w = volume(radius)
    return np.array([np.average(x[:, 0], weights=w), np.average(x[:, 2], weights=w)])


def match_ids(reference_ids: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """Index into ``ids`` of every reference id (all must be present: lost particles are an error)."""
    order = np.argsort(ids)
    pos = np.searchsorted(ids, reference_ids, sorter=order)
    pos = np.minimum(pos, ids.size - 1)
    found = order[pos]
    missing = ids[found] != reference_ids
    if missing.any():
        raise ValueError(f"{int(missing.sum())} reference particles are missing (e.g. id {reference_ids[missing][0]})")
    return found


def displacements(reference: ParticleState, current: ParticleState) -> np.ndarray:
    """Displacement (N, 3) of each reference particle, in the reference's order."""
    return current.x[match_ids(reference.id, current.id)] - reference.x


def stage_metrics(
    reference: ParticleState,
    current: ParticleState,
    trapezoid: Trapezoid,
    x_grid: np.ndarray,
    mean_porosity: float,
    bodies: Bodies | None = None,
) -> dict[str, float | None]:
    """All deformation metrics of ``current`` against ``reference`` (the incipient mound: cumulative); ``bodies``:
    their clumps, each one stone (:func:`orchestrator.coupling.bodies.stones`) and the profile their spheres'.

    ``x_grid`` spacing should be well below the stones' radius (e.g. :meth:`Trapezoid.grid`).

    Lengths in m, areas in m^2 per metre width; dx is positive onshore, dz positive up (orchestrator.post.definitions);
    None where a metric has no value (a region without stones).
    """
    ref, cur = mound_stones(stones(reference, bodies)), mound_stones(stones(current, bodies))
    if ref.count == 0:
        raise ValueError("the reference state has no mound particles (no flag FLAG_MOUND)")
    d = displacements(ref, cur)
    moved = ref.x + d
    dn50 = nominal_diameter(ref.radius)
    z0, z1 = state_profile(reference, trapezoid, x_grid, bodies), state_profile(current, trapezoid, x_grid, bodies)
    eroded, deposited = eroded_deposited(x_grid, z0, z1)
    h0, h1 = crest_height(x_grid, z0, trapezoid), crest_height(x_grid, z1, trapezoid)
    shift = centroid(moved, ref.radius) - centroid(ref.x, ref.radius)
    segments = segment_eroded_areas(x_grid, z0, z1, trapezoid)
    out: dict[str, float] = {
        "crest_height": h1,
        "crest_settlement": h0 - h1,
        "crest_peak": float(np.max(z1) - trapezoid.base),
        "eroded_area": eroded,
        "deposited_area": deposited,
        "dn50": dn50,
        "profile_probe_radius": PROBE_DIAMETER * dn50 / 2,
        "damage_level": damage_level(eroded, dn50),
        "centroid_dx": float(shift[0]),
        "centroid_dz": float(shift[1]),
        "mean_displacement": float(np.mean(np.linalg.norm(d, axis=1))),
        "max_displacement": float(np.max(np.linalg.norm(d, axis=1))),
    }
    for name in REGIONS:
        out[f"damage_level_{name}"] = damage_level(segments[name], dn50)
    for threshold, count in displaced_counts(d, dn50).items():
        out[f"displaced_over_{threshold:g}_dn50"] = count
    region = trapezoid.region(ref.x[:, 0])
    for k, name in enumerate(REGIONS):
        sel = region == k
        out[f"mean_displacement_{name}"] = float(np.mean(np.linalg.norm(d[sel], axis=1))) if sel.any() else None
        out[f"mean_dx_{name}"] = float(np.mean(d[sel, 0])) if sel.any() else None
        out[f"count_{name}"] = int(sel.sum())
    # The paper's observation (section 4.2): the onshore side moved more than the offshore side.
    offshore, onshore = out["mean_displacement_offshore"], out["mean_displacement_onshore"]
    out["onshore_to_offshore"] = onshore / offshore if offshore and onshore is not None else None
    out["mean_porosity"] = float(mean_porosity)
    return out


def write_metrics(rows: Sequence[dict], json_path: Path, csv_path: Path, metadata: Mapping[str, object] | None = None,
                  overwrite: bool = False, series: Mapping[str, Sequence[Mapping[str, float]]] | None = None) -> None:
    """The metrics table (one row per stage/variant) as strict JSON and CSV, every metric defined in
    :data:`orchestrator.post.definitions.METRICS` (KeyError otherwise).

    JSON: ``{"metadata": ..., "units": ..., "meanings": ..., "rows": [...], "damage_series": ...}``, no NaN (missing
    values are null); ``units`` and ``meanings`` of the rows' metrics come from the definitions, ``damage_series``
    is S(N) per variant through the stages (:mod:`orchestrator.post.series`). CSV: the rows, the fields that name
    them first, then the metrics in the definitions' order.
    """
    if not rows:
        raise ValueError("no metrics rows to write")
    for path in (json_path, csv_path):
        if path.exists() and not overwrite:
            raise FileExistsError(f"{path} exists (pass overwrite=True to replace it)")
    rows = strict(list(rows))
    names = [k for k in NAME_FIELDS if any(k in row for row in rows)]
    metrics = ordered(key for row in rows for key in row if key not in names)
    tmp_json, tmp_csv = json_path.with_suffix(".json.tmp"), csv_path.with_suffix(".csv.tmp")
    document = {"metadata": strict(dict(metadata or {})), "units": {k: definition(k).unit for k in metrics},
                "meanings": {k: definition(k).meaning for k in metrics}, "rows": rows,
                "damage_series": strict({k: list(v) for k, v in (series or {}).items()})}
    tmp_json.write_text(json.dumps(document, indent=2, allow_nan=False) + "\n")
    with tmp_csv.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=[*names, *metrics])
        writer.writeheader()
        writer.writerows(rows)
    tmp_json.replace(json_path)
    tmp_csv.replace(csv_path)


# ---------------------------------------------------------------------------------------------
# the stability literature: what a damage level is judged against


def van_der_meer_submerged(crest_ratio: float, ns_star: float | np.ndarray) -> np.ndarray:
    """Damage level S of a submerged breakwater, solved from Van der Meer (1991) / Van der Meer,
    d'Angremond & Gerding (1995):  h'_c / h = (2.1 + 0.1 S) exp(-0.14 N_s*).

    ``crest_ratio`` = h'_c / h, crest height above the bed over the water depth at the structure.
    S = (h'_c/h exp(0.14 N_s*) - 2.1) / 0.1, and 0 where that is negative (no damage).
    """
    return np.maximum((crest_ratio * np.exp(0.14 * np.asarray(ns_star, dtype=float)) - 2.1) / 0.1, 0.0)


def frames_damage(reference: ParticleState, frames: np.ndarray, ids: np.ndarray, trapezoid: Trapezoid,
                  x_grid: np.ndarray, bodies: Bodies | None = None) -> np.ndarray:
    """S (eq. M2) of every frame of a DEM run's ``states.npz`` (``frames`` the positions (nf, N, 3) of the particles
    ``ids``) against the ``reference`` state (of clumps ``bodies``): the damage as it develops through the run, not
    only at its end."""
    rows = match_ids(reference.id, ids)
    damage = []
    for x in frames:
        state = ParticleState(reference.id, x[rows], reference.v, reference.omega, reference.radius, reference.type,
                              reference.flag)
        damage.append(stage_metrics(reference, state, trapezoid, x_grid, math.nan, bodies)["damage_level"])
    return np.array(damage, dtype=float)


def damage_growth(waves: np.ndarray, damage: np.ndarray) -> tuple[float, float]:
    """(a, b) of S = a N^b fitted to the damage ``damage`` after ``waves`` waves, by least squares on log S against
    log N over the points with S > 0. Laboratory mounds grow about as sqrt(N) (b = 0.5, Van der Meer 1988) over
    thousands of waves; a mound whose damage stops growing has b near 0. NaN where fewer than two points are
    damaged."""
    waves, damage = np.asarray(waves, dtype=float), np.asarray(damage, dtype=float)
    keep = damage > 0
    if np.count_nonzero(keep) < 2:
        return math.nan, math.nan
    exponent, log_a = np.polyfit(np.log(waves[keep]), np.log(damage[keep]), 1)
    return float(np.exp(log_a)), float(exponent)