"""Case files: one TOML file per case, parsed into typed models.

Every quantity is SI (m, s, kg, N, Pa s); the docs' page of case keys lists them. Checks that need
several sections at once (mound fits in the flume, breaking limit, DEM time step, cells per wave
height) run in :class:`Case` so that a bad case is refused before any solver starts. The sections' own
models are in :mod:`orchestrator.case.sections`, the measured defaults and limits of the checks in
:mod:`orchestrator.case.limits`.
"""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path
from typing import Annotated

from pydantic import Field, TypeAdapter, ValidationError, field_validator, model_validator

from orchestrator.case import propagation
from orchestrator.case.geometry import MOUND_MARGIN
from orchestrator.case.limits import (
    BYTES_PER_CELL, BYTES_PER_PARTICLE_FRAME, CELLS_PER_WAVE_HEIGHT, CELLS_PER_WAVELENGTH, COURANT, COURANT_NONLINEAR,
    COURANT_URSELL, DEM_DT_AUTO, DEM_DT_SAFETY, KINEMATICS_COPIES, KINEMATICS_VALUES, MAX_STONE_FILL, MICHE_FACTOR,
    MIN_DIAMETER_PER_CELL, MONTE_CARLO_SIGMAS, MOUND_SETTLING_TIME, SAMPLE_BYTES, SECONDS_PER_CELL_STEP,
    SECONDS_PER_PARTICLE_STEP,
)
from orchestrator.case.sections import (
    RECORD_PERIODS, Contact, Fluid, Flume, MonteCarlo, Morison, Mound, Porous, Positive, Resources, Section, StageWaves,
    Stages, Waves,
)
from orchestrator.physics import relations, shapes

NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$"
"""Case names become folder names and reach solver inputs: letters, digits, '.', '_', '-'; no path, no
shell or LIGGGHTS meta-character ('#', '$', quotes, spaces), at most 64 characters."""

class Case(Section):
    """A whole case file."""

    name: str = Field(description="the case's name: letters, digits, '.', '_', '-' (it names the run folder)")
    description: Annotated[str, Field(max_length=2000)] = Field("", description="what the case is, in words")

    @field_validator("name")
    @classmethod
    def _safe_name(cls, name: str) -> str:
        if not re.fullmatch(NAME_PATTERN, name):
            raise ValueError("a case name is 1-64 letters, digits, '.', '_' or '-', starting with a letter or digit "
                             "(it names the run folder and reaches solver inputs)")
        return name
    flume: Flume
    waves: Waves
    mound: Mound | None = None
    fluid: Fluid = Fluid()
    morison: Morison = Morison()
    porous: Porous = Porous()
    contact: Contact = Contact()
    monte_carlo: MonteCarlo = MonteCarlo()
    stages: Stages
    resources: Resources = Resources()

    @model_validator(mode="before")
    @classmethod
    def _auto_resolution(cls, data: object) -> object:
        """``flume.dx`` / ``flume.dz`` / ``flume.courant`` = "auto" (or absent) become numbers from the case's
        waves before the case is validated, so that every reader sees the cells and step limit the run has.
        Unusable waves leave "auto" in place; their own errors then name them."""
        if not isinstance(data, dict) or not isinstance(data.get("flume"), dict):
            return data
        flume = data["flume"]
        try:
            depth = _DEPTH.validate_python(flume.get("depth"))
            waves = _raw_stage_waves(data)
        except ValidationError:
            return data
        auto = {
            "dx": min(relations.wavelength(w.period, depth) for w in waves) / CELLS_PER_WAVELENGTH,
            "dz": min(w.height for w in waves) / CELLS_PER_WAVE_HEIGHT,
            "courant": (COURANT_NONLINEAR if max(relations.ursell(w.height, w.period, depth) for w in waves)
                        > COURANT_URSELL else COURANT),
        }
        chosen = {k: v for k, v in auto.items() if flume.get(k, "auto") == "auto"}
        return {**data, "flume": {**flume, **chosen}} if chosen else data

    @model_validator(mode="after")
    def _cross_checks(self) -> Case:
        self._check_waves()
        self._check_record()
        self._check_costs()
        if self.mound is not None:
            self._check_mound(self.mound)
        # last: it judges the distance to the mound, so the mound must fit first
        for stage in range(self.stages.count):
            wave = self.stage_waves(stage)
            self._check_propagation(relations.wavelength(wave.period, self.flume.depth), self._waves_key(stage))
        return self

    def stage_waves(self, stage: int) -> Waves:
        """The waves of stage ``stage`` (0-based): ``[waves]`` with that stage's ``[[stages.waves]]`` changes."""
        if not self.stages.waves:
            return self.waves
        return self.stages.waves[stage].applied_to(self.waves)

    def for_stage(self, stage: int) -> Case:
        """The case as stage ``stage`` (0-based) sees it: ``waves`` replaced by :meth:`stage_waves`."""
        return self.model_copy(update={"waves": self.stage_waves(stage)})

    def changed(self, section: str, **values: object) -> Case:
        """This case with ``[section]`` keys set to ``values``, validated like a case file (an "auto" value is
        resolved for the changed case, every check runs again)."""
        data = self.model_dump(mode="json")
        data[section].update(values)
        return parse_case(data, f"{self.name} with {section}: {values}")

    def _check_costs(self) -> None:
        """Refuse a case whose estimated memory, disk or computing time is above [resources]'s limits."""
        for key, (value, limit, unit) in self.estimates().items():
            if value > limit:
                raise ValueError(
                    f"estimated {key} {value:.3g} {unit} is above resources.{key}_limit = {limit:g} {unit} "
                    f"({self._cost_drivers()}); coarsen the case or raise resources.{key}_limit"
                )

    def _cost_drivers(self) -> str:
        flume, stages = self.flume, self.stages
        parts = [f"flume.dx = {flume.dx} m, flume.dz = {flume.dz} m: {flume.cell_count} cells",
                 f"stages.export_interval = {stages.export_interval} s: {self.wave_frames} frames per wave run",
                 f"stages.count = {stages.count} x {len(self.variant_names)} variant(s): {self.wave_runs} wave runs"]
        if self.mound is not None:
            parts += [f"{self.mound.particle_count} particles, {self.dem_steps} DEM steps of {self.dem_timestep:.3g} s",
                      f"stages.output_interval = {stages.output_interval} s"]
        return "; ".join(parts)

    def wave_ranks(self, stage: int) -> int:
        """MPI ranks of a variant's wave run of stage ``stage`` (1-based): ``resources.paired_openfoam_ranks``
        where both variants run their own (Monte Carlo on, past a shared stage-1 wave run), else
        ``openfoam_ranks``. A rule of the case alone, so the ranks, and with them the result, never depend
        on what ran beside the run (``side_by_side``, ``cores``)."""
        r, mc = self.resources, self.monte_carlo
        paired = mc.enabled and not (mc.shared_mound and stage == 1)
        return (r.paired_openfoam_ranks or r.openfoam_ranks) if paired else r.openfoam_ranks

    @property
    def variant_names(self) -> tuple[str, ...]:
        return ("constant", "random") if self.monte_carlo.enabled else ("constant",)

    @property
    def stages_decided_as_run_goes(self) -> bool:
        """The adaptive stages of a regular wave: each ends when the mound has changed enough, so there is no plan
        of them (:func:`orchestrator.case.storm.plan`)."""
        return self.stages.rebuild == "adaptive" and self.waves.spectrum == "regular"

    @property
    def wave_time(self) -> float:
        """Simulated wave time of a wave run: ``stages.wave_duration``; else for an irregular sea full waves and one
        whole sea realisation (a storm runs as many of these as it needs, orchestrator.case.storm), for a regular
        wave the longest DEM stage, at most RECORD_PERIODS whole periods of full waves when the stages are
        counted in waves (the DEM repeats the periodic record)."""
        if self.stages.wave_duration is not None:
            return self.stages.wave_duration
        if self.waves.spectrum != "regular":
            return max(self.for_stage(k).record_end for k in range(self.stages.count))
        longest = max(self.stage_durations)
        if self.stages.number_of_waves is not None:
            return min(longest, self.full_waves_time + RECORD_PERIODS * self.waves.period)
        return longest

    @property
    def record_end(self) -> float:
        """The shortest wave time whose samples hold a whole record after full waves: the first sampling time at
        or after ``full_waves_time``, and one record period (T, or a sea's T_R) past it."""
        interval = self.stages.export_interval
        return math.ceil(self.full_waves_time / interval - 1e-9) * interval + self.waves.record_period

    @property
    def stage_durations(self) -> tuple[float, ...]:
        """DEM time of each stage (s): ``stages.duration``, or ``stages.number_of_waves`` (mean) wave periods."""
        if self.stages.duration is not None:
            return self.stages.lengths
        return tuple(n * self.stage_waves(k).mean_period for k, n in enumerate(self.stages.lengths))

    @property
    def wave_frames(self) -> int:
        return math.ceil(self.wave_time / self.stages.export_interval) + 1

    @property
    def export_points(self) -> int:
        """Grid points of the kinematics export (orchestrator.flow.case_writing.export_grid): with a mound only
        around it and up to h + H."""
        flume, cells = self.flume, self.flume.cell_count
        if self.mound is None:
            return cells
        span = self.mound.trapezoid.footprint + 2 * MOUND_MARGIN * self.mound.height
        crest = flume.depth + max(self.stage_waves(k).height for k in range(self.stages.count)) + flume.dz
        fraction = min(1.0, span / flume.length) * min(1.0, crest / flume.height)
        return max(1, math.ceil(cells * fraction))

    @property
    def wave_runs(self) -> int:
        """Wave runs of all stages and variants: a storm's every sea realisation is one (orchestrator.case.storm)."""
        runs = sum(self.stage_waves(k).realisations(d) for k, d in enumerate(self.stage_durations))
        return runs * len(self.variant_names)

    @property
    def dem_steps(self) -> int:
        """DEM steps of all stages of one variant, with the mound's settling runs."""
        return math.ceil((sum(self.stage_durations) + MOUND_SETTLING_TIME) / self.dem_timestep)

    def estimates(self) -> dict[str, tuple[float, float, str]]:
        """Estimated peak memory (GB), disk use of the run folder (GB) and computing time (h), each with
        its limit: (value, limit, unit). The rates are this machine's (see the constants' notes)."""
        cells, frames, runs = self.flume.cell_count, self.wave_frames, self.wave_runs
        realisations = [self.stage_waves(k).realisations(d) for k, d in enumerate(self.stage_durations)]
        # Each stage's wave run: its time step follows its own waves' celerity.
        periods = [self.stage_waves(k).period for k in range(self.stages.count)]
        celerity = sum(relations.wavelength(t, self.flume.depth) / t for t in periods) / len(periods)
        wave_steps = self.wave_time * celerity / (self.flume.courant * min(self.flume.dx, self.flume.dz))
        seconds = runs * cells * wave_steps * SECONDS_PER_CELL_STEP
        points = self.export_points
        memory = cells * BYTES_PER_CELL + KINEMATICS_COPIES * frames * points * KINEMATICS_VALUES * 8
        # The raw samples of one wave run at a time: each is removed once its record is written.
        disk = runs * frames * points * KINEMATICS_VALUES * 8 + frames * points * SAMPLE_BYTES
        if self.mound is not None:
            n = self.mound.particle_count
            seconds += len(self.variant_names) * n * self.dem_steps * SECONDS_PER_PARTICLE_STEP
            outputs = math.ceil(sum(self.stage_durations) / self.stages.output_interval) + 1
            disk += len(self.variant_names) * outputs * n * BYTES_PER_PARTICLE_FRAME
            longest = max(d / r for d, r in zip(self.stage_durations, realisations))
            memory = max(memory, longest / self.stages.output_interval * n * 6 * 8 + memory)
        r = self.resources
        return {"memory": (memory / 1e9, r.memory_limit, "GB"), "disk": (disk / 1e9, r.disk_limit, "GB"),
                "hours": (seconds / 3600, r.hours_limit, "h")}

    def _check_record(self) -> None:
        for stage in range(self.stages.count):
            seen, where = self.for_stage(stage), self._waves_key(stage)
            needed = seen.record_end
            if self.wave_time < needed:
                reach = "the mound" if self.mound is not None else "the flume's working length"
                whole = (f"period T = {seen.waves.period} s" if seen.waves.spectrum == "regular" else
                         f"sea of record_length T_R = {seen.waves.record_period} s")
                raise ValueError(
                    f"stages.wave_duration = {self.wave_time:.4g} s is too short for {where}: full waves cover "
                    f"{reach} at t = {seen.full_waves_time:.4g} s (ramp {seen.waves.ramp_time} s + travel at the "
                    f"group velocity), and the exported record needs at least one whole {whole} after it: "
                    f"wave_duration >= {needed:.4g} s"
                )

    def _waves_key(self, stage: int) -> str:
        """Where the waves of stage ``stage`` (0-based) are set, for error messages."""
        return f"stages.waves[{stage}]" if self.stages.waves else "waves"

    def _check_waves(self) -> None:
        if self.stages.export_interval > self.wave_time / 2:
            raise ValueError(f"stages.export_interval = {self.stages.export_interval} s must be <= half the wave "
                             f"time ({self.wave_time} s)")
        for stage in range(self.stages.count):
            self._check_wave(self.stage_waves(stage), self._waves_key(stage))

    def _check_wave(self, wave: Waves, where: str) -> None:
        try:
            wave.selected_theory(self.flume.depth)
        except ValueError as exc:
            raise ValueError(str(exc) if where == "waves" else f"{where}: {exc}") from None
        h = self.flume.depth
        frames = wave.record_period / self.stages.export_interval
        if abs(frames - round(frames)) > 1e-6 * frames or round(frames) < 4:
            key = "period" if wave.spectrum == "regular" else "record_length"
            raise ValueError(
                f"stages.export_interval = {self.stages.export_interval} s must divide {where}.{key} = "
                f"{wave.record_period} s into a whole number (>= 4) of frames: the exported record is a "
                "whole number of those"
            )
        length = relations.wavelength(wave.period, h)
        limit = MICHE_FACTOR * math.tanh(2 * math.pi * h / length) * length
        if wave.height > limit:
            raise ValueError(
                f"{where}.height = {wave.height} m breaks: Miche's limit H <= 0.142 L tanh(kh) = {limit:.3f} m "
                f"for T = {wave.period} s in h = {h} m (L = {length:.2f} m)"
            )
        cells = wave.height / self.flume.dz
        if cells < CELLS_PER_WAVE_HEIGHT:
            raise ValueError(
                f"flume.dz = {self.flume.dz} m is too coarse: {cells:.1f} cells per {where}.height = {wave.height} m, "
                f"need >= {CELLS_PER_WAVE_HEIGHT} (dz <= {wave.height / CELLS_PER_WAVE_HEIGHT:.4g} m)"
            )

    @property
    def unjudged_propagation(self) -> str | None:
        """Why the case check cannot judge the wave's propagation to the structure (a setting the wave matrix did
        not measure), or None: judged, or turned off by ``flume.check_propagation = false``."""
        return propagation.unjudged(self.flume)

    def _check_propagation(self, length: float, where: str) -> None:
        """Refuse a ``flume.dx`` at which the wave matrix lost more than PROPAGATION_BOUND % over the distance
        from the inlet to the structure (the mound's toe; without a mound the sponge): see
        :func:`orchestrator.case.propagation.refusal`."""
        flume = self.flume
        reach, target = ((self.mound.toe, "the mound's toe") if self.mound is not None
                         else (flume.length - flume.sponge_length, "the sponge"))
        why = propagation.refusal(flume, length, reach, target, where)
        if why is not None:
            raise ValueError(why)

    def _check_mound(self, mound: Mound) -> None:
        flume = self.flume
        if mound.bed_length > flume.length:
            raise ValueError(
                f"mound.bed_count = {mound.bed_count} in {mound.bed_layers} layer(s) makes a bed {mound.bed_length:.3f} m "
                f"long, longer than flume.length = {flume.length} m: raise mound.bed_layers or lower mound.bed_count"
            )
        cell = min(flume.dx, flume.dz)
        for name, radius in (("mound.bed_radius", mound.bed_radius),
                             *((f"mound.gradation.{i}.radius", g.radius) for i, g in enumerate(mound.gradation))):
            if 2 * radius > mound.height / 2:
                raise ValueError(f"{name} = {radius} m: a stone must be at most half the mound's height across "
                                 f"(radius <= {mound.height / 4:.4g} m for mound.height = {mound.height} m)")
            if 2 * radius < cell / MIN_DIAMETER_PER_CELL:
                raise ValueError(f"{name} = {radius} m is too small for the flume's cells ({cell} m): the porosity "
                                 f"needs a diameter >= cell / {MIN_DIAMETER_PER_CELL} (radius >= "
                                 f"{cell / MIN_DIAMETER_PER_CELL / 2:.3g} m)")
        if mound.shape == "clump":
            for i, g in enumerate(mound.gradation):
                longest, smallest = shapes.grade_extremes(g.radius)
                if longest > mound.height / 2:
                    raise ValueError(f"mound.gradation.{i}.radius = {g.radius} m: its clumps are up to {longest:.4g} m "
                                     f"long, and a stone must be at most half the mound's height across (radius <= "
                                     f"{g.radius * mound.height / 2 / longest:.4g} m for mound.height = "
                                     f"{mound.height} m with mound.shape = 'clump')")
                if 2 * smallest < cell / MIN_DIAMETER_PER_CELL:
                    raise ValueError(f"mound.gradation.{i}.radius = {g.radius} m: its clumps' smallest spheres "
                                     f"({smallest:.3g} m) are too small for the flume's cells ({cell} m): the porosity "
                                     f"needs a diameter >= cell / {MIN_DIAMETER_PER_CELL} (radius >= "
                                     f"{g.radius * cell / MIN_DIAMETER_PER_CELL / 2 / smallest:.3g} m with "
                                     f"mound.shape = 'clump')")
        stones = sum(g.count * math.pi * g.radius**2 for g in mound.gradation)
        section = mound.trapezoid.area
        if stones > MAX_STONE_FILL * section:
            raise ValueError(
                f"mound.gradation: the stones' sections cover {stones:.4g} m2, more than {MAX_STONE_FILL} x the "
                f"mound's trapezoid ({section:.4g} m2): the builder would pile the excess above the crest "
                f"(lower the counts to <= {MAX_STONE_FILL * section / stones:.3g} x theirs)"
            )
        if mound.density <= self.fluid.density:
            raise ValueError(f"mound.density = {mound.density} kg/m3 must be above fluid.density = "
                             f"{self.fluid.density} kg/m3 (the stones would float)")
        mound.check_place(flume)
        bed_top = mound.bed_top
        if bed_top + mound.height >= flume.depth:
            raise ValueError(
                f"mound.height = {mound.height} m is not submerged: bed ({bed_top:.3f} m) + mound reaches "
                f"{bed_top + mound.height:.3f} m, must be < flume.depth = {flume.depth} m"
            )
        if self.contact.timestep != "auto" and self.contact.timestep > self.dem_timestep_limit:
            raise ValueError(
                f"contact.timestep = {self.contact.timestep} s is above the stable limit "
                f"{DEM_DT_SAFETY} * sqrt(m_min / k_max) = {self.dem_timestep_limit:.3g} s"
            )

    @property
    def full_waves_time(self) -> float:
        """t_f = t_ramp + x_f / c_g: when the whole wave train has reached x_f at full height.

        The inlet reaches full height at the end of its ramp; that front travels at the group velocity
        c_g (linear theory; a spectrum's shortest component's). x_f is the mound's onshore end (the whole
        mound then stands in full waves), or the end of the flume's working length (before the sponge)
        without a mound. The exported record (orchestrator.flow.field_export) holds only whole periods (a
        spectrum's whole sea) after t_f.
        """
        if self.mound is not None:
            reach = self.mound.trapezoid.heel
        else:
            reach = self.flume.length - self.flume.sponge_length
        return self.waves.ramp_time + reach / relations.group_velocity(self.waves.arrival_period, self.flume.depth)

    @property
    def max_stiffness(self) -> float:
        spread = self.monte_carlo.stiffness_spread if self.monte_carlo.enabled else 0.0
        return self.contact.stiffness * (1 + MONTE_CARLO_SIGMAS * spread)

    @property
    def dem_timestep_limit(self) -> float:
        """DEM_DT_SAFETY sqrt(m_min / k_max) of the lightest mobile stone: the regular bed is held fixed, and a
        contact with a fixed sphere oscillates with the mobile stone's mass alone. Of clumps, m_min is the smallest
        mass a contact on the smallest grade's clumps moves (:func:`orchestrator.physics.shapes.contact_mass`: the
        clump turns about its centre as it is pushed, so a contact far from the centre moves less than its mass)."""
        assert self.mound is not None
        radius = min(g.radius for g in self.mound.gradation)
        if self.mound.shape == "clump":
            m_min = (self.mound.density * (shapes.NOMINAL_PER_RADIUS * radius) ** 3
                     * shapes.table_contact_mass(self.contact.stiffness_ratio))
        else:
            m_min = relations.sphere_mass(radius, self.mound.density)
        return DEM_DT_SAFETY * math.sqrt(m_min / self.max_stiffness)

    @property
    def dem_timestep(self) -> float:
        if self.contact.timestep == "auto":
            return self.dem_timestep_limit * DEM_DT_AUTO / DEM_DT_SAFETY
        return self.contact.timestep

    @classmethod
    def from_toml(cls, path: str | Path) -> Case:
        """The case of a ``case.toml`` (or of the folder holding one); :class:`CaseError` if it is bad."""
        return load_case(path)

    def to_toml(self, path: str | Path | None = None) -> str:
        """The case as TOML text (every default written out), also written to ``path`` if given.

        ``model_copy(update=...)`` does not validate: a variation goes through ``to_toml`` and
        ``parse_case`` (or ``Case.model_validate``) to be checked.
        """
        import tomli_w

        text = tomli_w.dumps(self.model_dump(mode="json", exclude_none=True))
        if path is not None:
            Path(path).write_text(text)
        return text

    def resolved(self) -> dict:
        """The case with every default filled in and derived quantities added."""
        out = self.model_dump(mode="json")
        derived: dict[str, float | str] = {
            "wavelength": relations.wavelength(self.waves.period, self.flume.depth),
            "ursell": relations.ursell(self.waves.height, self.waves.period, self.flume.depth),
            "mean_period": self.waves.mean_period,
            "full_waves_time": self.full_waves_time,
        }
        if self.mound is not None:
            derived["mound_footprint"] = self.mound.trapezoid.footprint
            derived["dem_timestep"] = self.dem_timestep
            derived["dem_timestep_limit"] = self.dem_timestep_limit
        out["derived"] = derived
        return out


_DEPTH = TypeAdapter(Positive, config=Section.model_config)
"""``flume.depth``'s rule, for the waves' resolution before the case is validated."""


def _raw_stage_waves(data: dict) -> list[Waves]:
    """Every stage's waves of an unvalidated case, by the rules and the merge of :meth:`Case.stage_waves`;
    a ValidationError where they are not valid (the case's own validation then names them)."""
    stages = data.get("stages")
    changes = stages.get("waves") if isinstance(stages, dict) else None
    base = Waves.model_validate(data.get("waves"))
    if not isinstance(changes, list) or not changes:
        return [base]
    return [StageWaves.model_validate(change).applied_to(base) for change in changes]


class CaseError(ValueError):
    """A case file that cannot be used; the message names the field, the value and the rule."""


def _field_path(loc: tuple) -> str:
    """``flume.dx``, ``mound.gradation.0.radius``: the case's keys, without pydantic's union branch tags
    (``constrained-float``, ``literal['auto']``)."""
    return ".".join(str(p) for p in loc if isinstance(p, int) or str(p).isidentifier()) or "case"


def _describe(error: dict) -> str:
    loc = _field_path(error["loc"])
    msg = error["msg"].removeprefix("Value error, ")
    if error["type"] == "missing":
        return f"{loc}: missing (required)"
    if error["type"] == "extra_forbidden":
        return f"{loc}: unknown key (value {error['input']!r})"
    if "input" in error and not isinstance(error["input"], dict):
        return f"{loc} = {error['input']!r}: {msg}"
    return f"{loc}: {msg}"


def parse_case(data: dict, source: str = "case") -> Case:
    try:
        return Case.model_validate(data)
    except ValidationError as exc:
        # A union reports one error per branch: keep one line per field and message.
        lines = "\n".join(dict.fromkeys(f"  {_describe(e)}" for e in exc.errors()))
        raise CaseError(f"{source}: invalid case\n{lines}") from None


def case_file(path: str | Path) -> Path:
    """The case file meant by ``path``: a ``case.toml``, the folder holding one, or the name of a shipped
    case (``demo``) when no such file or folder exists here."""
    from orchestrator.case.shipped import shipped_cases

    path = Path(path)
    if path.is_dir():
        path = path / "case.toml"
    if path.is_file():
        return path
    shipped = shipped_cases()
    if str(path) in shipped:
        return shipped[str(path)]
    raise CaseError(f"{path}: no such case file (shipped cases, usable by name: {', '.join(shipped) or 'none'})")


def load_case(path: str | Path) -> Case:
    """Read a case from ``case.toml``, the folder that holds it, or a shipped case's name."""
    path = case_file(path)
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise CaseError(f"{path}: not a TOML file ({exc})") from None
    return parse_case(data, str(path))

