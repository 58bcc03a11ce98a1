"""The sections of a case file (``[flume]``, ``[waves]``, ``[mound]``, ...): typed models, each with the checks
of its own keys, and the units of the keys (:func:`unit_of`)."""

from __future__ import annotations

import math
import os
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from orchestrator.case.geometry import Trapezoid
from orchestrator.case.limits import (
    CELL_COURANT_RATIO, CELLS_PER_WAVE_HEIGHT, CELLS_PER_WAVELENGTH, COURANT, COURANT_NONLINEAR, COURANT_URSELL,
    CRANK_NICOLSON, DEM_DT_AUTO, DEM_DT_SAFETY, MONTE_CARLO_SIGMAS, PROPAGATION_BOUND, REALISATION_TOLERANCE, SOLVER,
)
from orchestrator.physics import relations
from orchestrator.physics.theory import select_theory

AUTO = {"default": "auto"}
"""A key whose value the case resolves when it is left out or "auto" (Case: from the stages' waves)."""
Positive = Annotated[float, Field(gt=0)]
Fraction = Annotated[float, Field(gt=0, lt=1)]
NonNegative = Annotated[float, Field(ge=0)]
Length = Annotated[float, Field(gt=0, le=1000)]
"""A size in m: bounded so that no typo (1e9) reaches the mesher."""
OffCentring = Annotated[float, Field(ge=0, le=1)]
"""A Crank-Nicolson off-centring psi: 0 = Euler, 1 = pure Crank-Nicolson."""
Solver = Literal["interFoam", "interIsoFoam"]
"""The OpenFOAM applications a wave flume may run."""
Count = Annotated[int, Field(gt=0, le=1_000_000)]
"""Particle counts: above a million LIGGGHTS needs days on this kind of machine (and the limits below refuse it)."""


class Section(BaseModel):
    # strict: no "3.0" -> 3.0, true -> 1 or "yes" -> True; no inf/nan: every number is finite.
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


class Flume(Section):
    """The numerical wave flume (x along the flume, z up, bed at z = 0)."""

    length: Length = Field(description="flume length; the wave maker (inlet) at x = 0, the absorbing outlet at its end")
    height: Length = Field(description="flume height; the bed at z = 0")
    depth: Positive = Field(description="still-water depth h (below flume.height)")
    # "auto" (AUTO): Case resolves these from the stages' waves before validation and writes the numbers it chose.
    dx: Positive = Field(description=f"cell length; auto: L / {CELLS_PER_WAVELENGTH} of the shortest stage's waves (a "
                                     "spectrum's T_p); a dx the wave matrix measured to lose more than "
                                     f"{PROPAGATION_BOUND:g} % of the height before the mound is refused",
                         json_schema_extra=AUTO)
    dz: Positive = Field(description=f"cell height at the still-water level; auto: H / {CELLS_PER_WAVE_HEIGHT} of the "
                                     f"lowest stage's waves (H_m0 of a spectrum); above H / {CELLS_PER_WAVE_HEIGHT} is "
                                     "refused", json_schema_extra=AUTO)
    z_grading: Annotated[float, Field(ge=1, le=20)] = Field(
        1.0, description="bed-cell height / dz: below a band of dz cells under the still-water level the cells grow "
                         "toward the bed by up to 10 % each, to this ratio (1: uniform; orchestrator.flow.mesh)")
    thickness: Annotated[float, Field(gt=0, le=0.1)] = Field(1e-3, description="one-cell flume width W")
    sponge_length: NonNegative = Field(0.0, description="graded porous sponge before the outlet")
    porosity_model: Literal["geometric", "drag-only"] = Field(
        "geometric", description="geometric: the porosity in the mesh (a cell of porosity n is n W thick); drag-only: "
                                 "the porous drag source alone, for comparison")
    crank_nicolson: OffCentring = Field(
        CRANK_NICOLSON, description="interFoam's time scheme: Crank-Nicolson off-centring psi (0 = Euler, 1 = pure)")
    courant: Annotated[float, Field(gt=0, le=1)] = Field(
        description=f"interFoam's maxAlphaCo, the Courant number its adjustable step keeps at the free surface (and "
                    f"everywhere, unless cell_courant says otherwise); auto: {COURANT:g}, or {COURANT_NONLINEAR:g} "
                    f"where a stage's waves' Ursell number H L^2 / h^3 exceeds {COURANT_URSELL:g}",
        json_schema_extra=AUTO)
    cell_courant: Annotated[float, Field(gt=0, le=1)] | None = Field(
        None, description="interFoam's maxCo, the Courant number every cell keeps, from courant up; absent: courant. Above "
                    "it, fast air far above the water no longer sets the step; the case check judges the wave's "
                    f"propagation up to cell_courant = {CELL_COURANT_RATIO:g} courant, where the wave matrix "
                    "measured it")
    solver: Solver = Field(SOLVER, description="OpenFOAM application: interFoam (MULES alpha advection) or "
                                               "interIsoFoam (isoAdvector's geometric advection, a sharper surface)")
    check_propagation: bool = Field(True, description="refuse a dx that the wave matrix showed to lose more than "
                                                      f"{PROPAGATION_BOUND:g} % of the height before the structure")

    @model_validator(mode="after")
    def _cells_from_the_surfaces_courant_number_up(self) -> Flume:
        if self.cell_courant is not None and self.cell_courant < self.courant:
            raise ValueError(f"cell_courant = {self.cell_courant:g} must be >= flume.courant = {self.courant:g} "
                             "(maxCo below maxAlphaCo would set the surface's step too)")
        return self

    @model_validator(mode="after")
    def _depth_below_top(self) -> Flume:
        if self.depth >= self.height:
            raise ValueError(f"depth = {self.depth} m must be < flume.height = {self.height} m")
        if self.sponge_length >= self.length:
            raise ValueError(f"sponge_length = {self.sponge_length} m must be < flume.length = {self.length} m")
        if self.dx > self.length / 2 or self.dz > self.depth / 2:
            raise ValueError(f"dx = {self.dx} m, dz = {self.dz} m: need >= 2 cells along the flume "
                             f"(dx <= {self.length / 2:g} m) and below the water (dz <= {self.depth / 2:g} m)")
        return self

    @property
    def max_cell_courant(self) -> float:
        """interFoam's maxCo: ``cell_courant``, or ``courant`` where none is given."""
        return self.courant if self.cell_courant is None else self.cell_courant

    @property
    def cell_count(self) -> int:
        """Cells of the flume mesh (estimate for a graded z: the uniform count at dz)."""
        return max(1, round(self.length / self.dx)) * max(2, round(self.height / self.dz))


WaveTheory = Literal["auto", "StokesI", "StokesII", "StokesV", "cnoidal", "streamFunction"]
Period = Annotated[float, Field(gt=0, le=100)]
RampTime = Annotated[float, Field(ge=0, le=1000)]


RecordLength = Annotated[float, Field(gt=0, le=3600)]


class Waves(Section):
    """Waves generated at the inlet (x = 0): regular, or an irregular sea of a JONSWAP spectrum.

    With ``spectrum = "jonswap"`` ``height`` is the significant height H_m0 and ``period`` the peak period
    T_p; the sea is the linear sum of the components of :func:`orchestrator.physics.relations.jonswap_components`,
    all periodic in ``record_length``, so that the record the DEM repeats is one whole irregular sea.
    """

    height: Positive = Field(description="wave height H (H_m0 of a spectrum)")
    period: Period = Field(description="wave period T (T_p of a spectrum)")
    theory: WaveTheory = Field("auto", description="the inlet's wave theory; auto: the stream-function wave (Fenton's "
                                                    "Fourier method) below 0.96 of the breaking height, else the first "
                                                    "closed form whose range holds; a spectrum: auto only")
    ramp_time: RampTime = Field(2.0, description="time over which the inlet ramps the waves up")
    spectrum: Literal["regular", "jonswap"] = Field(
        "regular", description="regular waves, or jonswap: an irregular sea of JONSWAP components at the multiples of "
                               "1 / record_length, random phases")
    record_length: RecordLength | None = Field(
        None, description="jonswap: the sea's repeat period T_R (components at multiples of 1 / T_R)")
    peak_enhancement: Annotated[float, Field(ge=1, le=10)] = Field(3.3, description="jonswap: gamma")
    phase_seed: Annotated[int, Field(ge=0, le=2**32 - 1)] = Field(1, description="jonswap: the components' phases")

    @model_validator(mode="after")
    def _spectrum_complete(self) -> Waves:
        if self.spectrum == "jonswap":
            if self.record_length is None:
                raise ValueError("waves.spectrum = 'jonswap' needs waves.record_length (s), the repeat period of the "
                                 f"sea: > {2 * self.period:g} s, e.g. {20 * self.period:g} s for ~20 waves per record")
            if self.theory != "auto":
                raise ValueError(f"waves.theory = {self.theory!r}: a jonswap sea is a linear sum of components "
                                 "(irregularMultiDirectional); leave waves.theory = 'auto'")
            self.components()  # refuses a record too short for the spectrum's band
        return self

    def components(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(H_j, T_j, phi_j) of the sea (one regular component for ``spectrum = "regular"``)."""
        if self.spectrum == "regular":
            return (np.array([self.height]), np.array([self.period]), np.zeros(1))
        assert self.record_length is not None
        try:
            return relations.jonswap_components(self.height, self.period, self.record_length, self.peak_enhancement,
                                                self.phase_seed)
        except ValueError as exc:
            raise ValueError(f"waves.record_length = {self.record_length} s: {exc}") from None

    def selected_theory(self, depth: float) -> str:
        """The waveModels theory of these waves in water of ``depth`` (see
        :func:`orchestrator.physics.theory.select_theory`); ValueError where a hand-set one is out of its range."""
        return select_theory(self.spectrum, self.height, self.period, depth, self.theory)

    @property
    def record_period(self) -> float:
        """What the exported record must span whole: T (regular waves), T_R (a spectrum)."""
        if self.spectrum == "regular":
            return self.period
        assert self.record_length is not None
        return self.record_length

    @property
    def mean_period(self) -> float:
        """The period by which waves are counted: T, or T_m02 of a spectrum."""
        return relations.mean_period(*self.components()[:2])

    @property
    def arrival_period(self) -> float:
        """The period whose group velocity brings the wave train's last energy: T, or a spectrum's shortest."""
        return float(self.components()[1].min())

    def realisations(self, duration: float) -> int:
        """Wave runs a stage of ``duration`` seconds of DEM time is made of: one for a regular train (its record is
        periodic and repeated), as many seas of ``record_length`` as the storm needs for a spectrum (none of them
        repeated: :mod:`orchestrator.case.storm`)."""
        if self.spectrum == "regular":
            return 1
        return max(1, math.ceil(duration / self.record_period - REALISATION_TOLERANCE))


class StageWaves(Section):
    """One stage's changes to ``[waves]`` (a storm sequence); keys left out keep the ``[waves]`` value."""

    height: Positive | None = Field(None, description="this stage's wave height (default: waves.height)")
    period: Period | None = Field(None, description="this stage's wave period (default: waves.period)")
    theory: WaveTheory | None = Field(None, description="this stage's wave theory (default: waves.theory)")
    ramp_time: RampTime | None = Field(None, description="this stage's ramp time (default: waves.ramp_time)")

    def applied_to(self, waves: Waves) -> Waves:
        """``waves`` with this stage's changes."""
        return waves.model_copy(update=self.model_dump(exclude_none=True))


class Grade(Section):
    """One size of the mound's gradation: spheres of one radius."""

    radius: Positive = Field(description="sphere radius")
    count: Count = Field(description="number of stones of this radius")


class Mound(Section):
    """Trapezoidal rubble mound on a regular bed of particles."""

    toe: NonNegative = Field(description="x of the offshore toe; the mound, with the formwork it is built in, must stand "
                                         "clear of the wave maker's and the outlet's cells and of the sponge")
    height: Positive = Field(description="crest height above the bed top; the crest must stay submerged")
    crest_width: NonNegative = Field(description="crest width B_c")
    offshore_slope: Positive = Field(description="cot of the offshore slope angle (horizontal / vertical)")
    onshore_slope: Positive = Field(description="cot of the onshore slope angle")
    gradation: Annotated[list[Grade], Field(min_length=1, max_length=100)] = Field(
        description="the stones: a list of { radius, count }")
    bed_radius: Positive = Field(description="radius of the spheres of the fixed regular bed under the mound")
    bed_count: Annotated[int, Field(ge=0, le=1_000_000)] = Field(description="spheres of the bed (0: no bed)")
    bed_layers: Annotated[int, Field(gt=0, le=1000)] = Field(1, description="rows of the bed, each shifted by a radius")
    density: Annotated[float, Field(gt=0, le=30_000)] = Field(2650.0, description="particle (rock) density rho_p")
    porosity: Fraction = Field(description="porosity of the incipient mound (its rebuilt porosity is calibrated to it)")
    shape: Literal["sphere", "clump"] = Field(
        "sphere", description="the stones: spheres, or rigid clumps of 2-6 overlapping spheres of the table of "
                              "quarry-stone shapes (orchestrator.physics.shapes), each of its grade's mass")

    @property
    def trapezoid(self) -> Trapezoid:
        """The design cross-section on the bed top (orchestrator.case.geometry)."""
        return Trapezoid(toe=self.toe, height=self.height, crest_width=self.crest_width,
                         offshore_slope=self.offshore_slope, onshore_slope=self.onshore_slope, base=self.bed_top)

    @property
    def particle_count(self) -> int:
        return self.bed_count + sum(g.count for g in self.gradation)

    def check_place(self, flume: Flume) -> None:
        """Refuse a toe at which the mound, with the formwork it is built in (Trapezoid.reach), stands in the wave
        maker's or the absorbing outlet's end column of cells, or in the sponge: LIGGGHTS' box is the flume, so a
        formwork sphere outside it is lost, and stones in those cells would stand in the boundary's own flow."""
        offshore, onshore = self.trapezoid.reach(min(g.radius for g in self.gradation))
        lowest = flume.dx + offshore
        highest = flume.length - max(flume.sponge_length, flume.dx) - onshore - self.trapezoid.footprint
        if not lowest <= self.toe <= highest:
            into = ("the wave maker (the inlet's cells, x < flume.dx)" if self.toe < lowest else
                    f"the sponge or the outlet's cells (x > {flume.length - max(flume.sponge_length, flume.dx):.4g} m)")
            raise ValueError(
                f"mound.toe = {self.toe} m puts the mound into {into}: its footprint is {self.trapezoid.footprint:.4g} "
                f"m and the formwork it is built in reaches {offshore:.3g} m beyond its toe and {onshore:.3g} m beyond "
                f"its heel; mound.toe must lie in [{lowest:.4g}, {highest:.4g}] m"
                + ("" if lowest <= highest else " (an empty range: the flume is too short for this mound)"))

    @property
    def bed_length(self) -> float:
        """x extent of the regular bed: rows of ceil(bed_count / bed_layers) touching spheres, every
        other row shifted by one radius."""
        return 2 * self.bed_radius * math.ceil(self.bed_count / self.bed_layers) + self.bed_radius

    @property
    def bed_top(self) -> float:
        """z of the top of the regular bed (rows shifted by r stack sqrt(3) r apart)."""
        r = self.bed_radius
        return 2 * r + (self.bed_layers - 1) * math.sqrt(3) * r if self.bed_count else 0.0

    @property
    def radii(self) -> tuple[float, ...]:
        return (self.bed_radius, *(g.radius for g in self.gradation))


class Fluid(Section):
    """Water and air."""

    density: Annotated[float, Field(ge=500, le=2000)] = Field(1000.0, description="water density rho")
    viscosity: Annotated[float, Field(gt=0, le=1e-2)] = Field(1.0e-6, description="kinematic viscosity of water")
    air_density: Annotated[float, Field(gt=0, le=10)] = Field(1.0, description="air density")
    air_viscosity: Annotated[float, Field(gt=0, le=1e-2)] = Field(1.48e-5, description="kinematic viscosity of air")


LIFT_COEFFICIENT = 0.1
"""Default C_L of eq. 9: lift 0.2 x the drag (C_D = 0.5), inside the 0.1-0.85 lift/drag ratios measured
on spheres and stones on a rough bed (Aksoy 1973: ~0.1; Einstein & El-Samni 1949 and Chepil 1958:
0.4-0.85 with near-bed velocities) and at its low end because the drag velocity here is taken above the
stone's top (orchestrator.coupling.forces), where the velocity is higher than the near-bed ones those used."""


class Morison(Section):
    """Morison coefficients of eq. 7-9 (and C_M, C_D of the porous flow, eq. 2-5), and where a stone's
    flow is sampled: ``exposure`` (the flow above the mound surface for surface stones, the pore flow for
    buried ones, orchestrator.coupling.forces) or ``centre`` (the pore flow at every stone's centre)."""

    drag: Annotated[float, Field(gt=0, le=100)] = Field(0.5, description="drag coefficient C_D of a sphere (eq. 7; "
                                                                          "a clump's is a stone's, "
                                                                          "physics.shapes.STONE_DRAG times it; also "
                                                                          "the porous flow's, eq. 2-5)")
    inertia: Annotated[float, Field(ge=0, le=100)] = Field(1.5, description="inertia coefficient C_M (eq. 8; also the "
                                                                              "porous flow's)")
    lift: Annotated[float, Field(ge=0, le=100)] = Field(LIFT_COEFFICIENT, description="lift coefficient C_L (eq. 9), "
                                                                                     "on a stone's exposed part only")
    sampling: Literal["exposure", "centre"] = Field(
        "exposure", description="where a stone's flow is sampled: exposure (above the mound surface for surface "
                                "stones, the pore flow for buried ones) or centre (the pore flow at every centre)")
    reference_height: Annotated[float, Field(ge=0, le=10)] = Field(
        0.5, description="height above a surface stone's top where its flow is sampled, in stone diameters")
    turbulence: Literal["none", "rough-bed"] = Field(
        "none", description="rough-bed: near-bed velocity fluctuations of the measured rough-bed intensities on the "
                            "flow of surface stones, seeded from monte_carlo.seed (orchestrator.coupling.turbulence)")


class Porous(Section):
    """Resistance law of the porous mound in the wave model."""

    law: Literal["kim2008", "van-gent"] = Field(
        "van-gent", description="van-gent (van Gent 1995) or kim2008 (the paper's eq. 4-5, which depends on the cell "
                                "size; for cases/kim2008)")
    a: Annotated[float, Field(gt=0, le=1e5)] = Field(50.0, description="van Gent laminar coefficient alpha")
    b: Annotated[float, Field(gt=0, le=1e3)] = Field(2.0, description="van Gent turbulent coefficient beta")
    d50: Positive | None = Field(None, description="median stone size; default: mass-weighted mound diameter")


class Contact(Section):
    """Linear spring-dashpot contact with Coulomb friction (eq. 12-26)."""

    stiffness: Annotated[float, Field(gt=0, le=1e12)] = Field(1.0e4, description="mean normal stiffness K_n")
    stiffness_ratio: Annotated[float, Field(gt=0, le=10)] = Field(0.25, description="K_s / K_n")
    restitution: Annotated[float, Field(gt=0, le=1)] = Field(0.3, description="normal restitution from eta_n")
    friction_angle: Annotated[float, Field(gt=0, lt=90)] = Field(30.0, description="Coulomb friction angle "
                                                                                    "(tan of it: the friction coefficient)")
    rolling_friction: Annotated[float, Field(ge=0, le=10)] = Field(0.1, description="rolling-resistance coefficient "
                                                                                    "(LIGGGHTS' epsd2 model)")
    timestep: Positive | Literal["auto"] = Field(
        "auto", description=f"DEM time step; auto: {DEM_DT_AUTO:g} sqrt(m_min / k_max) of the mobile stones; above "
                            f"{DEM_DT_SAFETY:g} sqrt(m_min / k_max) is refused")


COEFFICIENTS = {"case": None, "constant": ("constant",), "random": ("random",), "both": ("constant", "random")}
"""What ``vofdem run --coefficients`` (a study's ``coefficients``) may ask for: the variants each runs ("case": the
constant one, and the random one when ``monte_carlo.enabled``)."""


class MonteCarlo(Section):
    """Random per-particle contact properties (eq. 31-32)."""

    enabled: bool = Field(False, description="also run the random-coefficient variant beside the constant one")
    stiffness_spread: Annotated[float, Field(ge=0, lt=1 / MONTE_CARLO_SIGMAS)] = Field(
        0.2, description="beta of eq. 32 for the stiffness: its standard deviation / mean")
    friction_spread: Annotated[float, Field(ge=0, lt=1 / MONTE_CARLO_SIGMAS)] = Field(
        0.1, description="beta of eq. 32 for the friction: its standard deviation / mean")
    classes: Annotated[int, Field(gt=0, le=256)] = Field(16, description="property classes (LIGGGHTS atom types) the "
                                                                         "random properties are drawn into")
    seed: Annotated[int, Field(ge=0, le=2**32 - 1)] = Field(2008, description="seed of the random properties and of "
                                                                              "the stones' order in the mound")
    shared_mound: bool = Field(
        False, description="the random variant starts from the constant variant's incipient mound (re-settled under "
                           "its own contacts) and shares its stage-1 wave run, as the paper's one incipient mound")

    def variants(self, coefficients: str) -> tuple[str, ...]:
        """The variants that ``--coefficients`` = ``coefficients`` runs (COEFFICIENTS); a random-coefficient variant
        only where this case enables Monte Carlo, so that what runs is what the case file says."""
        if coefficients not in COEFFICIENTS:
            raise ValueError(f"--coefficients = {coefficients!r}: allowed are {', '.join(COEFFICIENTS)}")
        chosen = COEFFICIENTS[coefficients] or (("constant", "random") if self.enabled else ("constant",))
        if "random" in chosen and not self.enabled:
            raise ValueError(f"--coefficients {coefficients}: the case has monte_carlo.enabled = false, so it defines "
                             "no random-coefficient variant; set monte_carlo.enabled = true (with its spreads) in the "
                             "case file, or run --coefficients constant")
        return chosen


Duration = Annotated[float, Field(gt=0, le=10_000)]
WaveCount = Annotated[float, Field(gt=0, le=100_000)]
RECORD_PERIODS = 4
"""Whole periods of full waves a wave run holds by default when the stages are counted in waves: the
record is one phase-averaged period that the DEM repeats (orchestrator.flow.field_export), so the wave run
is a few periods, whatever the storm's length."""


class Stages(Section):
    """The DEM stages of a variant, each after a wave run over the mound as the previous stage left it.

    A stage lasts ``duration`` seconds or ``number_of_waves`` wave periods (one value, or one per stage);
    the wave run computes only the record (``wave_duration``), which the DEM repeats. ``rebuild =
    "adaptive"``: the storm is the sum of the stages, and a new wave run starts whenever the mound has
    changed enough since its record was computed (max |dn| of the rebuilt porosity above
    ``porosity_tolerance`` or max |dz| of the profile above ``profile_tolerance`` D_n50), checked every
    ``check_interval`` waves. The DEM writes a LIGGGHTS restart every ``restart_interval`` output
    intervals: a killed stage resumes from the last one.
    """

    count: Annotated[int, Field(gt=0, le=1000)] = Field(1, description="number of stages (adaptive: of the storm's "
                                                                       "parts, whose lengths add up)")
    duration: Duration | list[Duration] | None = Field(None, description="DEM time per stage, one value or one per stage")
    number_of_waves: WaveCount | list[WaveCount] | None = Field(
        None, description="DEM time per stage in wave periods, one value or one per stage (instead of duration)")
    wave_duration: Duration | None = Field(None, description="simulated wave time; the field repeats past it")
    export_interval: Positive = Field(0.01, description="interval of the exported kinematics; must divide T (a "
                                                        "spectrum: record_length) into whole frames")
    output_interval: Positive = Field(0.1, description="interval of the DEM's particle outputs (the S(N) series' frames)")
    coupling_interval: Annotated[int, Field(gt=0, le=1_000_000)] = Field(100, description="DEM steps between two "
                                                                                          "updates of the wave forces")
    restart_interval: Annotated[int, Field(gt=0, le=1_000_000)] = Field(
        10, description="output intervals between the DEM's LIGGGHTS restarts (a killed stage resumes from the last)")
    rebuild: Literal["fixed", "adaptive"] = Field(
        "fixed", description="fixed: each stage's wave run over the mound as the stage began; adaptive: a new wave run "
                             "whenever the mound changed by more than the tolerances")
    porosity_tolerance: Annotated[float, Field(gt=0, le=1)] = Field(
        0.02, description="adaptive: max |dn| of the rebuilt porosity that starts a new wave run")
    profile_tolerance: Annotated[float, Field(gt=0, le=100)] = Field(
        0.5, description="adaptive: max |dz| of the mound profile, in D_n50, that starts a new wave run")
    check_interval: Annotated[float, Field(gt=0, le=100_000)] = Field(
        10.0, description="adaptive: waves between two checks of the mound's change")
    waves: list[StageWaves] = Field([], description="per-stage changes to [waves], none or one per stage")

    @model_validator(mode="after")
    def _one_length_per_stage(self) -> Stages:
        if (self.duration is None) == (self.number_of_waves is None):
            raise ValueError("give the stages' length as either duration (s) or number_of_waves, not "
                             + ("both" if self.duration is not None else "neither"))
        for name in ("duration", "number_of_waves"):
            value = getattr(self, name)
            if isinstance(value, list) and len(value) != self.count:
                raise ValueError(f"{name} has {len(value)} values but count = {self.count}")
        if self.waves and len(self.waves) != self.count:
            raise ValueError(f"waves has {len(self.waves)} entries but count = {self.count} "
                             "(give none or one per stage)")
        if self.waves and self.rebuild == "adaptive":
            raise ValueError("rebuild = \"adaptive\" runs one wave condition in as many stages as the mound asks "
                             "for: per-stage [[stages.waves]] are for fixed stages")
        return self

    @property
    def lengths(self) -> tuple[float, ...]:
        """Each stage's length as given: seconds (``duration``) or waves (``number_of_waves``)."""
        value = self.duration if self.duration is not None else self.number_of_waves
        return tuple(float(v) for v in (value if isinstance(value, list) else [value] * self.count))


RANK_KEYS = ("openfoam_ranks", "paired_openfoam_ranks", "liggghts_ranks")
"""``[resources]`` keys that are MPI ranks of one solver process: each at most the cores a run may use."""


class Resources(Section):
    """Processes per solver, and the limits on what a run may cost (estimated at validate, before
    anything runs; raise them for a bigger machine)."""

    openfoam_ranks: Annotated[int, Field(gt=0, le=1024)] = Field(1, description="MPI ranks of a wave run")
    paired_openfoam_ranks: Annotated[int, Field(gt=0, le=1024)] | None = Field(
        None, description="ranks of each variant's own wave run where both variants run one at the same stage "
        "(Monte Carlo on; with side_by_side they run at once; default: openfoam_ranks)")
    liggghts_ranks: Annotated[int, Field(gt=0, le=1024)] = Field(1, description="MPI ranks of a DEM run")
    memory_limit: Annotated[float, Field(gt=0, le=1e5)] = Field(8.0, description="GB of memory a run may use")
    disk_limit: Annotated[float, Field(gt=0, le=1e6)] = Field(20.0, description="GB a run folder may fill")
    hours_limit: Annotated[float, Field(gt=0, le=1e5)] = Field(48.0, description="estimated computing hours")
    side_by_side: bool = Field(False, description="run the constant and random variants' independent steps at "
                               "the same time whenever their ranks fit in the cores")
    cores: Annotated[int, Field(gt=0, le=1024)] | None = Field(
        None, description="cores the run may use at once (default: all of this machine's)")

    @property
    def core_budget(self) -> int:
        return self.cores or os.cpu_count() or 1

    @model_validator(mode="after")
    def _ranks_within_cores(self) -> Resources:
        machine = os.cpu_count() or 1
        if self.cores is not None and self.cores > machine:
            raise ValueError(f"cores = {self.cores} is more than the {machine} cores of this machine")
        for name in RANK_KEYS:
            if (getattr(self, name) or 0) > self.core_budget:
                where = f"resources.cores = {self.cores}" if self.cores else f"the {machine} cores of this machine"
                raise ValueError(f"{name} = {getattr(self, name)} is more than {where} "
                                 "(oversubscribed ranks run slower than fewer ranks)")
        return self


UNITS = {
    "flume.length": "m", "flume.height": "m", "flume.depth": "m", "flume.dx": "m", "flume.dz": "m",
    "flume.thickness": "m", "flume.sponge_length": "m",
    "waves.height": "m", "waves.period": "s", "waves.ramp_time": "s", "waves.record_length": "s",
    "stages.waves.height": "m", "stages.waves.period": "s", "stages.waves.ramp_time": "s",
    "mound.toe": "m", "mound.height": "m", "mound.crest_width": "m", "mound.bed_radius": "m",
    "mound.density": "kg/m^3", "fluid.density": "kg/m^3", "fluid.viscosity": "m^2/s",
    "fluid.air_density": "kg/m^3", "fluid.air_viscosity": "m^2/s", "porous.d50": "m",
    "contact.stiffness": "N/m", "contact.friction_angle": "deg", "contact.timestep": "s",
    "stages.duration": "s", "stages.wave_duration": "s", "stages.export_interval": "s",
    "stages.output_interval": "s", "stages.coupling_interval": "steps", "stages.number_of_waves": "waves",
    "stages.restart_interval": "outputs", "stages.profile_tolerance": "D_n50", "stages.check_interval": "waves",
    "mound.gradation.radius": "m", "morison.reference_height": "stone diameters", "resources.memory_limit": "GB",
    "resources.disk_limit": "GB", "resources.hours_limit": "h",
}
"""Units of the case keys that have one (the reference page of the case keys shows them); other keys are
dimensionless."""


def unit_of(key: str) -> str:
    """The unit of a dotted case key; list indices are ignored (``stages.waves.1.height``: m)."""
    return UNITS.get(".".join(p for p in key.split(".") if not p.isdigit()), "-")
