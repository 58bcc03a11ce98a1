"""``vofdem calibrate``: contact coefficients from the angle of repose of a pile of the case's stones.

Kim & Kim (2008) chose their contact coefficients "by trial and error". Here the trials are short
real LIGGGHTS runs, and an optimiser picks the rolling resistance (and, if asked, the friction
angle) whose pile stands at the angle of repose of the stone (quarry stone: about 40 degrees):

1. Pile: ``PILE_STONES`` stones drawn from the case's gradation (its proportions, its seed), built
   by the mound builder itself (:func:`orchestrator.dem.mound.build_mound`) as a steep trapezoid (flanks
   1:``PILE_SLOPE``, 63 deg) on a regular fixed bed of the case's bed spheres: dropped in still water
   into the formwork, settled, the formwork taken away, settled again. The flanks slump to the
   steepest slope these stones hold, which is what decides whether a designed mound stands.
2. Measured on the settled pile, on the profile a profiler with a foot of one D_n50 records
   (:func:`orchestrator.coupling.profile.state_profile`): the angle of repose beta, the mean of both
   flanks' angles of a triangle fitted to the profile (:func:`triangle_fit`); and the packing,
   the areal solid fraction (eq. P1 of :mod:`orchestrator.coupling.porosity`) of a core box of the pile
   (``CORE_WIDTH`` x ``CORE_HEIGHT`` of its height, on the bed top, under its peak).
3. Optimiser: over the rolling resistance mu_r alone, bounded Brent
   (``scipy.optimize.minimize_scalar``) on (beta - beta_target)^2; with ``friction``, Nelder-Mead
   over (mu_r, friction angle) on ((beta - beta_target) / 1 deg)^2, plus ((packing - p_target) / 0.01)^2
   when a packing p_target is asked for. Spheres roll where angular stones lock: with the friction
   angle of cases/kim2008 (30 deg) its stones' piles stood at 30 deg with mu_r = 0.5 and 33 deg
   with mu_r = 1, which is what ``friction`` is for (38-40 deg took mu_r ~ 1 and a friction angle
   ~ 45 deg). One pile's flanks scatter by several degrees (the collapse is
   chaotic), hence the PILES_PER_TRIAL piles averaged per trial. The best trial is the one of least
   misfit; it is reported as failed when its angle misses the target by more than ANGLE_TOLERANCE.

Round stones cannot match both an angle of repose and the threshold of motion with one coefficient:
the rolling resistance that makes a pile of spheres stand at 40 deg (mu_r ~ 0.9) makes a surface stone
resting on two of its own size hold against 1.33 sqrt(2 g Delta D_n50), past Izbash's band for embedded
stone (C = 1.20); the damage of a mound under waves follows the threshold. With ``threshold`` (an Izbash
coefficient C) and round stones, the rolling resistance is set from the threshold instead, by the moment balance of that
surface stone (:func:`orchestrator.coupling.forces.rolling_resistance_for_threshold`, checked against the DEM by
``vofdem verify incipient-motion``), and the friction angle alone is fitted to the angle of repose
(bounded Brent; friction hardly changes a rolling threshold). The pile then stands as steep as such
stones can; the report says how far that is from the target.

A mound of clumps (``mound.shape = "clump"``) with ``threshold`` is fitted to both targets at once: Nelder-Mead over
(mu_r, friction angle) on ((beta - beta_target) / 1 deg)^2 + ((C - C_target) / THRESHOLD_SCALE)^2, C measured in
every trial as ``vofdem verify clump-incipient-motion`` measures it, on the case's clump of D_n50 resting on a row of
its bed spheres, with the trial's coefficients, the case's Morison forcing and its near-bed turbulence if it has
any (:func:`clump_threshold_coefficient`). The report says how close it came to each.

The calibrated values are written into a new case file (the input with its ``[contact]`` updated
and the trials in a comment); the input is never overwritten.
"""

from __future__ import annotations

import math
import tempfile
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import tomli_w
from scipy.optimize import least_squares, minimize, minimize_scalar

from orchestrator.case.config import Case, parse_case
from orchestrator.coupling import forces
from orchestrator.coupling.particles import FLAG_MOUND, ParticleState
from orchestrator.coupling.bodies import Bodies
from orchestrator.coupling.cell_areas import solid_fraction, union_cell_areas
from orchestrator.coupling.profile import mound_stones, nominal_diameter, state_profile
from orchestrator.dem.job import clump_drag, reference_reduced_mass, turbulence_seed
from orchestrator.dem.mound import build_mound, stone_radii
from orchestrator.dem.properties import pair_tables
from orchestrator.dem.threshold import Pocket, clump_threshold
from orchestrator.dem.placement import stone_rows
from orchestrator.flow.mesh import FlumeGrid
from orchestrator.physics.relations import NOMINAL_PER_DIAMETER

PILE_STONES = 240
"""Stones in a trial pile, in the proportions of the case's gradation."""
PILE_SLOPE = 0.5
"""cot of the initial flanks (63 deg): steeper than any angle of repose sought, so the pile slumps to it."""
PILE_CREST = 4
"""Crest of the initial pile, in largest stone diameters."""
RUNOUT = 4.0
"""The bed is this many times the initial pile's height + crest long (a 15 deg pile fits on it)."""
CORE_WIDTH, CORE_HEIGHT = 0.6, 0.5
"""The packing's box: this width and height, in pile heights, centred under the peak (inside any pile below 59 deg)."""
PILES_PER_TRIAL = 3
"""Piles (seeds) averaged per trial: one pile's flank angles scatter by +-5 deg (measured on cases/kim2008's stones)."""
FIT_FLOOR = 0.1
"""The triangle is fitted to the profile above this fraction of the pile's peak (stones run out beyond)."""
ROLLING_BOUNDS = (0.0, 2.0)
FRICTION_BOUNDS = (10.0, 60.0)
FRICTION_STEP = 15.0
"""deg: the friction angle's side of Nelder-Mead's first simplex (downwards where upwards would pass the bound)."""
ANGLE_SCALE, PACKING_SCALE = 1.0, 0.01
"""Objective scales with ``friction``: 1 deg of angle weighs as 0.01 of packing."""
DEFAULT_TRIALS = 12
ANGLE_TOLERANCE = 2.0
"""deg: a calibration whose best trial misses the target by more is reported as failed."""
THRESHOLD_SHAPE, THRESHOLD_LAID = "tapered", 0.0
"""The clump whose threshold a calibration of clumps measures: the clump-incipient-motion verification's shape, laid
with its long axis along the current, at the case's D_n50 on a row of the case's bed spheres."""
THRESHOLD_SPAN = (0.3, 3.0)
"""The current rises over this span of the clump's moment balance without rolling resistance (which rolling
resistance raises, and turbulence lowers)."""
THRESHOLD_RATE = 0.02
"""m/s^2 of the rising current: the threshold errs high by this times the few tenths of a second a clump takes to
leave its pocket (about 0.5 % of it)."""
IZBASH_BAND = (forces.IZBASH_EXPOSED, forces.IZBASH_EMBEDDED)
REST_TIME, REST_SPEED = 3.0, 0.01
"""s the clump of a threshold trial is given to come to rest on its bed row, and m/s its spheres may still move:
LIGGGHTS' rolling resistance (epsd2) has no damping, and a large one leaves the clump rocking by microns (1.7 mm/s
after 3 s at mu_r = 2), far below the millimetre that counts as motion."""
THRESHOLD_SCALE = 0.05
"""Objective scale of the Izbash coefficient: 0.05 of C weighs as 1 deg of angle."""


@dataclass(frozen=True)
class Trial:
    """One pile: its coefficients and what was measured (angles in deg, packing as areal solid fraction)."""

    rolling_friction: float
    friction_angle: float
    angle: float
    offshore_angle: float  # the flank towards x-
    onshore_angle: float
    height: float  # m above the bed top
    packing: float
    settled: bool
    threshold: float | None = None  # clumps: Izbash's C of the clump's measured threshold (clump_threshold_coefficient)


@dataclass(frozen=True)
class Calibration:
    target_angle: float
    target_packing: float | None
    best: Trial
    trials: tuple[Trial, ...]
    threshold: float | None = None  # the Izbash coefficient: spheres' rolling resistance set from it, clumps' target

    @property
    def angle_error(self) -> float:
        return self.best.angle - self.target_angle

    @property
    def threshold_outside_band(self) -> bool:
        """The best trial's measured C (clumps) lies outside Izbash's band."""
        return self.best.threshold is not None and not IZBASH_BAND[0] <= self.best.threshold <= IZBASH_BAND[1]

    @property
    def threshold_error(self) -> float | None:
        """The best trial's measured C less the target (clumps fitted to both targets), else None."""
        if self.best.threshold is None or self.threshold is None:
            return None
        return self.best.threshold - self.threshold


def pile_case(case: Case, stones: int = PILE_STONES) -> Case:
    """The case with its mound replaced by a steep pile of ``stones`` of its gradation on a bed of its bed spheres.

    The pile is a trapezoid with flanks 1:PILE_SLOPE and a crest PILE_CREST largest stones wide, just
    high enough to hold every stone in the builder's loose rows (none falls from above it).
    """
    mound = case.mound
    if mound is None:
        raise ValueError("case has no [mound] section: there are no stones to calibrate")
    # The material, not the mound: a case of few stones is calibrated on as large a pile as any.
    scale = stones / sum(g.count for g in mound.gradation)
    gradation = [g.model_copy(update={"count": max(1, round(g.count * scale))}) for g in mound.gradation]
    r_max = max(g.radius for g in gradation)
    crest = 2 * PILE_CREST * r_max
    # The case's mean coefficients (the random variant spreads around them), on one rank: a small
    # pile gains nothing from two, and the trials run one after another.
    pile = case.model_copy(update={"monte_carlo": case.monte_carlo.model_copy(update={"enabled": False}),
                                   "resources": case.resources.model_copy(update={"liggghts_ranks": 1})})
    height = 2 * r_max
    while True:
        length = 2 * RUNOUT * (height + crest)
        r = mound.bed_radius
        shape = mound.model_copy(update={
            "toe": 0.5 * (length - crest) - height * PILE_SLOPE, "height": height, "crest_width": crest,
            "offshore_slope": PILE_SLOPE, "onshore_slope": PILE_SLOPE, "gradation": gradation,
            "bed_count": int((length - r) // (2 * r)), "bed_layers": 1,
        })  # fmt: skip
        pile = pile.model_copy(update={"mound": shape, "flume": case.flume.model_copy(update={"length": length})})
        if stone_rows(shape, stone_radii(pile))[:, 2].max() + r_max <= shape.trapezoid.base + height:
            return pile
        height *= 1.05


def threshold_rolling_resistance(case: Case, coefficient: float) -> float:
    """The rolling resistance with which the case's median stone (D_n50), resting on two of its own size,
    starts to roll at Izbash's U_c = ``coefficient`` sqrt(2 g Delta D_n50) under the case's C_D and C_L."""
    mound = case.mound
    if mound is None:
        raise ValueError("case has no [mound] section: there are no stones to calibrate")
    check_threshold(coefficient)
    dn50 = nominal_diameter(stone_radii(case))
    radius = 0.5 * dn50 / NOMINAL_PER_DIAMETER
    speed = forces.izbash_speed(coefficient, dn50, mound.density, case.fluid.density)
    try:
        return forces.rolling_resistance_for_threshold(radius, speed, mound.density, case.fluid.density,
                                                       case.morison.drag, case.morison.lift)
    except ValueError as exc:
        raise ValueError(f"--threshold = {coefficient}: {exc}") from None


def check_threshold(coefficient: float) -> None:
    if not 0.0 < coefficient <= 2.0:
        raise ValueError(f"--threshold = {coefficient}: an Izbash coefficient must be in (0, 2] "
                         f"(exposed stone {forces.IZBASH_EXPOSED}, embedded {forces.IZBASH_EMBEDDED})")


def clump_threshold_coefficient(case: Case, rolling_friction: float, friction_angle: float, folder: Path) -> float:
    """Izbash's C of the threshold of motion of the case's clump (THRESHOLD_SHAPE at its D_n50) resting on a row of
    its bed spheres under a rising current (:func:`orchestrator.dem.threshold.clump_threshold`), with these contact
    coefficients, the case's Morison forcing and, where the case has it, its near-bed turbulence. A clump that holds
    to the end of the ramp counts as moving there (C is then a lower bound)."""
    mound = case.mound
    assert mound is not None
    dn50 = nominal_diameter(stone_radii(case))
    contact = case.contact.model_copy(update={"rolling_friction": rolling_friction, "friction_angle": friction_angle})
    tables = pair_tables(np.array([contact.stiffness]), np.array([friction_angle]), contact,
                         reference_reduced_mass(mound))
    m = case.morison
    pocket = Pocket(mound.density, case.fluid.density, clump_drag(case), m.lift, m.inertia, m.reference_height,
                    mound.bed_radius, tables, case.dem_timestep, rest_time=REST_TIME, at_rest=REST_SPEED)
    seed = turbulence_seed(case.monte_carlo.seed, 0) if m.turbulence != "none" else None
    measured, balance = clump_threshold(folder, THRESHOLD_SHAPE, dn50, THRESHOLD_LAID, pocket, THRESHOLD_RATE, seed,
                                        THRESHOLD_SPAN)
    speed = THRESHOLD_SPAN[1] * balance if measured is None else measured
    return forces.izbash_coefficient(speed, dn50, mound.density, case.fluid.density)


def with_contact(case: Case, rolling_friction: float, friction_angle: float) -> Case:
    contact = case.contact.model_copy(update={"rolling_friction": rolling_friction, "friction_angle": friction_angle})
    return case.model_copy(update={"contact": contact})


def triangle_fit(x: np.ndarray, h: np.ndarray, floor: float = FIT_FLOOR) -> tuple[float, float, float, float]:
    """(x_c, H, beta_off, beta_on in deg) of the triangle h = H - |x - x_c| tan(beta_side) fitted to a pile's profile.

    Least squares over the profile points above ``floor`` of its peak: both flanks and the top at
    once, so that a step in a flank or one stone on the top moves the angles less than a fit to
    each flank's band does.
    """
    peak = int(np.argmax(h))
    sel = h > floor * h[peak]
    xs, hs = x[sel], h[sel]

    def residual(q: np.ndarray) -> np.ndarray:
        xc, height, off, on = q
        return np.where(xs < xc, height - (xc - xs) * np.tan(off), height - (xs - xc) * np.tan(on)) - hs

    start = [x[peak], h[peak], math.radians(30.0), math.radians(30.0)]
    limits = ([x[0], 0.0, 1e-3, 1e-3], [x[-1], 2 * h[peak], math.radians(89.0), math.radians(89.0)])
    xc, height, off, on = least_squares(residual, start, bounds=limits).x
    return float(xc), float(height), math.degrees(off), math.degrees(on)


def measure_pile(state: ParticleState, pile: Case, bodies: Bodies | None = None) -> tuple[float, float, float, float]:
    """(offshore flank angle, onshore flank angle in deg, height above the bed top in m, core packing); ``bodies``:
    the pile's clumps, whose overlaps the packing counts once."""
    assert pile.mound is not None
    trapezoid = pile.mound.trapezoid
    stones = mound_stones(state)
    r_min, r_max = float(stones.radius.min()), float(stones.radius.max())
    x_grid = np.arange(stones.x[:, 0].min() - 2 * r_max, stones.x[:, 0].max() + 2 * r_max, r_min / 4)
    h = state_profile(state, trapezoid, x_grid, bodies) - trapezoid.base
    centre, _, off, on = triangle_fit(x_grid, h)
    height = float(h.max())
    core = FlumeGrid(np.array([centre - 0.5 * CORE_WIDTH * height, centre + 0.5 * CORE_WIDTH * height]),
                     np.array([trapezoid.base, trapezoid.base + CORE_HEIGHT * height]))
    if bodies is None:
        packing = float(solid_fraction(core, stones.x[:, 0], stones.x[:, 2], stones.radius)[0, 0])
    else:
        body = bodies.labels()[state.flag == FLAG_MOUND]
        packing = float(union_cell_areas(core, stones.x[:, 0], stones.x[:, 2], stones.radius, body)[0, 0]
                        / core.areas()[0, 0])
    return off, on, height, packing


def run_trial(case: Case, rolling_friction: float, friction_angle: float, folder: Path,
              stones: int = PILE_STONES, piles: int = PILES_PER_TRIAL) -> Trial:
    """Build, release and measure ``piles`` piles of ``case``'s stones with these coefficients (in ``folder``).

    The piles differ in their seed (stone order); their angles and packings are averaged, because one
    pile of a few hundred stones scatters by several degrees.
    """
    pile = with_contact(pile_case(case, stones), rolling_friction, friction_angle)
    measured, settled = [], True
    for k in range(piles):
        seeded = pile.model_copy(update={"monte_carlo": pile.monte_carlo.model_copy(
            update={"seed": pile.monte_carlo.seed + k})})
        # One placement: the pile is meant to slump from its 63 deg flanks (no design to come within).
        final, report = build_mound(seeded, folder / f"pile-{k + 1}", attempts=1)
        measured.append(measure_pile(ParticleState.load(final), seeded, Bodies.beside(final)))
        settled &= report.settled
    off, on, height, packing = np.mean(measured, axis=0)
    return Trial(rolling_friction, friction_angle, 0.5 * float(off + on), float(off), float(on), float(height),
                 float(packing), settled)


def calibrate(case: Case, target_angle: float = 40.0, friction: bool = False, target_packing: float | None = None,
              trials: int = DEFAULT_TRIALS, workdir: Path | None = None, stones: int = PILE_STONES,
              on_trial: Callable[[Trial], None] | None = None, threshold: float | None = None) -> Calibration:
    """The rolling resistance (and friction angle) whose pile stands at ``target_angle``; see the module docstring.

    ``trials`` bounds the number of piles; each runs in its own folder under ``workdir`` (a
    temporary folder when None); ``on_trial`` sees each trial as it ends. With ``threshold`` the rolling
    resistance comes from that Izbash coefficient and only the friction angle is fitted (with
    ``friction``; without it, one trial measures the angle the case's friction gives).
    """
    clumps = case.mound is not None and case.mound.shape == "clump"
    fit_threshold = threshold is not None and clumps
    if fit_threshold:
        check_threshold(threshold)
    fixed_rolling = None if threshold is None or clumps else threshold_rolling_resistance(case, threshold)
    if target_packing is not None and threshold is not None:
        raise ValueError("--packing needs the rolling resistance free: it cannot be combined with --threshold")
    if not 0.0 < target_angle < 90.0:
        raise ValueError(f"--angle = {target_angle}: the angle of repose must be in (0, 90) degrees")
    if target_packing is not None and not 0.0 < target_packing < 1.0:
        raise ValueError(f"--packing = {target_packing}: an areal solid fraction must be in (0, 1)")
    if trials < 2:
        raise ValueError(f"--trials = {trials}: need at least 2")
    done: list[Trial] = []
    with tempfile.TemporaryDirectory(prefix="vofdem-calibrate-") as scratch:
        root = Path(workdir) if workdir is not None else Path(scratch)

        seen: dict[tuple[float, float], Trial] = {}

        def trial(rolling: float, angle: float) -> Trial:
            # The optimisers may ask for a point twice (Nelder-Mead starts on its first vertex): pour it once.
            key = (round(float(rolling), 6), round(float(angle), 6))
            if key in seen:
                return seen[key]
            folder = root / f"trial-{len(done) + 1:02d}"
            result = run_trial(case, float(rolling), float(angle), folder, stones)
            if fit_threshold:
                c = clump_threshold_coefficient(case, float(rolling), float(angle), folder / "threshold")
                result = replace(result, threshold=c)
            seen[key] = result
            done.append(result)
            if on_trial is not None:
                on_trial(result)
            return result

        phi0 = case.contact.friction_angle

        def cost(t: Trial) -> float:
            misfit = ((t.angle - target_angle) / ANGLE_SCALE) ** 2
            if fit_threshold:
                misfit += ((t.threshold - threshold) / THRESHOLD_SCALE) ** 2
            return misfit if target_packing is None else misfit + ((t.packing - target_packing) / PACKING_SCALE) ** 2

        if fixed_rolling is not None:
            if friction:
                minimize_scalar(lambda phi: (trial(fixed_rolling, phi).angle - target_angle) ** 2,
                                bounds=FRICTION_BOUNDS, method="bounded", options={"xatol": 0.2, "maxiter": trials})
            else:
                trial(fixed_rolling, phi0)
        elif not friction and not fit_threshold:
            minimize_scalar(lambda mu: (trial(mu, phi0).angle - target_angle) ** 2, bounds=ROLLING_BOUNDS,
                            method="bounded", options={"xatol": 0.01, "maxiter": trials})
        else:
            x0 = np.array([max(case.contact.rolling_friction, 0.5), phi0])
            # A first simplex wide enough to see past the piles' stone-scale noise, inside the bounds (a vertex
            # clipped onto a bound would leave it flat: the friction never varied).
            turn = FRICTION_STEP if phi0 + FRICTION_STEP <= FRICTION_BOUNDS[1] else -FRICTION_STEP
            simplex = np.array([x0, x0 + [0.5, 0.0], x0 + [0.0, turn]])
            minimize(lambda p: cost(trial(*p)), x0, method="Nelder-Mead",
                     bounds=[ROLLING_BOUNDS, FRICTION_BOUNDS],
                     options={"maxfev": trials, "initial_simplex": simplex, "xatol": 0.01, "fatol": 0.25})
    best = min(done, key=cost)
    return Calibration(target_angle, target_packing, best, tuple(done), threshold)


def default_output(case_path: Path) -> Path:
    """``CASE/calibrated.toml`` for a case folder, ``NAME-calibrated.toml`` beside a case file."""
    case_path = Path(case_path)
    if case_path.is_dir():
        return case_path / "calibrated.toml"
    return case_path.with_name(case_path.stem + "-calibrated.toml")


def write_calibrated_case(case_path: Path, out: Path, calibration: Calibration) -> Path:
    """The input case with ``[contact]`` set to the best trial's coefficients and ``-calibrated`` added to
    its name, as a new file ``out``.

    Refuses to overwrite any file (the input included); the new case is validated before it is written.
    """
    case_path = Path(case_path)
    source = case_path / "case.toml" if case_path.is_dir() else case_path
    out = Path(out)
    if out.exists():
        raise FileExistsError(f"{out} exists: choose another --out (a case file is never overwritten)")
    data = tomllib.loads(source.read_text())
    best = calibration.best
    data.setdefault("contact", {}).update(rolling_friction=round(best.rolling_friction, 4),
                                          friction_angle=round(best.friction_angle, 3))
    # Another case: its runs go to their own folder (runs/NAME), not to the input's.
    data["name"] = f"{data.get('name', source.parent.name)}-calibrated"
    parse_case(data, str(out))
    lines = [f"# Calibrated by `vofdem calibrate` from {source.name}: {PILES_PER_TRIAL} piles per trial of "
             f"{PILE_STONES} stones of its gradation",
             f"# built and released in still water; target angle of repose {calibration.target_angle:g} deg"
             + (f", packing {calibration.target_packing:.4f}" if calibration.target_packing is not None else "") + ".",
             *([f"# Rolling resistance from the threshold of motion: a surface stone on two of its own size rolls at "
                f"{calibration.threshold:g} sqrt(2 g Delta D_n50) (Izbash)."]
               if calibration.threshold is not None and best.threshold is None else []),
             *([f"# And target threshold C = {calibration.threshold:g} in U_c = C sqrt(2 g Delta D_n50) (Izbash), "
                f"measured per trial on a {THRESHOLD_SHAPE} clump of D_n50 on a row of the bed spheres under a "
                f"rising current."] if best.threshold is not None else []),
             f"# Best: angle {best.angle:.2f} deg (flanks {best.offshore_angle:.2f} / {best.onshore_angle:.2f}), "
             f"packing {best.packing:.4f} (areal solid fraction of the pile's core)"
             + (f", threshold C {best.threshold:.3f}." if best.threshold is not None else "."),
             "# Trials (rolling resistance, friction angle deg -> angle of repose deg, packing"
             + (", threshold C):" if best.threshold is not None else "):")]
    lines += [f"#   {t.rolling_friction:.4f}, {t.friction_angle:.2f} -> {t.angle:.2f}, {t.packing:.4f}"
              + (f", {t.threshold:.3f}" if t.threshold is not None else "") for t in calibration.trials]
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("x") as handle:  # "x": fails rather than overwrite a file that appeared meanwhile
        handle.write("\n".join(lines) + "\n" + tomli_w.dumps(data))
    return out
