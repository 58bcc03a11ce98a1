"""A run folder's report: its metrics (metrics.json, metrics.csv), pictures and one self-contained HTML page.

The page (:mod:`orchestrator.post.page`) leads with the answer: per variant and stage the damage beside Van der
Meer's for the measured waves, the stones moved and the crest's settlement, and the waves that did it; then the
profiles and the damage through each stage from the DEM's frames (:mod:`orchestrator.post.series`); last, every
metric with its unit and meaning (:mod:`orchestrator.post.definitions`).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from orchestrator.case.config import Case, load_case
from orchestrator.case.geometry import REGIONS
from orchestrator.case.sections import Waves
from orchestrator.case.storm import RunStage, plan
from orchestrator.coupling.particles import ParticleState
from orchestrator.coupling.porosity import PorosityField
from orchestrator.coupling.bodies import Bodies
from orchestrator.coupling.profile import mound_dn50, profile_grid, state_profile
from orchestrator.flow.kinematics import Kinematics
from orchestrator.post import charts, pictures
from orchestrator.post.page import (
    case_table, comparison_table, facts_table, figures, headline_table, metric_table, write_page,
)
from orchestrator.post.postprocessing import (
    sea_coefficients, stability_numbers, stage_metrics, van_der_meer_submerged, write_metrics,
)
from orchestrator.post.series import stage_series
from orchestrator.runtime.environment import command_output
from orchestrator.runtime.runfolder import RunLayout

# ---------------------------------------------------------------------------------------------
# a run folder's report


PICTURE_KINDS = ("profiles", "damage", "sections", "incipient", "porosity", "gauges", "envelope")
"""The pictures of a run, in the order the report shows them: the profile and the damage first."""
INCREMENTS = ("damage_level", *(f"damage_level_{r}" for r in REGIONS), "displaced_over_0.5_dn50",
              "displaced_over_1_dn50", "crest_settlement", "eroded_area", "mean_displacement")
"""Metrics also given per stage (``NAME_increment``: this stage's final state against the previous stage's)."""
DESIGN_KEYS = ("crest_height", "target_height", "crest_error", "offshore_slope", "target_offshore_slope",
               "offshore_slope_error", "onshore_slope", "target_onshore_slope", "onshore_slope_error", "dn50",
               "within_design", "placed_crest_height", "placed_offshore_slope", "placed_onshore_slope",
               "attempts")


@dataclass(frozen=True)
class RunResults:
    """The outputs of a run folder of :mod:`orchestrator.pipeline.stages`, found through its :class:`RunLayout`."""

    root: Path

    @cached_property
    def layout(self) -> RunLayout:
        return RunLayout(self.root)

    @cached_property
    def case(self) -> Case:
        return load_case(self.root / RunLayout.CASE)

    @property
    def variants(self) -> list[str]:
        return self.layout.variants()

    @cached_property
    def run_stages(self) -> tuple[RunStage, ...] | None:
        """The case's planned run stages (a storm's realisations among them), or None for the adaptive stages of a
        regular wave, as many as the run made."""
        return None if self.case.stages_decided_as_run_goes else plan(self.case)

    def stages(self, variant: str) -> list[int]:
        return self.layout.stages(variant, None if self.run_stages is None else len(self.run_stages))

    def waves_of(self, stage: int) -> Waves:
        """The waves of run stage ``stage`` (1-based): its case stage's."""
        return self.case.stage_waves(0 if self.run_stages is None else self.run_stages[stage - 1].case_stage)

    def incipient(self, variant: str) -> ParticleState:
        return ParticleState.load(self.layout.incipient(variant))

    def bodies(self, variant: str) -> Bodies | None:
        """The clumps of the variant's mound, which hold for every later state of its particles (None: spheres)."""
        return Bodies.beside(self.layout.incipient(variant))

    def mound_report(self, variant: str) -> dict:
        return json.loads((self.root / variant / "mound" / "mound_report.json").read_text())

    def final(self, variant: str, stage: int) -> ParticleState:
        return ParticleState.load(self.layout.final_state(variant, stage))

    def kinematics(self, variant: str, stage: int) -> Kinematics:
        return Kinematics.load(self.layout.kinematics(variant, stage))

    def gauges(self, variant: str, stage: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t, eta_x, eta) of a stage's wave run, without loading its whole velocity field."""
        with np.load(self.root / variant / f"stage-{stage}" / "waves" / "kinematics.npz") as data:
            return data["eta_t"] if "eta_t" in data.files else data["t"], data["eta_x"], data["eta"]

    def wave_theory(self, variant: str, stage: int) -> str:
        record = json.loads((self.root / variant / f"stage-{stage}" / "waves" / "step.json").read_text())
        return str(record.get("theory", self.case.waves.selected_theory(self.case.flume.depth)))

    def porosity(self, variant: str, stage: int) -> PorosityField:
        """Stage 0: the incipient mound's porosity."""
        return PorosityField.load(self.layout.porosity(variant, stage))

    @cached_property
    def dn50(self) -> float:
        return mound_dn50(self.incipient(self.variants[0]), self.bodies(self.variants[0]))

    def crest_ratio(self, variant: str) -> float:
        """h'_c / h of the built mound: its measured crest (mound_report.json) above the flume floor, over the
        still-water depth (as Van der Meer's formula reads it)."""
        assert self.case.mound is not None
        return (self.case.mound.bed_top + self.mound_report(variant)["crest_height"]) / self.case.flume.depth


def stage_waves(results: RunResults, variant: str, stage: int) -> dict[str, object]:
    """The wave run of a stage: theory, incident height, K_r, K_t (eq. M4/M5 of orchestrator.post.postprocessing)."""
    case, waves = results.case, results.waves_of(stage)
    t, eta_x, eta = results.gauges(variant, stage)
    coefficients = sea_coefficients(t, eta_x, eta, waves, case.flume.depth, case.mound.trapezoid,
                                    since=waves.ramp_time + waves.period,
                                    end=case.flume.length - case.flume.sponge_length)
    return {"wave_theory": results.wave_theory(variant, stage), **coefficients}


def van_der_meer(results: RunResults, variant: str, stage: int, incident: float | None) -> dict[str, float | None]:
    """N_s* of a stage's measured incident wave (eq. M3 with H_i, or H_m0,i and T_p) and Van der Meer's S for it at
    the built crest (None where the height is unknown or the formula gives no damage)."""
    case = results.case
    if incident is None:
        return {"incident_stability_number": None, "damage_level_van_der_meer": None}
    assert case.mound is not None
    ns_star = stability_numbers(incident, case.stage_waves(stage - 1).period, case.mound.density, case.fluid.density,
                                results.dn50)["stability_number_spectral"]
    damage = float(van_der_meer_submerged(results.crest_ratio(variant), ns_star))
    return {"incident_stability_number": ns_star, "damage_level_van_der_meer": damage if damage > 0 else None}


def run_metrics(results: RunResults) -> list[dict[str, object]]:
    """One row per variant and stage (stage 0: the incipient mound), cumulative from the incipient mound,
    with per-stage increments (INCREMENTS), the number of waves and the stage's wave coefficients."""
    case = results.case
    trapezoid, x_grid = case.mound.trapezoid, profile_grid(case.mound)
    rows: list[dict[str, object]] = []
    for variant in results.variants:
        reference, bodies = results.incipient(variant), results.bodies(variant)
        previous, waves_total = reference, 0.0
        for stage in (0, *results.stages(variant)):
            state = reference if stage == 0 else results.final(variant, stage)
            mean_porosity = results.porosity(variant, stage).mean_porosity
            metrics = stage_metrics(reference, state, trapezoid, x_grid, mean_porosity, bodies)
            row: dict[str, object] = {"variant": variant, "stage": f"stage {stage}", **metrics,
                                      "crest_settlement_dn50": metrics["crest_settlement"] / metrics["dn50"]}
            if stage == 0:
                row.update(dem_time=0.0, waves=0.0, waves_cumulative=0.0, wave_theory=None, incident_height=None,
                           reflection=None, transmission=None, incident_stability_number=None,
                           damage_level_van_der_meer=None)
                row.update({f"{k}_increment": None for k in INCREMENTS})
            else:
                step = stage_metrics(previous, state, trapezoid, x_grid, mean_porosity, bodies)
                waves = state.t / results.waves_of(stage).mean_period
                waves_total += waves
                measured = stage_waves(results, variant, stage)
                row.update(dem_time=state.t, waves=waves, waves_cumulative=waves_total, **measured,
                           **van_der_meer(results, variant, stage, measured["incident_height"]))
                row.update({f"{k}_increment": step[k] for k in INCREMENTS})
            rows.append(row)
            previous = state
    return rows


def damage_series(results: RunResults, rows: Sequence[Mapping[str, object]]) -> dict[str, list[dict[str, float]]]:
    """S(N) of each variant through its stages, from the DEM's output frames (orchestrator.post.series); waves
    counted from the incipient mound as the ``rows`` (:func:`run_metrics`) count them."""
    case = results.case
    assert case.mound is not None
    trapezoid, x_grid = case.mound.trapezoid, profile_grid(case.mound)
    series: dict[str, list[dict[str, float]]] = {}
    for variant in results.variants:
        reference, points = results.incipient(variant), []
        ends = {int(str(r["stage"]).removeprefix("stage ")): float(r["waves_cumulative"])  # type: ignore[arg-type]
                for r in rows if r["variant"] == variant}
        for stage in results.stages(variant):
            points += stage_series(reference, results.layout.frames(variant, stage), results.final(variant, stage),
                                   trapezoid, x_grid, stage, ends[stage - 1], case.stage_waves(stage - 1).mean_period,
                                   results.bodies(variant))
        series[variant] = points
    return series


def rebuild_notes(results: RunResults) -> str:
    """Adaptive staging: where each stage's DEM ended and why (the criterion that started the next wave
    run, its value against its tolerance; or the storm's end)."""
    case, notes = results.case, []
    for variant in results.variants:
        waves = 0.0
        for stage in results.stages(variant):
            record = results.layout.record(results.layout.stage(variant, stage, "dem"))
            waves += record["steps"] * case.dem_timestep / case.waves.mean_period
            rebuild = record.get("rebuild")
            why = ("end of the storm" if rebuild is None else
                   f"{rebuild['criterion']} changed by {rebuild['value']:.3g} > {rebuild['tolerance']:.3g}"
                   + (" D_n50" if rebuild["criterion"] == "profile" else "") + ": new wave run")
            notes.append(f"{variant} stage {stage} to wave {waves:.4g} ({why})")
    return "; ".join(notes)


def software_identity() -> dict[str, str]:
    """The vofdem version and the git commit of the code writing the report ("unknown" outside a checkout)."""
    from importlib import metadata

    try:
        version = metadata.version("vofdem")
    except metadata.PackageNotFoundError:
        version = "unknown"
    root = Path(__file__).resolve().parents[2]
    commit = command_output(["git", "-C", str(root), "rev-parse", "HEAD"]).strip()
    if not (len(commit) == 40 and all(c in "0123456789abcdef" for c in commit)):
        return {"vofdem_version": version, "git_commit": "unknown"}
    dirty = command_output(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"]).strip()
    return {"vofdem_version": version, "git_commit": commit + ("-dirty" if dirty else "")}


def run_metadata(results: RunResults) -> dict[str, object]:
    """What the rows share: software, the waves (H and T; a spectrum's H_m0, T_p, T_m02 and record) and their
    loading of the stones (eq. M3/M5), the built mounds."""
    case = results.case
    root = results.root
    versions = json.loads((root / "versions.json").read_text()) if (root / "versions.json").is_file() else {}
    loading = stability_numbers(case.waves.height, case.waves.period, case.mound.density, case.fluid.density,
                                results.dn50)
    return {
        "case": case.name, "run_folder": str(root), **software_identity(),
        "openfoam": versions.get("openfoam", "unknown"), "liggghts": versions.get("liggghts", "unknown"),
        "wave_height": case.waves.height, "wave_period": case.waves.period, "depth": case.flume.depth,
        "wave_theory": case.waves.selected_theory(case.flume.depth), "wave_spectrum": case.waves.spectrum,
        "mean_period": case.waves.mean_period, "record_period": case.waves.record_period, "dn50": results.dn50,
        **loading, "seed": case.monte_carlo.seed,
        "design": {v: {k: results.mound_report(v).get(k) for k in DESIGN_KEYS} for v in results.variants},
        "units": {"wave_height": "m", "wave_period": "s", "mean_period": "s", "record_period": "s", "depth": "m",
                  "dn50": "m", "stability_number": "-",
                  "stability_number_spectral": "-", "steepness_op": "-", "incident_height": "m",
                  "reflection": "-", "transmission": "-"},
    }  # fmt: skip


def run_pictures(results: RunResults, out: Path, kinds: Sequence[str] = PICTURE_KINDS,
                 rows: Sequence[Mapping[str, object]] | None = None,
                 series: Mapping[str, Sequence[Mapping[str, float]]] | None = None) -> list[tuple[str, Path]]:
    """Render the pictures of a run into ``out``; returns (caption, path) in display order.

    ``rows`` and ``series``: the run's :func:`run_metrics` and :func:`damage_series` when the caller has them (the
    damage chart and the gauges' coefficients come from them; computed here otherwise).
    """
    unknown = set(kinds) - set(PICTURE_KINDS)
    if unknown:
        raise ValueError(f"unknown picture kind(s) {sorted(unknown)}; allowed: {', '.join(PICTURE_KINDS)}")
    case, variants = results.case, results.variants
    if not variants:
        raise FileNotFoundError(f"{results.root}: no completed mound in this run folder")
    if rows is None and ({"damage", "gauges"} & set(kinds)):
        rows = run_metrics(results)
    first = variants[0]
    trapezoid, dn50 = case.mound.trapezoid, results.dn50
    x_grid = profile_grid(case.mound)
    shown: list[tuple[str, Path]] = []
    stage_list = results.stages(first)
    if "profiles" in kinds:
        profiles = {"initial": state_profile(results.incipient(first), trapezoid, x_grid, results.bodies(first))}
        for v in variants:
            for stage in results.stages(v):
                profiles[f"stage {stage} {v}"] = state_profile(results.final(v, stage), trapezoid, x_grid,
                                                               results.bodies(v))
        shown.append(("Mound profile, design and initial and after each stage (Fig. 4 and 6), and its change "
                      "dz(x) in D_n50", charts.profile_chart(out / "profiles.png", x_grid, profiles, trapezoid,
                                                             dn50=dn50)))
    if "damage" in kinds and rows is not None and stage_list:
        ends = {v: [r for r in rows if r["variant"] == v] for v in variants}
        shown.append(("Damage through the stages from the DEM's frames: S (whole profile, and thinner per segment) "
                      "against the number of waves, the stages' ends as dots, and Van der Meer's S for each stage's "
                      "measured N_s* dotted over its waves",
                      charts.damage_chart(out / "damage.png", series or damage_series(results, rows), ends)))
    if "sections" in kinds:
        for stage in stage_list:
            panels = []
            for v in variants:
                if stage in results.stages(v):
                    kin = results.kinematics(v, stage)
                    incipient = results.incipient(v)
                    panels.append(pictures.SectionPanel(f"{v} coefficients, end of stage {stage}",
                                                        incipient, results.final(v, stage),
                                                        pictures.Surface.at(kin, float(kin.t[-1])),
                                                        (x_grid, state_profile(incipient, trapezoid, x_grid,
                                                                               results.bodies(v)))))
            shown.append((f"Deformed section after stage {stage}, coloured by displacement in D_n50 on a log scale, "
                           f"incipient outline dashed (Fig. {3 if stage == 1 else 5})",
                          pictures.deformed_sections(out / f"sections-stage-{stage}.png", panels, dn50=dn50)))
    if "incipient" in kinds and stage_list:
        kin = results.kinematics(first, 1)
        shown.append(("Incipient mound with the water velocity and the wave profile (Fig. 2)",
                      pictures.incipient_mound(out / "incipient.png", results.incipient(first), kin, float(kin.t[-1]))))
    if "porosity" in kinds:
        for v in variants:
            for stage in (0, *results.stages(v)):
                field = results.porosity(v, stage)
                label = "incipient mound" if stage == 0 else f"after stage {stage}"
                title = f"porosity, {v} coefficients, {label} (mean {field.mean_porosity:.3f})"
                shown.append((title.capitalize(), pictures.porosity_map(out / f"porosity-{v}-{stage}.png",
                                                                      field.grid, field.porosity, title)))
    if stage_list and ("gauges" in kinds or "envelope" in kinds):
        kin = results.kinematics(first, 1)
        if "gauges" in kinds:
            gauges = [trapezoid.toe / 2, trapezoid.toe, 0.5 * (trapezoid.crest_start + trapezoid.crest_end),
                      trapezoid.heel + 0.5]
            stage1 = next(r for r in rows if r["variant"] == first and r["stage"] == "stage 1")
            shown.append(("Wave gauges, stage 1", charts.gauge_chart(out / "gauges.png", kin.surface_times, kin.eta_x, kin.eta,
                                                                     gauges, note=_wave_note(stage1))))
        if "envelope" in kinds:
            waves = case.stage_waves(0)
            since = min(waves.ramp_time + waves.period, float(kin.t[-1]) / 2)
            shown.append(("Wave-height envelope along the flume, stage 1",
                          charts.wave_height_envelope(out / "envelope.png", kin.surface_times, kin.eta_x, kin.eta, since,
                                                      trapezoid)))
    return shown


def _wave_note(row: Mapping[str, object]) -> str:
    def fmt(key: str, spec: str) -> str:
        value = row.get(key)
        return "n/a" if value is None else format(value, spec)

    return (f"{row.get('wave_theory')}: incident H_i = {fmt('incident_height', '.4f')} m, "
            f"K_r = {fmt('reflection', '.3f')}, K_t = {fmt('transmission', '.3f')}")


def report_run(root: Path, out: Path) -> Path:
    """Metrics (JSON, CSV), pictures and ``report.html`` of a run folder, written into ``out``."""
    results = RunResults(root)
    out.mkdir(parents=True, exist_ok=True)
    rows = run_metrics(results)
    series = damage_series(results, rows)
    metadata = run_metadata(results)
    write_metrics(rows, out / "metrics.json", out / "metrics.csv", metadata, series=series)
    shown = run_pictures(results, out, rows=rows, series=series)
    resolved = json.loads((root / RunLayout.RESOLVED).read_text())
    notes = {"run folder": str(root), "vofdem": f"{metadata['vofdem_version']} (commit {metadata['git_commit']})",
             "OpenFOAM": str(metadata["openfoam"]), "LIGGGHTS": str(metadata["liggghts"]),
             "waves": f"H = {metadata['wave_height']} m, T = {metadata['wave_period']} s, h = {metadata['depth']} m, "
                      f"theory {metadata['wave_theory']}",
             "stone loading": f"D_n50 = {metadata['dn50']:.4g} m, N_s = H / (Delta D_n50) = "
                              f"{metadata['stability_number']:.3g}, N_s* = N_s s_op^(-1/3) = "
                              f"{metadata['stability_number_spectral']:.3g} (s_op = {metadata['steepness_op']:.3g}) "
                              "for the waves asked of the inlet",
             "built crest": ", ".join(f"{v}: h'_c/h = {results.crest_ratio(v):.3f}" for v in results.variants),
             "seed": str(metadata["seed"])}
    if results.case.stages.rebuild == "adaptive":
        stages = results.case.stages
        notes["adaptive rebuilds"] = (f"checked every {stages.check_interval:g} waves against max |dn| <= "
                                      f"{stages.porosity_tolerance:g} and max |dz| <= {stages.profile_tolerance:g} D_n50: "
                                      + rebuild_notes(results))
    design = [{"variant": v, **values} for v, values in metadata["design"].items()]
    spectral = results.case.waves.spectrum != "regular"
    sections = [("Damage, settlement and the waves that did it", headline_table(rows, spectral)),
                ("Pictures", figures(shown)), ("Every metric", metric_table(rows)),
                ("Built mound against its design", comparison_table(design)), ("Run", facts_table(notes)),
                ("Case (resolved)", case_table(resolved))]
    return write_page(out / "report.html", f"vofdem report: {resolved['name']}", sections)
