"""Whether a flume keeps its wave up to the structure: the case check against the wave matrix's measurements.

``vofdem verify waves`` measured how much of its height each of its regular waves loses (or gains) per wavelength
at the settings in :data:`orchestrator.case.limits.PROPAGATION_LOSS`; a case whose cells would lose more than
PROPAGATION_BOUND % between the inlet and its structure is refused, naming what would keep the wave.
"""

from __future__ import annotations

import math

from orchestrator.case.limits import (
    CELL_COURANT_RATIO, PROPAGATION_BOUND, PROPAGATION_LOSS, SOLVER, Setting, kh_bracket, propagation_loss,
)
from orchestrator.case.sections import Flume


def unjudged(flume: Flume) -> str | None:
    """Why the case check cannot judge the wave's propagation to the structure (a setting the wave matrix did
    not measure), or None: judged, or turned off by ``flume.check_propagation = false``."""
    if not flume.check_propagation:
        return None
    if flume.solver != SOLVER:
        return f"flume.solver = {flume.solver!r}: the wave matrix measured {SOLVER} only"
    if (flume.crank_nicolson, flume.courant) not in PROPAGATION_LOSS:
        measured = ", ".join(f"psi = {psi:g} at Courant {co:g}" for psi, co in sorted(PROPAGATION_LOSS))
        return (f"flume.crank_nicolson = {flume.crank_nicolson:g} at flume.courant = {flume.courant:g}: the wave "
                f"matrix measured {measured}")
    if flume.max_cell_courant > CELL_COURANT_RATIO * flume.courant:
        return (f"flume.cell_courant = {flume.max_cell_courant:g} is above {CELL_COURANT_RATIO:g} x flume.courant = "
                f"{flume.courant:g}: the wave matrix measured the cells' Courant number up to that ratio")
    return None


def refusal(flume: Flume, length: float, reach: float, target: str, where: str) -> str | None:
    """Why ``flume.dx`` is refused for the wave of wavelength ``length`` (``where`` names its key) that must travel
    ``reach`` m from the inlet to ``target``, or None: the wave matrix lost at most PROPAGATION_BOUND % over that
    distance at this resolution. Only the settings the matrix measured are judged: interFoam, a Crank-Nicolson
    psi and Courant number PROPAGATION_LOSS holds, 8 or more cells per H."""
    setting = (flume.crank_nicolson, flume.courant)
    if not flume.check_propagation or unjudged(flume) is not None:
        return None
    wavelengths = reach / length
    cells = length / flume.dx
    kh = 2 * math.pi * flume.depth / length

    def keeps(candidate: Setting) -> tuple[dict[int, float], list[int], bool]:
        losses = {n: propagation_loss(kh, n, candidate) for n in sorted(PROPAGATION_LOSS[candidate])}
        measured = [n for n in losses if n <= cells * (1 + 1e-9)]
        return losses, measured, bool(measured) and losses[measured[-1]] * wavelengths <= PROPAGATION_BOUND

    losses, measured, kept = keeps(setting)
    if kept:
        return None
    enough = [n for n, loss in losses.items() if loss * wavelengths <= PROPAGATION_BOUND]
    finest = max(losses)
    rows = f"its rows of kh {' and '.join(f'{k:g}' for k in kh_bracket(kh))} (this wave: kh = {kh:.2f})"
    at = f"Courant {flume.courant:g} and psi = {flume.crank_nicolson:g}"
    found = (f"the wave matrix (vofdem verify waves) changed {rows} by up to {losses[measured[-1]]:g} % of the "
             f"height per wavelength at {measured[-1]} per L and {at}, {losses[measured[-1]] * wavelengths:.1f} % "
             f"over the {wavelengths:.2f} L from the inlet to {target} (bound {PROPAGATION_BOUND:g} %)"
             if measured else f"the wave matrix (vofdem verify waves) measured nothing coarser than "
                              f"{min(losses)} cells per wavelength at {at}")
    need = (f"need dx <= L / {enough[0]} = {length / enough[0]:.4g} m" if enough else
            f"no resolution it measured keeps the wave ({losses[finest]:g} % per wavelength at {finest} per L "
            f"for {rows}): {target} must stand within {PROPAGATION_BOUND / losses[finest] * length:.3g} m of "
            f"the inlet")

    def named(other: Setting) -> str:
        keys = zip(("flume.crank_nicolson", "flume.courant"), other, setting)
        return " and ".join(f"{key} = {new:g}" for key, new, old in keys if new != old)

    other = [named(s) for s in sorted(PROPAGATION_LOSS) if s != setting and keeps(s)[2]]
    return (
        f"flume.dx = {flume.dx:.4g} m is too coarse for {where}: {cells:.0f} cells per wavelength L = "
        f"{length:.3f} m; {found}: {need} (or {', or '.join([*other, 'flume.check_propagation = false'])})"
    )
