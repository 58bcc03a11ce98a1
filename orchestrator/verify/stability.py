"""The whole chain against the stability literature: how a submerged mound's damage grows through a storm.

stability  ``cases/stability``'s mound built to the crest heights CRESTS (h'_c/h), each under the JONSWAP storms of
           HEIGHTS (H_m0 asked at the inlet, T_p 2 s; chosen where Van der Meer's formula gives S of about 5 and
           20), each storm STORM distinct waves long (one sea realisation per wave run, orchestrator.case.storm),
           on SEEDS mounds per point (stone order and contact classes). The damage S (profile method, eroded
           area / D_n50^2) is measured through each storm from the DEM's frames at COUNTS waves (T_m02), and
           for each point the exponent b of S = a N^b is fitted. It is compared with

               h'_c / h = (2.1 + 0.1 S) exp(-0.14 N_s*)      (Van der Meer 1991; Van der Meer & Daemen 1994)

           at N = FORMULA_WAVES: measured there when the storm reaches it, else from the point's own fitted power
           law (the output says which). The formula is read as in a laboratory: the built crest (mound_report.json)
           and N_s* = H_m0,i / (Delta D_n50) s_op^(-1/3) of the incident H_m0,i measured offshore of the toe
           (reflection separated frequency by frequency) and T_p. Bounds: every point within a factor BOUND of the
           formula, the geometric mean within MEAN_BOUND, b within EXPONENTS at every point with S >= 2.

           Beside it, per segment (offshore slope, crest, onshore slope) the stability number N_s = H_m0,i / (Delta
           D_n50) at which Vidal et al. (1992; CIRIA/CUR/CETMEF Rock Manual 2007, eq. 5.167) put the start of damage
           on each segment, N_s = A + B R_c/D_n50 + C (R_c/D_n50)^2 for -2.01 < R_c/D_n50 < 2.41
           (:data:`VIDAL`), against the segment's measured damage.

clump-stability
           the same matrix of mounds of clumps (SHAPES: the table's quarry-stone shapes, their contacts fitted by
           ``vofdem calibrate``), in one table beside the spheres', judged by the same bounds, and for every point
           the shape that stands closer to the formula. Spheres and clumps each get their own mounds and records.

A point's records follow its first seed's mound: each realisation's wave run is over the mound as that seed left
it when its change last passed the adaptive tolerances (orchestrator.pipeline.storms), and every seed's DEM runs
under the same records. The seeds' mounds are built to the same design and differ from each other by their stone
order (max |dz| of their profiles 0.8-1.0 D_n50 as built); a record of each seed's own mound would triple the wave
runs, which are nine tenths of the verification's cost.

Every product is a resumable step of a run folder in the work folder (``mounds/`` per crest and seed, one folder
per point: ``stage-K/waves``, ``seed-S/stage-K/dem`` and ``seed-S/stage-K/porosity``), so an interrupted
verification continues where it stopped. The points run side by side, their solver steps sharing the cores.
"""

from __future__ import annotations

import csv
import math
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from orchestrator.case.config import Case, load_case, parse_case
from orchestrator.case.limits import CELLS_PER_WAVE_HEIGHT
from orchestrator.case.storm import RunStage, plan, run_stage_case
from orchestrator.coupling.particles import ParticleState
from orchestrator.coupling.porosity import PorosityField
from orchestrator.coupling.bodies import Bodies
from orchestrator.coupling.profile import mound_dn50, profile_grid
from orchestrator.dem.job import Join
from orchestrator.dem.mound import build_mound
from orchestrator.flow.kinematics import Kinematics
from orchestrator.pipeline.steps import CoreBudget, dem_step, porosity_from_particles, wave_step
from orchestrator.pipeline.storms import JOIN_PERIODS, porosity_step, rebuild_rule
from orchestrator.post import charts
from orchestrator.post.postprocessing import (
    damage_growth, frames_damage, sea_coefficients, stability_numbers, stage_metrics, van_der_meer_submerged,
)
from orchestrator.runtime.runfolder import RunFolder, RunLayout
from orchestrator.verify import Figure, verification

CASE = Path(__file__).resolve().parents[2] / "cases" / "stability" / "case.toml"
CRESTS = (0.7, 0.8, 0.95)
"""Design crest heights h'_c / h of the mounds (the formula is read with the built ones)."""
HEIGHTS = {0.7: (0.103, 0.162), 0.8: (0.088, 0.143), 0.95: (0.070, 0.122)}
"""H_m0 asked at the inlet for each crest: about 3 % of it is lost before the toe, and there the formula gives
S of about 5 and 20 at N = FORMULA_WAVES (the design crest and the stones' D_n50 of 2.58 cm)."""
SEEDS = (1, 2, 3)
STORM = 500
"""Waves (T_m02) of each storm."""
COUNTS = (50, 100, 200, 300, 400, 500)
"""Where S(N) is measured and fitted."""
FORMULA_WAVES = 1000
BOUND, MEAN_BOUND = 2.0, 1.5
EXPONENTS = (0.3, 0.7)
"""The range of b in S = a N^b at every point with S >= EXPONENT_FROM (laboratory: about 0.5)."""
EXPONENT_FROM = 2.0
VIDAL = {"offshore": (1.831, -0.2450, 0.0119), "crest": (1.652, 0.0182, 0.1590), "onshore": (2.575, -0.5400, 0.1150)}
"""(A, B, C) of Vidal et al. (1992) per segment (front slope, crest, back slope), start of damage."""
VIDAL_RANGE = (-2.01, 2.41)
"""R_c / D_n50 over which Vidal et al. fitted their curves."""
STARTED = 1.0
"""A segment's S from which its damage counts as started."""
PICTURES = Path(__file__).resolve().parents[2] / "docs" / "images"
SHAPES: dict[str, dict[str, dict[str, object]]] = {
    "sphere": {},
    "clump": {"mound": {"shape": "clump"}, "contact": {"rolling_friction": 0.4531, "friction_angle": 42.078}},
}
"""What each stone shape changes in the case. The clumps' contacts are the best trial of ``vofdem calibrate`` on
cases/stability with ``mound.shape = "clump"``, fitted to quarry stone's 40 deg angle of repose and the centre of
Izbash's band at once (``--threshold 1.016``), the clumps with a stone's drag coefficient (docs/method/shapes.md)."""


@dataclass(frozen=True)
class Point:
    crest: float
    height: float
    shape: str = "sphere"

    @property
    def name(self) -> str:
        return f"{shape_prefix(self.shape)}c{self.crest:g}-H{self.height:g}"


def shape_prefix(shape: str) -> str:
    """How the run folders of a shape's points and mounds begin (none for spheres)."""
    return "" if shape == "sphere" else f"{shape}-"


def points(shape: str) -> tuple[Point, ...]:
    return tuple(Point(c, h, shape) for c in CRESTS for h in HEIGHTS[c])


POINTS = points("sphere")


def mound_case(base: Case, crest: float, seed: int, shape: str = "sphere") -> dict:
    """The base case with its mound of ``shape`` (SHAPES) built to ``crest`` (h'_c / h; as many stones per area as
    the base mound) and the stone order and contact classes of ``seed``, as case data."""
    assert base.mound is not None
    data = base.model_dump(mode="json")
    for section, changes in SHAPES[shape].items():
        data[section].update(changes)
    mound = data["mound"]
    height = crest * base.flume.depth - base.mound.bed_top
    scale = (mound["crest_width"] + 0.5 * height * (mound["offshore_slope"] + mound["onshore_slope"])) * height \
        / base.mound.trapezoid.area
    mound["height"] = height
    mound["gradation"] = [{**g, "count": round(g["count"] * scale)} for g in mound["gradation"]]
    data["monte_carlo"]["seed"] = seed
    return data


def point_case(base: Case, point: Point, seed: int) -> Case:
    """The case of a point and seed: its mound, the storm of STORM waves of H_m0 ``point.height`` (cells no
    coarser than H_m0 / CELLS_PER_WAVE_HEIGHT), its records rebuilt by the adaptive tolerances."""
    data = mound_case(base, point.crest, seed, point.shape)
    data["waves"]["height"] = point.height
    data["flume"]["dz"] = min(base.flume.dz, point.height / CELLS_PER_WAVE_HEIGHT)
    stages = {k: v for k, v in data["stages"].items() if k not in ("duration", "wave_duration")}
    data["stages"] = {**stages, "count": 1, "number_of_waves": STORM, "rebuild": "adaptive"}
    return parse_case(data, f"{CASE} of {point.shape}s at h'c/h = {point.crest}, H_m0 = {point.height} m, "
                            f"seed {seed}")


def build_mounds(workdir: Path, base: Case, budget: CoreBudget, shapes: tuple[str, ...]) -> RunFolder:
    """The incipient mound of every shape, crest and seed (``mounds/[<shape>-]c<crest>-seed<seed>``), one after
    another."""
    mounds = RunFolder(workdir / "mounds", base)
    for shape in shapes:
        for crest in CRESTS:
            for seed in SEEDS:
                case = parse_case(mound_case(base, crest, seed, shape))
                mounds.step(mound_name(crest, seed, shape), budget.step(1, lambda folder, case=case: {
                    "particles": str(build_mound(case, folder, show_progress=False)[0].relative_to(folder))}))
    return mounds


def mound_name(crest: float, seed: int, shape: str) -> str:
    return f"{shape_prefix(shape)}c{crest:g}-seed{seed}"


def incipient(mounds: RunFolder, point: Point, seed: int) -> Path:
    return mounds.layout.recorded_file(mound_name(point.crest, seed, point.shape), "particles")


def run_point(workdir: Path, mounds: RunFolder, base: Case, point: Point, budget: CoreBudget) -> RunFolder:
    """The point's storm on every seed's mound (see the module docstring), resumable in ``workdir/<point>``."""
    cases = {seed: point_case(base, point, seed) for seed in SEEDS}
    first = cases[SEEDS[0]]
    run = RunFolder(workdir / point.name, first)
    stages = plan(first)
    start = {seed: incipient(mounds, point, seed) for seed in SEEDS}
    for seed in SEEDS:
        run.step(f"seed-{seed}/mound-porosity",
                 lambda folder, seed=seed: porosity_from_particles(cases[seed], start[seed], folder, kappa=None))
    kappa = {seed: run.record(f"seed-{seed}/mound-porosity")["kappa"] for seed in SEEDS}
    reference, reference_state = run.path(f"seed-{SEEDS[0]}/mound-porosity") / RunLayout.POROSITY, start[SEEDS[0]]
    particles, previous = dict(start), None
    for stage in stages:
        seen = run_stage_case(first, stage)
        porosity = _porosity(reference)
        waves = run.step(f"stage-{stage.number}/waves", budget.step(1, lambda folder, seen=seen, porosity=porosity: {
            **wave_step(seen, porosity, folder, 1, show_progress=False), "phase_seed": stage.phase_seed}))
        join = None
        if previous is not None:
            ended = int(run.record(f"seed-{SEEDS[0]}/stage-{previous.number}/dem")["steps"]) * first.dem_timestep
            join = Join(run.path(f"stage-{previous.number}/waves") / RunLayout.KINEMATICS, ended,
                        JOIN_PERIODS * seen.waves.mean_period)
        # The seeds' DEMs under the same record are independent: side by side, each on one core of the budget.
        with ThreadPoolExecutor(max_workers=len(SEEDS)) as pool:
            for future in [pool.submit(_seed_stage, run, cases[seed], seed, stage, waves, particles[seed], join,
                                       budget) for seed in SEEDS]:
                future.result()
        for seed in SEEDS:
            particles[seed] = run.path(f"seed-{seed}/stage-{stage.number}/dem") / RunLayout.PARTICLES
            if seed == SEEDS[0]:
                rebuilds = rebuild_rule(first, stage)
            else:
                rebuilds = _never
            before = reference if seed == SEEDS[0] else run.path(f"seed-{seed}/mound-porosity") / RunLayout.POROSITY
            state = reference_state if seed == SEEDS[0] else start[seed]
            run.step(f"seed-{seed}/stage-{stage.number}/porosity",
                     lambda folder, seed=seed, before=before, state=state, rebuilds=rebuilds: porosity_step(
                         cases[seed], particles[seed], folder, kappa[seed], before, state, rebuilds))
        if run.record(f"seed-{SEEDS[0]}/stage-{stage.number}/porosity")["rebuild"]:
            reference = run.path(f"seed-{SEEDS[0]}/stage-{stage.number}/porosity") / RunLayout.POROSITY
            reference_state = particles[SEEDS[0]]
        previous = stage
    return run


def _never(change: dict[str, float]) -> bool:
    return False


def _porosity(path: Path) -> np.ndarray:
    return PorosityField.load(path).porosity


def _seed_stage(run: RunFolder, case: Case, seed: int, stage: RunStage, waves: Path, start: Path, join: Join | None,
                budget: CoreBudget) -> None:
    seen = run_stage_case(case, stage)
    run.step(f"seed-{seed}/stage-{stage.number}/dem", budget.step(1, lambda folder: dem_step(
        seen, waves / RunLayout.KINEMATICS, start, stage.number - 1, folder, show_progress=False,
        duration=stage.duration, join=join)), resumable=True)


def damage_series(run: RunFolder, case: Case, seed: int, reference: ParticleState,
                  bodies: Bodies | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(N, S): the damage of a seed's mound (of clumps ``bodies``) at every DEM frame of its storm, N in waves of
    T_m02."""
    assert case.mound is not None
    trapezoid, x_grid = case.mound.trapezoid, profile_grid(case.mound)
    waves, damage, elapsed = [], [], 0.0
    for stage in plan(case):
        with np.load(run.path(f"seed-{seed}/stage-{stage.number}/dem") / RunLayout.FRAMES) as frames:
            t, x, ids = frames["t"], frames["x"], frames["id"]
        # a realisation's first frame is the previous one's last
        first = 1 if stage.number > 1 else 0
        waves.append((elapsed + t[first:] - t[0]) / case.waves.mean_period)
        damage.append(frames_damage(reference, x[first:], ids, trapezoid, x_grid, bodies))
        elapsed += t[-1] - t[0]
    return np.concatenate(waves), np.concatenate(damage)


def at_counts(waves: np.ndarray, damage: np.ndarray, counts: tuple[int, ...]) -> np.ndarray:
    """S at each count, from the frame nearest it."""
    return np.array([damage[int(np.argmin(np.abs(waves - n)))] for n in counts])


def incident_height(case: Case, kinematics: Path) -> float:
    """H_m0,i at the structure: the incident height of the gauges offshore of the toe over the record (eq. M5 of
    orchestrator.post.postprocessing)."""
    assert case.mound is not None
    kin = Kinematics.load(kinematics)
    found = sea_coefficients(kin.surface_times, kin.eta_x, kin.eta, case.waves, case.flume.depth,
                             case.mound.trapezoid, since=case.full_waves_time,
                             end=case.flume.length - case.flume.sponge_length)["incident_height"]
    if found is None:
        raise ValueError(f"{kinematics}: too few gauges offshore of the toe or too short a record for H_i")
    return float(found)


def vidal_numbers(relative_crest: float) -> dict[str, float] | None:
    """Vidal et al.'s N_s of the start of damage per segment at R_c / D_n50, or None outside the range they fitted."""
    if not VIDAL_RANGE[0] < relative_crest < VIDAL_RANGE[1]:
        return None
    return {segment: a + b * relative_crest + c * relative_crest**2 for segment, (a, b, c) in VIDAL.items()}


def point_result(workdir: Path, mounds: RunFolder, base: Case, point: Point, run: RunFolder) -> dict[str, object]:
    """The point's figures: the built crest, H_m0,i and N_s*, S(N) per seed at COUNTS, the fitted power law, S at
    FORMULA_WAVES against the formula, and the damage per segment against Vidal et al."""
    import json

    cases = {seed: point_case(base, point, seed) for seed in SEEDS}
    first = cases[SEEDS[0]]
    assert first.mound is not None
    stages = plan(first)
    heights = [incident_height(run_stage_case(first, s), run.path(f"stage-{s.number}/waves") / RunLayout.KINEMATICS)
               for s in stages]
    h_i = float(np.mean(heights))
    reports = [json.loads((mounds.path(mound_name(point.crest, seed, point.shape)) / "mound_report.json").read_text())
               for seed in SEEDS]
    crest = float(np.mean([(first.mound.bed_top + r["crest_height"]) / first.flume.depth for r in reports]))
    built = incipient(mounds, point, SEEDS[0])
    dn50 = mound_dn50(ParticleState.load(built), Bodies.beside(built))
    loading = stability_numbers(h_i, first.waves.period, first.mound.density, first.fluid.density, dn50)
    counts, series, segments = [], {}, []
    for seed in SEEDS:
        reference = ParticleState.load(incipient(mounds, point, seed))
        bodies = Bodies.beside(incipient(mounds, point, seed))
        waves, damage = damage_series(run, cases[seed], seed, reference, bodies)
        series[seed] = (waves, damage)
        counts.append(at_counts(waves, damage, COUNTS))
        final = ParticleState.load(run.path(f"seed-{seed}/stage-{stages[-1].number}/dem") / RunLayout.PARTICLES)
        metrics = stage_metrics(reference, final, cases[seed].mound.trapezoid, profile_grid(cases[seed].mound),
                                float("nan"), bodies)
        segments.append({s: metrics[f"damage_level_{s}"] or 0.0 for s in VIDAL})
    mean = np.mean(counts, axis=0)
    coefficient, exponent = damage_growth(np.array(COUNTS, dtype=float), mean)
    reached = max(COUNTS) >= FORMULA_WAVES
    at_formula = (float(mean[COUNTS.index(FORMULA_WAVES)]) if reached
                  else coefficient * FORMULA_WAVES**exponent)
    formula = float(van_der_meer_submerged(crest, loading["stability_number_spectral"]))
    relative_crest = (crest * first.flume.depth - first.flume.depth) / dn50
    return {"point": point.name, "shape": point.shape, "crest_design": point.crest, "crest": crest, "height": point.height,
            "incident_height": h_i, "ns": loading["stability_number"], "ns_star": loading["stability_number_spectral"],
            "counts": mean.tolist(), "seeds": [c.tolist() for c in counts], "coefficient": coefficient,
            "exponent": exponent, "S": at_formula, "S_from": "measured" if reached else "fitted N^b",
            "S_formula": formula, "ratio": at_formula / formula if formula > 0 else math.nan,
            "segments": {s: float(np.mean([g[s] for g in segments])) for s in VIDAL},
            "relative_crest": relative_crest, "vidal": vidal_numbers(relative_crest), "series": series,
            "rebuilds": sum(bool(run.record(f"seed-{SEEDS[0]}/stage-{s.number}/porosity")["rebuild"])
                            for s in stages)}


def judged(results: list[dict[str, object]]) -> tuple[float, list[str], bool]:
    """The geometric-mean ratio, what misses its bound, and whether all holds."""
    ratios = np.array([r["ratio"] for r in results], dtype=float)
    if not np.all(np.isfinite(ratios)) or np.any(ratios <= 0):
        return math.nan, ["a point where the formula or the model gives no damage"], False
    mean = float(np.exp(np.mean(np.log(ratios))))
    misses = [f"{r['point']}: S {r['S']:.3g} against {r['S_formula']:.3g} (x {r['ratio']:.2f}, bound x/÷ {BOUND:g})"
              for r in results if not 1 / BOUND <= r["ratio"] <= BOUND]
    misses += [f"{r['point']}: b = {r['exponent']:.2f} outside {EXPONENTS[0]:g}-{EXPONENTS[1]:g}" for r in results
               if r["S"] >= EXPONENT_FROM and not EXPONENTS[0] <= r["exponent"] <= EXPONENTS[1]]
    if not 1 / MEAN_BOUND <= mean <= MEAN_BOUND:
        misses.append(f"geometric mean x {mean:.3g} outside x/÷ {MEAN_BOUND:g}")
    return mean, misses, not misses


def table_lines(results: list[dict[str, object]]) -> list[str]:
    lines = [f" point               h'c/h  H_m0,i   N_s*   S at {', '.join(map(str, COUNTS))} waves (mean of "
             f"{len(SEEDS)} seeds)   b     S({FORMULA_WAVES})         formula  ratio  rebuilds"]
    for r in results:
        lines.append(f" {r['point']:<18}  {r['crest']:.3f}  {r['incident_height']:.4f}  {r['ns_star']:5.2f}   "
                     + " ".join(f"{s:5.2f}" for s in r["counts"])
                     + f"   {r['exponent']:4.2f}  {r['S']:6.2f} ({r['S_from']})  {r['S_formula']:6.2f}  "
                       f"{r['ratio']:5.2f}  {r['rebuilds']}")
    lines.append(f" Vidal et al. (1992), start of damage per segment (N_s = H_m0,i / (Delta D_n50) above the segment's "
                 f"curve: damaged; measured: S of the segment >= {STARTED:g} after {STORM} waves):")
    for r in results:
        if r["vidal"] is None:
            lines.append(f"  {r['point']:<18} R_c/D_n50 = {r['relative_crest']:.2f}: outside the curves' range "
                         f"{VIDAL_RANGE[0]:g} .. {VIDAL_RANGE[1]:g}")
            continue
        parts = []
        for segment, threshold in r["vidal"].items():
            expected, found = r["ns"] > threshold, r["segments"][segment] >= STARTED
            parts.append(f"{segment} N_s {r['ns']:.2f} vs {threshold:.2f}: {'damaged' if expected else 'intact'}, "
                         f"S {r['segments'][segment]:.2f} ({'agrees' if expected == found else 'differs'})")
        lines.append(f"  {r['point']:<18} R_c/D_n50 = {r['relative_crest']:.2f}: " + "; ".join(parts))
    return lines


def panels(results: list[dict[str, object]]) -> list[charts.StabilityPanel]:
    """One chart panel per crest height: its points at N = FORMULA_WAVES and the formula at its built crest."""
    out = []
    for crest in CRESTS:
        rows = [r for r in results if r["crest_design"] == crest]
        if not rows:
            continue
        built = float(np.mean([r["crest"] for r in rows]))
        ns = np.array([r["ns_star"] for r in rows])
        # the seeds' scatter of S at FORMULA_WAVES, from their scatter at the last count (the same power law)
        scatter = np.array([r["S"] * np.std([s[-1] for s in r["seeds"]], ddof=1) / max(r["counts"][-1], 1e-12)
                            for r in rows])
        x = np.linspace(0.85 * ns.min(), 1.1 * ns.max(), 200)
        out.append(charts.StabilityPanel(f"h'c/h = {built:.3f} (designed {crest:g})", ns,
                                         np.array([r["S"] for r in rows]), scatter,
                                         (x, van_der_meer_submerged(built, x))))
    return out


def run_matrix(workdir: Path, base: Case, shapes: tuple[str, ...]) -> list[dict[str, object]]:
    """Every point of every shape in ``shapes``, resumable in ``workdir``; their figures (:func:`point_result`)."""
    budget = CoreBudget(base.resources.core_budget)
    mounds = build_mounds(workdir, base, budget, shapes)
    everything = [p for shape in shapes for p in points(shape)]
    errors: list[BaseException] = []
    lock = threading.Lock()

    def one(point: Point) -> RunFolder | None:
        try:
            return run_point(workdir, mounds, base, point, budget)
        except BaseException as exc:  # noqa: BLE001 - every point is finished before the first failure is raised
            with lock:
                errors.append(exc)
            return None

    # The points side by side: each waits for its cores in the budget, so the machine is never oversubscribed.
    with ThreadPoolExecutor(max_workers=len(everything)) as pool:
        runs = list(pool.map(one, everything))
    if errors:
        raise errors[0]
    results = [point_result(workdir, mounds, base, p, r) for p, r in zip(everything, runs)]
    with (workdir / "stability.csv").open("w", newline="") as handle:
        keys = [k for k in results[0] if k not in ("series", "seeds", "vidal", "segments", "counts")]
        writer = csv.DictWriter(handle, fieldnames=keys, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(results)
    return results


def closer(results: list[dict[str, object]]) -> tuple[list[str], str | None]:
    """Per point, the shape whose S at FORMULA_WAVES stands closer to the formula (the smaller |ln ratio|), and the
    shape that is closer at every point, if one is."""
    lines, winners = [], set()
    for crest in CRESTS:
        for height in HEIGHTS[crest]:
            rows = {r["shape"]: r for r in results if r["crest_design"] == crest and r["height"] == height}
            best = min(rows, key=lambda shape: abs(math.log(rows[shape]["ratio"])) if rows[shape]["ratio"] > 0
                       else math.inf)
            winners.add(best)
            lines.append(f" c{crest:g}-H{height:g}: " + ", ".join(f"{shape} x {r['ratio']:.2f}"
                                                                  for shape, r in rows.items()) + f" -> {best}")
    return lines, winners.pop() if len(winners) == 1 else None


def matrix_figure(name: str, workdir: Path, base: Case, results: list[dict[str, object]], shape: str,
                  comparison: list[str]) -> Figure:
    """The figure of ``shape``'s points (the table shows all of ``results``), its pictures in docs/images."""
    judged_rows = [r for r in results if r["shape"] == shape]
    mean, misses, passed = judged(judged_rows)
    prefix = shape_prefix(shape)
    pictures = [charts.stability_chart(PICTURES / f"{prefix}stability.png", panels(judged_rows), BOUND, FORMULA_WAVES),
                charts.damage_growth_chart(PICTURES / f"{prefix}stability-growth.png", {
                    r["point"]: (np.array(COUNTS, dtype=float), np.array(r["counts"]), [np.array(c) for c in r["seeds"]])
                    for r in judged_rows})]
    shapes = sorted({str(r["shape"]) for r in results})
    lines = [f"{len(POINTS)} points ({len(CRESTS)} crest heights x {len(POINTS) // len(CRESTS)} storms) of "
             f"{' and '.join(s + 's' for s in shapes)}, {len(SEEDS)} seeds each, storms of {STORM} distinct waves "
             f"(JONSWAP T_p {base.waves.period:g} s, one {base.waves.record_period:g} s sea per wave run); S compared "
             f"at N = {FORMULA_WAVES}; judged: {shape}s",
             *table_lines(results), *comparison, *(f"misses: {m}" for m in misses),
             f"pictures: {', '.join(str(p) for p in pictures)}; table: {workdir / 'stability.csv'}"]
    return Figure(name, mean, "x", f"every point within x/÷ {BOUND:g}, the mean within x/÷ {MEAN_BOUND:g}, "
                  f"b in {EXPONENTS[0]:g}-{EXPONENTS[1]:g} where S >= {EXPONENT_FROM:g}", passed, "\n".join(lines),
                  picture=pictures[0])


@verification("stability")
def stability(workdir: Path) -> Figure:
    base = load_case(CASE)
    return matrix_figure("stability", workdir, base, run_matrix(workdir, base, ("sphere",)), "sphere", [])


@verification("clump-stability")
def clump_stability(workdir: Path) -> Figure:
    """The matrix for clumps beside spheres (a work folder of ``stability`` lends its spheres' runs), judged on the
    clumps, and which shape stands closer to the formula at every point."""
    base = load_case(CASE)
    results = run_matrix(workdir, base, tuple(SHAPES))
    lines, best = closer(results)
    verdict = f" closer to the formula at every point: {best}s" if best else " neither shape is closer at every point"
    return matrix_figure("clump-stability", workdir, base, results, "clump",
                         [f" the shapes against the formula at N = {FORMULA_WAVES}:", *lines, verdict])
