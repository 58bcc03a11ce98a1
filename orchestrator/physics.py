"""Closed-form relations shared by the stages (linear wave theory, wave spectra, sphere properties)."""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

GRAVITY = 9.81


def wavelength(period: float, depth: float) -> float:
    """Linear dispersion relation: L from omega^2 = g k tanh(k h)."""
    omega = 2 * math.pi / period
    k_deep = omega**2 / GRAVITY
    k = brentq(lambda k: omega**2 - GRAVITY * k * math.tanh(k * depth), 1e-9, 10 * k_deep + 10 / depth)
    return 2 * math.pi / k


def group_velocity(period: float, depth: float) -> float:
    """Linear theory: c_g = n c, n = (1 + 2 k h / sinh 2 k h) / 2, c = L / T -- the speed of a wave train's front."""
    length = wavelength(period, depth)
    kh2 = 4 * math.pi * depth / length
    return 0.5 * (1 + kh2 / math.sinh(kh2)) * length / period


def ursell(height: float, period: float, depth: float) -> float:
    """Ursell number U_r = H L^2 / h^3."""
    return height * wavelength(period, depth) ** 2 / depth**3


JONSWAP_BAND = (0.6, 2.0)
"""Frequencies f / f_p of a spectrum's components: for gamma = 3.3 they hold ~95 % of the energy; lower ones
are too long for the flume's record, higher ones too short for its mesh (their height is given back to the
kept band, so that H_m0 is the one asked)."""


def jonswap_components(hm0: float, tp: float, record: float, gamma: float, seed: int,
                       band: tuple[float, float] = JONSWAP_BAND) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(heights H_j, periods T_j, phases phi_j) of a periodic irregular sea: eta = sum H_j / 2 cos(omega_j t + phi_j).

    JONSWAP spectrum (Hasselmann et al. 1973; Goda's form with the peak enhancement ``gamma``)
    S(f) ~ f^-5 exp(-1.25 (f_p / f)^4) gamma^exp(-(f - f_p)^2 / (2 sigma^2 f_p^2)), sigma = 0.07 (f <= f_p) or
    0.09, at the frequencies f_j = j / ``record`` inside ``band`` x f_p: every component repeats after ``record``
    seconds, so the sea does too (the DEM repeats the record, orchestrator.forces). Deterministic amplitudes
    H_j = 2 sqrt(2 S(f_j) df), scaled so that H_m0 = 4 sqrt(m0) = 4 sqrt(sum H_j^2 / 8) is ``hm0``; phases
    uniform on [0, 2 pi) from ``seed``.
    """
    fp = 1.0 / tp
    j = np.arange(math.ceil(band[0] * fp * record), math.floor(band[1] * fp * record) + 1)
    if j.size < 2:
        raise ValueError(f"a record of {record} s holds fewer than two spectral components between "
                         f"{band[0]} f_p and {band[1]} f_p (T_p = {tp} s)")
    f = j / record
    sigma = np.where(f <= fp, 0.07, 0.09)
    shape = f**-5 * np.exp(-1.25 * (fp / f) ** 4) * gamma ** np.exp(-((f - fp) ** 2) / (2 * sigma**2 * fp**2))
    heights = np.sqrt(shape)
    heights *= hm0 / (4 * math.sqrt(float(np.sum(heights**2)) / 8))
    phases = np.random.default_rng(seed).uniform(0.0, 2 * math.pi, f.size)
    return heights, 1.0 / f, phases


def mean_period(heights: np.ndarray, periods: np.ndarray) -> float:
    """T_m02 = sqrt(m0 / m2) of discrete components: the mean zero-crossing period (Rice), by which the
    stability literature counts the waves of a storm."""
    m0 = float(np.sum(heights**2))
    m2 = float(np.sum(heights**2 / periods**2))
    return math.sqrt(m0 / m2)


NOMINAL_PER_DIAMETER = (np.pi / 6.0) ** (1.0 / 3.0)
"""D_n / D of a sphere, 0.806: its nominal diameter (the side of the cube of its volume) over its diameter."""


def sphere_mass(radius, density: float):
    """Mass 4/3 pi r^3 rho_p of a sphere (works element-wise on arrays)."""
    return density * 4.0 / 3.0 * np.pi * np.asarray(radius, dtype=float) ** 3
