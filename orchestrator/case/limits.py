"""The measured defaults and limits a case is checked against: the wave flume's resolution, Courant number and
time scheme (the wave matrix's propagation losses), the breaking limit, the DEM time step, the stones' sizes and
the rates of the cost estimates."""

from __future__ import annotations

MICHE_FACTOR = 0.142
"""Miche's breaking limit H/L = 0.142 tanh(kh)."""
DEM_DT_SAFETY = 0.2
"""Largest allowed DEM step as a fraction of the critical step sqrt(m_min / k_max)."""
DEM_DT_AUTO = 0.1
"""Fraction of the critical step chosen when ``contact.timestep = "auto"``: a contact of two of the
lightest stones, duration pi sqrt(m*/k) = 2.2 sqrt(m/k), then spans 22 steps."""
CRANK_NICOLSON = 0.3
"""Default ``flume.crank_nicolson``, measured (docs/method/waves.md, *The time scheme*): on the wave matrix's kh = 1,
H/L = 0.02 wave at 8 cells per H, 80 per L, Courant 0.5, Euler (psi = 0) lost 5.3 % of the height per
wavelength, psi = 0.3 0.1 %, 0.5 gained 4.8 % and 0.9 7.1 %: interFoam's waves decay with Euler and grow
with Crank-Nicolson (Larsen, Fuhrman & Roenby 2019); 0.3 balances them there at the same cost per step,
and over the whole matrix it leaves -12 .. +4 % where Euler left -23 .. -10 %. Those windows were the 4 periods
right after the train's nominal arrival at the sponge, which its front still crossed; over the settled train 0.3
loses 0.7-5.7 % per wavelength on five of the six waves at 120 per L (PROPAGATION_LOSS)."""
COURANT = 0.2
"""``flume.courant = "auto"`` (interFoam's maxCo and maxAlphaCo) for a case whose waves' Ursell numbers are at most
COURANT_URSELL, measured over the settled wave matrix at 80 cells per L (docs/method/resolution.md): at 0.5 its six
waves lost 2.5-6.4 % of the height per wavelength (3.5-16.1 % of it at the far end); at 0.2 every one keeps its
height within 5 % and all but one change by at most 1 % per wavelength (kh 2, H/L 0.02 grows 1.25 %): Larsen,
Fuhrman & Roenby (2019) found a small Courant number to be what keeps interFoam's waves. 2.1-2.5x the steps of 0.5,
each cheaper."""
COURANT_NONLINEAR = 0.1
"""``flume.courant = "auto"`` above COURANT_URSELL, measured on the wave matrix's kh 0.5, H/L 0.02 (Ur 39.7) at 120
per L and psi = 0.3 (docs/method/resolution.md, *The Courant number of a shallow steep wave*): -1.13 % of the
height, change 0.48 % per wavelength, where 0.2 kept -0.09 % but grew it 1.06 % per wavelength; the flume passes
less of its first harmonic's energy to the higher ones (its second harmonic grows 7.0 % per L against 9.4 %) and
its measured wavenumber comes within 0.2 % of the stream function's (0.4-1.5 % at 0.2). 2.0x the steps of 0.2."""
CELL_COURANT_RATIO = 2.0
"""Largest ``flume.cell_courant / flume.courant`` (interFoam's maxCo / maxAlphaCo) at which the case check judges
a wave's propagation by PROPAGATION_LOSS, measured with the two equal: over the wave matrix at 80 per L and Courant
0.2, a cells' Courant number of 0.4 changed no wave's height by more per wavelength than 0.2 did (0.07-0.95 %
against 0.15-1.27 %) and kept every height error within 5 % (docs/method/resolution.md)."""
COURANT_URSELL = 20.0
"""Ursell number H L^2 / h^3 above which ``flume.courant = "auto"`` takes COURANT_NONLINEAR: the wave matrix kept
every wave up to Ur 19.8 (kh 0.5, H/L 0.01: 0.95 % per wavelength) at COURANT and its one wave above, Ur 39.7, at
COURANT_NONLINEAR only."""
SOLVER = "interFoam"
"""Default ``flume.solver``, measured (docs/method/waves.md, *interIsoFoam*): on the wave matrix's kh = 1,
H/L = 0.02 wave interIsoFoam under Crank-Nicolson psi = 0.3 kept +1.08 % of the height but grew 1.94 % per
wavelength where interFoam kept -1.9 % and 0.10 %, at 1.4x the wall time."""
CELLS_PER_WAVE_HEIGHT = 8
"""Fewest vertical cells over one wave height that resolve the free surface; ``flume.dz = "auto"`` takes it."""
CELLS_PER_WAVELENGTH = 120
"""``flume.dx = "auto"``: cells per linear wavelength. At COURANT = 0.2 and psi = 0.3, 120 per L keeps every wave of
the settled wave matrix (``vofdem verify waves``) within 3.1 % of its height and changes every one but kh 0.5,
H/L 0.02 by at most 0.95 % per wavelength; that wave's crest-to-trough height grows 1.06 % per wavelength as the
flume passes its first harmonic's energy to the higher ones (its first harmonic loses 0.97 %;
docs/method/resolution.md and docs/method/waves.md), and 0.48 % at COURANT_NONLINEAR, which its Ursell
number gets from ``courant = "auto"``. At 80 per L the
low short wave (kh 2, H/L 0.02) grew 1.25 % per wavelength, its first harmonic with it; at Courant 0.5 and 120 per L
the matrix lost up to 12.8 % of the height and 5.7 % per wavelength."""
Setting = tuple[float, float]
"""(``flume.crank_nicolson`` psi, ``flume.courant``): the interFoam settings the wave matrix was measured under."""
PROPAGATION_LOSS: dict[Setting, dict[int, dict[tuple[float, float], float]]] = {
    (0.3, 0.2): {
        80: {(0.5, 0.01): 0.97, (0.5, 0.02): 0.79, (1, 0.02): 0.78, (1, 0.04): 0.63, (2, 0.02): 1.25,
             (2, 0.05): 0.15},
        120: {(0.5, 0.01): 0.95, (0.5, 0.02): 1.06, (1, 0.02): 0.35, (1, 0.04): 0.63, (2, 0.02): 0.01,
              (2, 0.05): 0.76},
    },
    (0.3, 0.5): {
        80: {(0.5, 0.01): 2.50, (0.5, 0.02): 3.03, (1, 0.02): 4.77, (1, 0.04): 3.35, (2, 0.02): 5.32, (2, 0.05): 6.43},
        120: {(0.5, 0.01): 1.05, (0.5, 0.02): 0.66, (1, 0.02): 2.88, (1, 0.04): 1.83, (2, 0.02): 5.68, (2, 0.05): 1.43},
    },
}
"""(Crank-Nicolson psi, Courant number) -> cells per wavelength -> {(kh, H/L) of a wave-matrix row: |change of
its height| per wavelength, in %}: the wave matrix of ``vofdem verify waves`` (8 cells per H, interFoam) over the
settled train, 9 periods after its nominal arrival at the sponge (docs/method/resolution.md; each entry by
``scripts/propagation_loss.py CELLS --set crank_nicolson=PSI --set courant=CO``): what the case check expects a
wave to lose (or gain) per wavelength."""
PROPAGATION_BOUND = 5.0
"""Largest change of the wave height, in %, between the inlet and the structure (the wave matrix's bound)."""


def kh_bracket(kh: float) -> tuple[float, ...]:
    """The wave matrix's kh values either side of ``kh`` (one at or beyond the matrix's ends)."""
    rows = sorted({k for tables in PROPAGATION_LOSS.values() for table in tables.values() for k, _ in table})
    below = [k for k in rows if k <= kh]
    above = [k for k in rows if k >= kh]
    return tuple(sorted({below[-1] if below else rows[0], above[0] if above else rows[-1]}))


def propagation_loss(kh: float, cells_per_wavelength: int, setting: Setting = (CRANK_NICOLSON, COURANT)) -> float:
    """What a wave of ``kh`` is expected to lose (or gain) per wavelength, in %, at PROPAGATION_LOSS's
    ``setting`` (psi, Courant) and ``cells_per_wavelength``: the worst |change| the wave matrix measured there
    among its rows of the kh values either side of ``kh`` (every steepness: the case check does not credit a wave
    for being lower or steeper)."""
    near = kh_bracket(kh)
    return max(loss for (k, _), loss in PROPAGATION_LOSS[setting][cells_per_wavelength].items() if k in near)
MONTE_CARLO_SIGMAS = 3.0
"""Stiffness samples are clipped at mean * (1 + 3 beta); the time-step check uses that bound."""
MAX_STONE_FILL = 10.0
"""Most stone section area (sum of pi r^2) per trapezoid area. The shipped mounds fill 0.8-0.9 of theirs,
test mounds up to ~2.5 (the builder trims the excess above the target surface); 20 000 stones on the demo
mound (~200) would be stacked tens of metres above the flume."""
MIN_DIAMETER_PER_CELL = 20
"""Smallest stone diameter, as a fraction 1 / this of the smaller cell side, that the porosity of a cell resolves."""

# Cost estimates (Case.estimates), measured on a 2-core Debian 12 machine:
SECONDS_PER_CELL_STEP = 2.5e-6
"""interFoam, serial: ~2.5 microseconds per cell and time step (about flume.courant * cell / celerity each)."""
SECONDS_PER_PARTICLE_STEP = 1.1e-7
"""LIGGGHTS on one core: ~9-10 million particle-steps per second."""
MOUND_SETTLING_TIME = 8.0
"""s of DEM time the incipient mound's two settling runs take at most (orchestrator.dem.mound)."""
BYTES_PER_CELL = 2000
"""interFoam's resident memory per cell, with its solvers' work arrays."""
KINEMATICS_VALUES = 6
"""Values per grid point and frame in the kinematics record (U, dU/dt, alpha, eta)."""
KINEMATICS_COPIES = 3
"""The export assembles the record from parsed samples: about three copies in memory at once."""
SAMPLE_BYTES = 120
"""Bytes per point and frame of the ASCII sampling output of OpenFOAM."""
BYTES_PER_PARTICLE_FRAME = 150
"""Particle-state output per particle and frame (.vtu point cloud and the compact states.npz)."""
REALISATION_TOLERANCE = 1e-9
"""A storm this fraction of a sea realisation longer than a whole number of them needs no further realisation."""
