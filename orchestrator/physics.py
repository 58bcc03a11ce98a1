"""Closed-form relations shared by the stages (linear wave theory, sphere properties)."""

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


NOMINAL_PER_DIAMETER = (np.pi / 6.0) ** (1.0 / 3.0)
"""D_n / D of a sphere, 0.806: its nominal diameter (the side of the cube of its volume) over its diameter."""


def sphere_mass(radius, density: float):
    """Mass 4/3 pi r^3 rho_p of a sphere (works element-wise on arrays)."""
    return density * 4.0 / 3.0 * np.pi * np.asarray(radius, dtype=float) ** 3
