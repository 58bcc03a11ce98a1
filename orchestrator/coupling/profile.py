"""The mound's profile from its particles: what the mound builder checks, what adaptive staging compares and
what the metrics (:mod:`orchestrator.post.postprocessing`) integrate.

A profile is the mound stones' upper envelope z_top(x) on a regular x grid (see
:func:`orchestrator.coupling.porosity.upper_envelope`), with the bed top z_b where no mound stone is, as a
profiler with a round foot of diameter PROBE_DIAMETER * D_n50 records it (:func:`state_profile`); D_n50 is the
nominal diameter of the mound stones (eq. M2 of the metrics, :func:`mound_dn50`), a clump counted as one stone
(:func:`orchestrator.coupling.bodies.stones`). The outline is that of the spheres, a clump's as well.
"""

from __future__ import annotations

from dataclasses import fields

import numpy as np

from orchestrator.case.geometry import Trapezoid
from orchestrator.case.sections import Mound
from orchestrator.coupling.bodies import Bodies, stones
from orchestrator.coupling.forces import volume
from orchestrator.coupling.particles import FLAG_MOUND, ParticleState
from orchestrator.coupling.porosity import upper_envelope

PROBE_DIAMETER = 1.0
"""Profiler foot diameter of the metrics' profiles, in D_n50 (see :func:`mound_profile`)."""


def mound_profile(x_grid: np.ndarray, x: np.ndarray, radius: np.ndarray, base: float, probe: float = 0.0) -> np.ndarray:
    """z_top(x) of the mound's stones, x (N, 3) with z in column 2; ``base`` where none is.

    With ``probe`` = rho > 0 this is what a profiler with a round foot of radius rho records: the
    foot's lowest point when lowered at x onto the stones, max_i z_i + sqrt((r_i + rho)^2 - (x - x_i)^2)
    - rho, which bridges the narrow dips between neighbouring stones that rho = 0 follows down.
    """
    x = np.asarray(x, dtype=float)
    if probe < 0:
        raise ValueError(f"probe = {probe} m must be >= 0")
    return upper_envelope(x_grid, x[:, 0], x[:, 2], np.asarray(radius) + probe, floor=base + probe) - probe


def nominal_diameter(radius: np.ndarray) -> float:
    """D_n50 of eq. M2 for spheres of the given radii (density cancels)."""
    v = np.sort(volume(np.asarray(radius, dtype=float)))
    if v.size == 0:
        raise ValueError("nominal_diameter needs at least one stone")
    cumulative = np.cumsum(v) / v.sum()
    return float(v[np.searchsorted(cumulative, 0.5)] ** (1.0 / 3.0))


def crest_height(x_grid: np.ndarray, profile: np.ndarray, trapezoid: Trapezoid) -> float:
    """Mean of z_top - z_b over the initial crest."""
    on_crest = (x_grid >= trapezoid.crest_start) & (x_grid <= trapezoid.crest_end)
    if not on_crest.any():
        raise ValueError("the profile grid has no point on the crest: refine the grid")
    return float(np.mean(profile[on_crest]) - trapezoid.base)


def mound_stones(state: ParticleState) -> ParticleState:
    """The state's mound stones only (flag FLAG_MOUND; the bed is left out)."""
    keep = state.flag == FLAG_MOUND
    return ParticleState(*(getattr(state, f.name)[keep] for f in fields(state) if f.name != "t"), t=state.t)


def mound_dn50(state: ParticleState, bodies: Bodies | None = None) -> float:
    """D_n50 (eq. M2) of the state's mound stones, each of its clumps ``bodies`` one stone."""
    return nominal_diameter(mound_stones(stones(state, bodies)).radius)


def state_profile(state: ParticleState, trapezoid: Trapezoid, x_grid: np.ndarray,
                  bodies: Bodies | None = None) -> np.ndarray:
    """The profile the metrics use: mound stones only (the spheres of its clumps ``bodies``), profiler foot
    PROBE_DIAMETER * D_n50."""
    spheres = mound_stones(state)
    probe = PROBE_DIAMETER * mound_dn50(state, bodies) / 2
    return mound_profile(x_grid, spheres.x, spheres.radius, trapezoid.base, probe)


def profile_grid(mound: Mound) -> np.ndarray:
    """The x points the metrics' profiles are taken at: a quarter of the smallest radius apart, over the
    mound and three largest radii beyond it."""
    return mound.trapezoid.grid(spacing=min(mound.radii) / 4, margin=3 * max(mound.radii))


def mound_change(porosity0: np.ndarray, porosity1: np.ndarray, profile0: np.ndarray, profile1: np.ndarray,
                 dn50: float) -> dict[str, float]:
    """How far a mound has moved from the one a wave record was computed on (adaptive staging):
    ``porosity``, max |n_1 - n_0| over the cells, and ``profile``, max |z_1 - z_0| / D_n50 over the profile."""
    return {"porosity": float(np.max(np.abs(porosity1 - porosity0), initial=0.0)),
            "profile": float(np.max(np.abs(profile1 - profile0), initial=0.0)) / dn50}
