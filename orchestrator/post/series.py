"""The damage through each stage, S(N), from the DEM's output frames (not only at the stages' ends).

Every DEM stage writes its particles every ``stages.output_interval`` (``states.npz``: t, x of each frame, the
particles' id, radius and flag). Each frame's profile is measured as the metrics measure a stage's end
(:func:`orchestrator.coupling.profile.state_profile`) against the incipient mound's, so a series point is the
cumulative S of eq. M2 and its segments at that moment; waves are counted from the incipient mound, each stage's
DEM time by its own waves' mean period (T, or T_m02 of a spectrum), as the rows' ``waves_cumulative``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from orchestrator.case.geometry import REGIONS, Trapezoid
from orchestrator.coupling.particles import ParticleState
from orchestrator.coupling.bodies import Bodies
from orchestrator.coupling.profile import mound_dn50, state_profile
from orchestrator.post.postprocessing import damage_level, eroded_deposited, segment_eroded_areas

SERIES_FRAMES = 200
"""Most frames read per stage, evenly spaced: S(N) changes by single stones, which a frame every 1/200 of a stage
still shows, and each frame's profile costs a few milliseconds."""


def profile_damage(z0: np.ndarray, state: ParticleState, trapezoid: Trapezoid, x_grid: np.ndarray,
                   dn50: float, bodies: Bodies | None = None) -> dict[str, float]:
    """S of ``state``'s profile (of clumps ``bodies``) against the profile ``z0``, and S of each segment (REGIONS)."""
    z1 = state_profile(state, trapezoid, x_grid, bodies)
    out = {"damage_level": damage_level(eroded_deposited(x_grid, z0, z1)[0], dn50)}
    for region, area in segment_eroded_areas(x_grid, z0, z1, trapezoid).items():
        out[f"damage_level_{region}"] = damage_level(area, dn50)
    return out


def stage_series(reference: ParticleState, frames: Path, final: ParticleState, trapezoid: Trapezoid,
                 x_grid: np.ndarray, stage: int, waves_before: float, mean_period: float,
                 bodies: Bodies | None = None) -> list[dict[str, float]]:
    """One point per output frame of a stage's DEM (``frames``: its states.npz; at most SERIES_FRAMES), and its
    final state where that comes after the last frame: stage, DEM time t (s), waves (cumulative) and S; ``bodies``:
    the particles' clumps."""
    z0 = state_profile(reference, trapezoid, x_grid, bodies)
    dn50 = mound_dn50(reference, bodies)
    with np.load(frames) as data:
        t, x, ids, radius, flag = data["t"], data["x"], data["id"], data["radius"], data["flag"]
    picked = np.unique(np.linspace(0, t.size - 1, min(t.size, SERIES_FRAMES)).round().astype(int))
    zeros = np.zeros((ids.size, 3))
    states = [(float(t[k]), ParticleState(ids, x[k], zeros, zeros, radius, np.ones(ids.size, np.int32), flag))
              for k in picked]
    if not t.size or final.t > t[-1] + 1e-9:
        states.append((final.t, final))
    return [{"stage": stage, "t": time, "waves": waves_before + time / mean_period,
             **profile_damage(z0, state, trapezoid, x_grid, dn50, bodies)} for time, state in states]


SERIES_KEYS = ("stage", "t", "waves", "damage_level", *(f"damage_level_{r}" for r in REGIONS))
"""The fields of a series point, in metrics.json's ``damage_series``."""
