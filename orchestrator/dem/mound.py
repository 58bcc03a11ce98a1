"""The incipient mound (paper §4.1): a regular bed, the gradation dropped onto it in water, settled, shaped.

1. Bed: ``mound.bed_count`` spheres of ``bed_radius`` in ``bed_layers`` touching rows (each row
   shifted by r over the one below), centred under the mound and held fixed (bed-bed contacts skipped).
2. Formwork: a temporary wall of fixed spheres (the gradation's smallest radius, half a radius apart)
   just outside the design slopes (:attr:`~orchestrator.case.sections.Mound.trapezoid`), continued
   vertically above the crest edges, so that the stones settle into the design cross-section
   instead of running out beyond the toes (without it, built slopes came out 1:2.8 for a designed
   1:2 and crests short of stones).
3. Gradation: the stones in random order (seed ``monte_carlo.seed``) in loose rows filling the design
   trapezoid from the bed up (continuing above the crest, crest-wide, if there are more stones than
   room), each row's slack spread over its gaps so that its end stones touch both slopes (rows packed
   from the offshore end left a void along the onshore slope, the stones too few to close it:
   kim2008 placed 1:1.84 for 1:1.5, with the slack spread 1:1.52), then released at rest: free
   fall in still water under their buoyant weight with drag, frictionless (``PLACING_FRICTION``, no
   rolling resistance) so that they pack out to the formwork and level off (with the calibrated
   contacts of cases/kim2008, 55 deg friction, a rough drop left a wedge void along the offshore
   slope: built 1:2.45 for 1:2; of cases/stability's mounds in different stone orders placed at 0,
   5 and 15 deg, 2 of 24, 4 of 24 and 3 of 10 missed +-10 % once released, their slopes scattering
   by 4.5, 5.5 and 6 %).
4. Settled until the mean kinetic energy per stone is below that of the mean stone at
   ``SETTLED_SPEED`` (or ``SETTLE_MAX_TIME``), with the largest stable DEM step of the case
   (steps 5e-5 .. 5e-4 s gave the same pile).
5. Shaped: the formwork is taken away with the stones whose centre lies above the design surface,
   and the rest settles again with the case's contacts (the slopes stand if the stones' angle of repose, set by the friction
   and rolling resistance, see ``vofdem calibrate``, exceeds the slope angles). Its ``final.npz`` +
   ``final.restart`` start the first wave stage.
6. Placed again (:func:`build_mound`, up to BUILD_ATTEMPTS, the stones in a fresh order) when the
   released mound misses its design, as a builder reshapes a slope out of tolerance.

The built mound is measured as the report measures it (:func:`measure`: the outline a profiler with
a foot of one D_n50 records, slopes fitted between 20 % and 80 % of its height). mound_report.json
records the crest height and the slopes against the design, ``within_design`` (crest within
+-CREST_TOLERANCE D_n50, slopes within +-SLOPE_TOLERANCE of their design cot), the slopes as placed
in the formwork (a slope placed within tolerance that misses once released is steeper than the
contacts hold; ``design_misses`` says so), every attempt, and the sampled contact properties against
theirs (``properties.ContactClasses.report``).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from orchestrator.case.config import Case
from orchestrator.case.sections import Mound
from orchestrator.coupling.forces import inertial_density, volume
from orchestrator.coupling.particles import FLAG_FIXED, FLAG_MOUND, ParticleState
from orchestrator.coupling.bodies import LONE, Bodies, bodies_path
from orchestrator.coupling.profile import crest_height, mound_dn50, mound_stones, state_profile
from orchestrator.dem import clumps
from orchestrator.dem.job import (
    DemResult, case_domain, case_forcing, case_tables, check_timestep, prepare_job,
    run_job,
)
from orchestrator.dem.placement import formwork, regular_bed, stone_rows
from orchestrator.dem.properties import contact_classes
from orchestrator.runtime.strict_json import strict

SETTLED_SPEED = 2e-3
"""m/s: the pile counts as settled when its mean kinetic energy is that of the mean stone at this speed."""
SETTLE_MAX_TIME = 4.0
"""s of simulated settling at most (per settling run)."""
SETTLE_MIN_TIME = 0.3
"""s of settling before the kinetic energy is trusted (the stones start at rest)."""
PLACING_FRICTION = 0.0
"""deg: friction angle of the stones while they fall into the formwork (no rolling resistance then)."""
SLOPE_BAND = (0.2, 0.8)
"""Slopes are fitted to the profile between these fractions of the built crest height (:func:`measure`)."""
SLOPE_TOLERANCE = 0.10
"""Built slope (cot) within this fraction of the design's."""
CREST_TOLERANCE = 1.0
"""Built crest height within this many D_n50 of the design's."""
BUILD_ATTEMPTS = 3
"""Placements :func:`build_mound` tries at most (each a fresh stone order) for a mound within its design."""
ATTEMPT_KEYS = ("attempt", "crest_height", "offshore_slope", "onshore_slope", "placed_crest_height",
                "placed_offshore_slope", "placed_onshore_slope", "within_design")
"""What mound_report.json's ``tried`` records of each attempt."""


@dataclass(frozen=True)
class MoundReport:
    """The built mound against its design: heights in m above the bed top, slopes as cot(angle)."""

    crest_height: float
    target_height: float
    crest_error: float
    offshore_slope: float
    onshore_slope: float
    target_offshore_slope: float
    target_onshore_slope: float
    offshore_slope_error: float  # relative: built / design - 1
    onshore_slope_error: float
    dn50: float
    within_design: bool  # crest within CREST_TOLERANCE D_n50 and both slopes within SLOPE_TOLERANCE
    stones_placed: int
    stones_trimmed: int
    bed_particles: int
    formwork_particles: int
    lost: int
    settle_seconds: float
    dt: float
    largest_radius: float
    kinetic_energy: float  # mean per stone at the end (J)
    settled: bool  # both settling runs ended below the kinetic-energy threshold (not at SETTLE_MAX_TIME)
    placed_crest_height: float  # as placed in the formwork, before its release (nan: not placed here)
    placed_offshore_slope: float  # cot
    placed_onshore_slope: float
    attempt: int  # which placement this is (build_mound)
    attempts: int  # how many were tried

    @property
    def fills_design(self) -> bool:
        """The stones filled the design up to its crest (within tolerance) as placed, or were not placed here."""
        return not abs(self.placed_crest_height - self.target_height) > CREST_TOLERANCE * self.dn50

    def design_miss(self) -> float:
        """The largest of |crest error| / its tolerance and |slope error| / its tolerance (<= 1: within design)."""
        ratios = (abs(self.crest_error) / (CREST_TOLERANCE * self.dn50),
                  abs(self.offshore_slope_error) / SLOPE_TOLERANCE, abs(self.onshore_slope_error) / SLOPE_TOLERANCE)
        return max(r if math.isfinite(r) else math.inf for r in ratios)

    def design_misses(self) -> list[str]:
        """What misses the design, in words (empty when ``within_design``), and for a slope, whether it
        was placed so and slumped when released (a slope steeper than the contacts hold) or not."""
        misses = []
        if not abs(self.crest_error) <= CREST_TOLERANCE * self.dn50:
            misses.append(f"crest {self.crest_height:.4f} m vs design {self.target_height:.4f} m "
                          f"({self.crest_error / self.dn50:+.2f} D_n50, allowed +-{CREST_TOLERANCE:g})"
                          + ("" if self.fills_design else f": {self.placed_crest_height:.4f} m already as placed "
                             "in the formwork, the stones are too few to fill the design"))
        for side in ("offshore", "onshore"):
            error, design = getattr(self, f"{side}_slope_error"), getattr(self, f"target_{side}_slope")
            if abs(error) <= SLOPE_TOLERANCE:
                continue
            miss = (f"{side} slope 1:{getattr(self, f'{side}_slope'):.3g} vs design 1:{design:.3g} "
                    f"({100 * error:+.0f} %, allowed +-{100 * SLOPE_TOLERANCE:.0f} %)")
            placed = getattr(self, f"placed_{side}_slope")
            if abs(placed / design - 1) <= SLOPE_TOLERANCE:
                miss += (f": placed at 1:{placed:.3g} in the formwork, it slumped when released "
                         "(steeper than these contacts hold)")
            elif math.isfinite(placed):
                miss += f": 1:{placed:.3g} already as placed in the formwork"
            if self.attempts > 1:
                miss += f" (the best of {self.attempts} placements)"
            misses.append(miss)
        return misses


def slope_fit(x: np.ndarray, h: np.ndarray, band: tuple[float, float]) -> float:
    """cot of the straight line fitted to the profile points with band[0] < h < band[1] (nan if < 2 points)."""
    sel = (h > band[0]) & (h < band[1])
    if np.count_nonzero(sel) < 2:
        return math.nan
    rise = np.polyfit(x[sel], h[sel], 1)[0]
    return 1.0 / abs(rise) if rise != 0 else math.inf


def measure(state: ParticleState, mound: Mound, bodies: Bodies | None = None) -> tuple[float, float, float]:
    """(crest height above the bed top, offshore and onshore slope as cot) of the built mound (of clumps ``bodies``).

    What a profiler with a foot of one D_n50 records (:func:`orchestrator.coupling.profile.state_profile`,
    the metrics' profile): the outline of the stone tops, with the narrow dips between stones bridged.
    Crest as :func:`~orchestrator.coupling.profile.crest_height` (mean over the design crest). Each slope
    is the least-squares line z(x) (:func:`slope_fit`) through the outline's points, a quarter of the
    smallest radius apart, that lie between SLOPE_BAND (20 % and 80 %) of the measured crest height on
    its side of the design crest: the toe, where the lowest stones cannot fill the acute corner, and
    the crest edge, rounded by the stones there, are left out, and the band is the outline's own rise,
    not the design's, so that a crest within tolerance but lower does not bring its edge into the fit
    (with the design's, the outlines of exactly laid 0.22 m mounds of 3 cm stones came out 2 % flat).
    The outline, not a line through a few stone tops (on a mound 4-7 stones high, 3-6 points per slope,
    each off the mean line by up to a radius), and z on x with every point weighted alike: on outlines
    of stones laid along a straight slope, with their centres scattered by 0.3 r about it, this fit
    recovers the slope to within 1 % on average (3 % scatter); fits of x on z (the outline's first or
    last crossing of each height) and orthogonal regression did no better.
    """
    trapezoid = mound.trapezoid
    radii = mound_stones(state).radius
    # Wide enough to hold a slope that came out twice as flat as designed.
    margin = max(3 * float(radii.max()), trapezoid.height * max(trapezoid.offshore_slope, trapezoid.onshore_slope))
    x_grid = trapezoid.grid(spacing=float(radii.min()) / 4, margin=margin)
    z = state_profile(state, trapezoid, x_grid, bodies)
    h = z - trapezoid.base
    crest = crest_height(x_grid, z, trapezoid)
    band = (SLOPE_BAND[0] * crest, SLOPE_BAND[1] * crest)
    offshore, onshore = x_grid < trapezoid.crest_start, x_grid > trapezoid.crest_end
    return crest, slope_fit(x_grid[offshore], h[offshore], band), slope_fit(x_grid[onshore], h[onshore], band)


def stone_radii(case: Case, attempt: int = 1) -> np.ndarray:
    """The gradation's radii in the order the stones are placed (random, seed ``monte_carlo.seed``; a
    fresh order for each further ``attempt`` of :func:`build_mound`)."""
    assert case.mound is not None
    rng = np.random.default_rng(case.monte_carlo.seed if attempt == 1 else [case.monte_carlo.seed, attempt])
    return rng.permutation(np.concatenate([np.full(g.count, g.radius) for g in case.mound.gradation]))


def initial_state(case: Case, attempt: int = 1) -> tuple[ParticleState, dict[str, np.ndarray]]:
    """Bed, then formwork (both fixed, ids first), then the stones in rows (in the order of ``attempt``,
    :func:`stone_radii`), with their contact classes."""
    radii = stone_radii(case, attempt)
    return _placed(case, radii, radii, float(radii.min()))


def initial_clumps(case: Case, attempt: int = 1) -> tuple[ParticleState, dict[str, np.ndarray], Bodies]:
    """:func:`initial_state` with each stone a clump (``mound.shape = "clump"``, :mod:`orchestrator.dem.clumps`) in
    the rows by the circle that holds it, the formwork of the clumps' smallest spheres; and the clumps' bodies."""
    radii = stone_radii(case, attempt)
    rng = np.random.default_rng([case.monte_carlo.seed, attempt, clumps.SHAPE_KEY])
    drawn = clumps.drawn_clumps(radii, rng)
    spheres = np.array([clumps.reach(c) for c in drawn])
    placed, classes = _placed(case, spheres, radii, min(float(c[1].min()) for c in drawn))
    fixed = ParticleState(*(getattr(placed, k)[:placed.fixed_count] for k in ("id", "x", "v", "omega", "radius",
                                                                              "type", "flag")))
    state, bodies = clumps.clump_state(fixed, drawn, placed.x[placed.fixed_count:], placed.type[placed.fixed_count:] - 1)
    return state, classes, bodies


def _placed(case: Case, spheres: np.ndarray, radii: np.ndarray, r_min: float) -> tuple[ParticleState,
                                                                                        dict[str, np.ndarray]]:
    """Bed, formwork of spheres of ``r_min``, and the stones of ``radii`` in rows by the circles of ``spheres`` that
    hold them, with contact classes drawn per stone."""
    mound = case.mound
    assert mound is not None
    bed = regular_bed(mound, case.flume.length)
    stones = stone_rows(mound, spheres)
    r_max = float(spheres.max())
    wall = formwork(mound.trapezoid, r_min, r_max, float(stones[:, 2].max()) + r_max)
    x = np.vstack([bed, wall, stones])
    n = x.shape[0]
    fixed = bed.shape[0] + wall.shape[0]
    classes = contact_classes(case.contact, case.monte_carlo, n)
    flag = np.concatenate([np.full(fixed, FLAG_FIXED), np.full(radii.size, FLAG_MOUND)])
    radius = np.concatenate([np.full(bed.shape[0], mound.bed_radius), np.full(wall.shape[0], r_min), radii])
    state = ParticleState(np.arange(1, n + 1), x, np.zeros((n, 3)), np.zeros((n, 3)), radius,
                          (classes.klass + 1).astype(np.int32), flag)
    return state, {"class_stiffness": classes.class_stiffness, "class_friction_angle": classes.class_friction_angle}


def trim(state: ParticleState, mound: Mound, fixed_kept: int | None = None,
         bodies: Bodies | None = None) -> tuple[ParticleState, Bodies | None]:
    """The state without the stones whose centre (a clump's of ``bodies``: its centre of mass, the clump going whole)
    lies above the design surface; ids renumbered, at rest; and the bodies of the clumps kept.

    ``fixed_kept``: keep only the first that many fixed particles (the bed: the formwork goes).
    """
    trapezoid = mound.trapezoid
    centre = state.x[:, ::2] if bodies is None else bodies.stone_centres(state.x[:, ::2])
    above = (state.flag == FLAG_MOUND) & (centre[:, 1] - trapezoid.base > trapezoid.surface(centre[:, 0]))
    keep = ~above
    if fixed_kept is not None:
        keep &= (state.flag != FLAG_FIXED) | (np.arange(state.count) < fixed_kept)
    n = int(np.count_nonzero(keep))
    kept = ParticleState(np.arange(1, n + 1), state.x[keep], np.zeros((n, 3)), np.zeros((n, 3)), state.radius[keep],
                         state.type[keep], state.flag[keep], 0.0)
    return kept, None if bodies is None else bodies.subset(keep)


def settle(case: Case, state: ParticleState, classes: dict[str, np.ndarray], folder: Path, label: str,
           show_progress: bool = True, bodies: Bodies | None = None) -> DemResult:
    """Let ``state`` settle in still water (the case's contacts, its largest stable step) until at rest; ``bodies``:
    its clumps, each moved as one rigid body."""
    mound = case.mound
    assert mound is not None
    tables = case_tables(case, classes)
    dt = case.dem_timestep_limit
    check_timestep(dt, state, tables, mound.density, field="dem_timestep_limit (mound settling)", bodies=bodies)
    forcing = case_forcing(case, None)
    if bodies is not None:
        folder.mkdir(parents=True, exist_ok=True)
        clumps_file = bodies_path(folder / "initial.npz")
        bodies.save(clumps_file)
        forcing = forcing.model_copy(update={"bodies": str(clumps_file), "sampling": "centre"})
    stones = state.flag == FLAG_MOUND
    # The mass LIGGGHTS moves (added mass included), as in the child's kinetic energy.
    mean_mass = float(np.mean(inertial_density(forcing.rho_p, forcing.rho, forcing.c_m)
                              * volume(state.radius[stones])))
    job = prepare_job(folder, state, tables, case_domain(case, state), dt=dt, duration=SETTLE_MAX_TIME,
                      forcing=forcing, coupling_interval=case.stages.coupling_interval,
                      output_interval=case.stages.output_interval, rolling=case.contact.rolling_friction > 0,
                      ke_per_particle=0.5 * mean_mass * SETTLED_SPEED**2, min_duration=SETTLE_MIN_TIME, extra=classes)
    return run_job(job, folder, ranks=case.resources.liggghts_ranks, label=label, show_progress=show_progress)


def build_mound(case: Case, run_dir: Path, attempts: int = BUILD_ATTEMPTS,
                show_progress: bool = True) -> tuple[Path, MoundReport]:
    """Build the incipient mound of ``case`` in ``run_dir``.

    A mound a few stones high stands or loses its shape by single stones: one that rolls to the toe, or
    a wedge of surface stones easing outward when the formwork goes, move a slope fit by 10-20 %
    (cases/stability in 24 stone orders: 2 builds missed +-10 %, 22 came within it). So, as a builder reshapes a
    slope that is out of tolerance, a released mound that misses its design is placed again with the
    stones in a fresh order (``run_dir/attempt-K``, up to ``attempts``, the first in ``run_dir``
    itself), unless its stones were too few to fill the design up to the crest as placed (no order
    of them does); the first within design is kept, else the one that misses least. mound_report.json
    records every attempt. A slope the case's contacts cannot hold misses in every attempt, and its
    ``design_misses`` say that it stood in the formwork and slumped when released.

    Returns the path of the kept mound's ``final.npz`` (its ``final.restart`` beside it: the start of
    :func:`orchestrator.dem.job.run_dem_stage`) and its report (also written to mound_report.json).
    """
    if case.mound is None:
        raise ValueError("case has no [mound] section: nothing to build")
    if attempts < 1:
        raise ValueError(f"attempts = {attempts}: at least one placement is needed")
    wall0 = time.perf_counter()
    tried: list[tuple[Path, MoundReport, int]] = []
    for attempt in range(1, attempts + 1):
        tried.append(_place(case, run_dir if attempt == 1 else run_dir / f"attempt-{attempt}", attempt, show_progress))
        # Stones too few to fill the design: no other order of them does.
        if tried[-1][1].within_design or not tried[-1][1].fills_design:
            break
    final, report, sampled = min(tried, key=lambda built: built[1].design_miss())
    report = replace(report, attempts=len(tried), settle_seconds=time.perf_counter() - wall0)
    _write_report(case, report, run_dir, sampled, tried=[{"folder": str(path.parent.parent.relative_to(run_dir)),
                                                          **{k: getattr(r, k) for k in ATTEMPT_KEYS}}
                                                         for path, r, _ in tried])
    return final, report


def _place(case: Case, folder: Path, attempt: int, show_progress: bool) -> tuple[Path, MoundReport, int]:
    """One placement (steps 1-5 of the module docstring) in ``folder``: the mound's ``final.npz``, its
    report and how many particles its contact classes were drawn for."""
    mound = case.mound
    assert mound is not None
    wall0 = time.perf_counter()
    bodies = None
    if mound.shape == "clump":
        state, classes, bodies = initial_clumps(case, attempt)
    else:
        state, classes = initial_state(case, attempt)
    # Placed frictionless, so that the stones fill the formwork out to the slopes; a rough
    # drop leaves a wedge along each slope where the compacting rows pull away from it.
    placing = case.model_copy(update={"contact": case.contact.model_copy(update={"rolling_friction": 0.0})})
    smooth = {**classes, "class_friction_angle": np.full_like(classes["class_friction_angle"], PLACING_FRICTION)}
    which = "" if attempt == 1 else f" (attempt {attempt})"
    drop = settle(placing, state, smooth, folder / "drop", f"mound: free fall into the formwork{which}", show_progress,
                  bodies)
    dropped = ParticleState.load(drop.final_state)
    shaped, shaped_bodies = trim(dropped, mound, mound.bed_count, bodies)
    # The outline as placed, before the formwork goes (the bed and the stones are what is measured).
    placed_crest, placed_off, placed_on = measure(shaped, mound, shaped_bodies)
    final = settle(case, shaped, classes, folder / "shaped", f"mound: settling without the formwork{which}",
                   show_progress, shaped_bodies)
    formwork_count = state.fixed_count - mound.bed_count
    if bodies is not None and shaped_bodies is not None:
        placed, trimmed = bodies.count, bodies.count - shaped_bodies.count
    else:
        placed, trimmed = int(np.count_nonzero(state.flag == FLAG_MOUND)), (dropped.count - formwork_count) - shaped.count
    report = _report(case, final, stones_placed=placed, stones_trimmed=trimmed,
                     formwork_particles=formwork_count, lost=(state.count - dropped.count),
                     settle_seconds=time.perf_counter() - wall0, settled=drop.settled, placed_crest_height=placed_crest,
                     placed_offshore_slope=placed_off, placed_onshore_slope=placed_on, attempt=attempt)
    return folder / "shaped" / "final.npz", report, state.count


def share_mound(case: Case, source: Path, run_dir: Path, show_progress: bool = True) -> tuple[Path, MoundReport]:
    """The incipient mound ``source`` (a ``final.npz`` built for another variant of the case) with ``case``'s
    own contact classes (the random coefficients drawn for its particles), settled under them in ``run_dir``.

    What the paper did: one incipient mound for both variants. The geometry is the other variant's; the
    contacts, overlapping by what the other stiffnesses left, come to rest under these (a shift of the
    order of the overlaps, micrometres, far below a stone: the porosity rebuilt from it is the other
    variant's to within that, so their first wave run may be shared too, orchestrator.pipeline.stages). A mound
    of clumps keeps its clumps, each drawing one class.
    """
    wall0 = time.perf_counter()
    built, bodies = ParticleState.load(source), Bodies.beside(source)
    if bodies is None:
        drawn = contact_classes(case.contact, case.monte_carlo, built.count)
        klass = drawn.klass
    else:
        lone = bodies.body == LONE
        drawn = contact_classes(case.contact, case.monte_carlo, int(lone.sum()) + bodies.count)
        klass = np.where(lone, drawn.klass[np.cumsum(lone) - 1], drawn.klass[lone.sum() + np.maximum(bodies.body, 0)])
    classes = {"class_stiffness": drawn.class_stiffness, "class_friction_angle": drawn.class_friction_angle}
    state = replace(built, v=np.zeros_like(built.v), omega=np.zeros_like(built.omega),
                    type=(klass + 1).astype(np.int32), t=0.0)
    final = settle(case, state, classes, run_dir / "shaped", "mound: the shared mound under its own contacts",
                   show_progress, bodies)
    stones = int(np.count_nonzero(state.flag == FLAG_MOUND))
    report = _report(case, final, stones_placed=stones, stones_trimmed=0, formwork_particles=0, lost=0,
                     settle_seconds=time.perf_counter() - wall0, settled=True, placed_crest_height=math.nan,
                     placed_offshore_slope=math.nan, placed_onshore_slope=math.nan, attempt=1)
    _write_report(case, report, run_dir, built.count)
    return run_dir / "shaped" / "final.npz", report


def _report(case: Case, final: DemResult, *, lost: int, settled: bool, **counts: float) -> MoundReport:
    """The built mound (the last settling run ``final``) against its design; ``lost`` before that run,
    ``settled`` the runs before it."""
    mound = case.mound
    assert mound is not None
    built = ParticleState.load(final.final_state)
    start = ParticleState.load(final.folder / "initial.npz")
    bodies = Bodies.beside(final.final_state)
    crest, off, on = measure(built, mound, bodies)
    report = MoundReport(crest_height=crest, target_height=mound.height, crest_error=crest - mound.height,
                         offshore_slope=off, onshore_slope=on, target_offshore_slope=mound.offshore_slope,
                         target_onshore_slope=mound.onshore_slope,
                         offshore_slope_error=off / mound.offshore_slope - 1,
                         onshore_slope_error=on / mound.onshore_slope - 1,
                         dn50=mound_dn50(built, bodies), within_design=False,
                         bed_particles=mound.bed_count, lost=lost + (start.count - built.count),
                         dt=case.dem_timestep_limit, largest_radius=max(g.radius for g in mound.gradation),
                         kinetic_energy=final.kinetic_energy, settled=settled and final.settled, attempts=1, **counts)
    return replace(report, within_design=not report.design_misses())


def _write_report(case: Case, report: MoundReport, run_dir: Path, sampled: int,
                  tried: list[dict] | None = None) -> None:
    """mound_report.json: ``report``, its misses in words, the contact classes drawn for ``sampled``
    particles against their targets and, for a built mound, every attempt (``tried``)."""
    # The same seed and count give the same classes as the mound's: their report, sampled vs target.
    drawn = contact_classes(case.contact, case.monte_carlo, sampled).report(case.contact, case.monte_carlo)
    document = {**asdict(report), "design_misses": report.design_misses(), "contact_properties": drawn,
                **({"tried": tried} if tried is not None else {})}
    (run_dir / "mound_report.json").write_text(json.dumps(strict(document), indent=2, allow_nan=False))
