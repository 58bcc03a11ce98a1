"""The wave stage's OpenFOAM case: a laminar interFoam wave flume rendered from ``templates/openfoam``.

Public API
----------
``write_wave_case(case, case_dir, porosity=None) -> WaveCase``
    Copy the template into ``case_dir`` (which must not exist yet, so nothing is overwritten), set
    every entry from the case with foamlib, write the mesh (:mod:`orchestrator.flow.mesh`'s staircase:
    cell thickness n W with ``flume.porosity_model = "geometric"``, plain W with ``"drag-only"``), its
    cellZones (porosity classes ``porous0..``, sponge steps ``sponge0..``), the fvOptions (mound drag
    and C_M inertia from :mod:`orchestrator.flow.resistance`, sponge damping), the still water, the two
    probes function objects (``kinematics``: U and alpha at the cell centres around :func:`export_grid`'s
    grid; ``surface``: alpha columns of the gauges; their locations in ``system/probes.<name>``), ``case.foam``, ``porosity.npy`` and ``vofdem_case.json`` (the decisions and
    the sampling grids, read back by :mod:`orchestrator.flow.wave_run` and :mod:`orchestrator.flow.field_export`).
    ``porosity`` is the volume porosity per flume cell, shape ``(nz, nx)`` of ``FlumeGrid.from_flume``
    (row 0 at the bed, ``ravel()`` in OpenFOAM's cell order); without it the mound trapezoid of
    ``case.mound`` is used (all 1 without a mound). No OpenFOAM tool runs here; bad input raises
    :class:`CaseError` before anything is written.
``mound_porosity(mound, x_edges, z_edges) -> ndarray``
    Volume porosity per cell of the incipient mound (trapezoid + bed layers), 1 outside.
``sponge_damping(x_centres, length, sponge_length, period) -> ndarray``
    Linear relaxation rate sigma(x) of the outlet sponge (graded), 0 outside the sponge.
``set_time_scheme(case_dir, psi)``, ``set_solver(case_dir, solver)``
    interFoam's ddt (``flume.crank_nicolson``) and the application (``flume.solver``), also for cases
    written from the template by hand (lin1998).
``set_decomposition(case_dir, ranks)``
    ``system/decomposeParDict``'s ``ranks`` slabs along the flume: the case's ``resources.openfoam_ranks``
    when written, the run's ranks when :func:`orchestrator.flow.wave_run.run_wave_case` decomposes it.
``export_grid(case, grid) -> ExportGrid``, ``mound_d50(mound) -> float``
    The probes' points and the export grid; the mass-weighted stone diameter (default ``porous.d50``).

Geometry: x along the flume from the inlet (x = 0), z up from the bed, the flume one cell thick in y
(centred on y = 0). alpha.water is written per cell as the fraction of the cell below z = h, so every
column holds exactly h of water and the inlet's reference depth (waveModels read it from the initial
alpha) is exactly h, whether or not a grid line lies at h.
"""

from __future__ import annotations

import json
import math
import shutil
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from foamlib import FoamFile

from orchestrator.case.config import Case, CaseError
from orchestrator.case.geometry import MOUND_MARGIN
from orchestrator.case.sections import Mound, Solver
from orchestrator.case.shipped import shipped
from orchestrator.flow.mesh import (
    MIN_POROSITY,
    FlumeGrid,
    PorosityClass,
    porosity_classes,
    write_cell_zones,
    write_staircase,
)
from orchestrator.flow.resistance import DarcyForchheimer, darcy_forchheimer_option, porous_fv_options
from orchestrator.physics import relations
from orchestrator.physics.theory import IRREGULAR_THEORY, STREAM_FUNCTION_THEORY, wave_regime

TEMPLATE = shipped("templates") / "openfoam"
CASE_INFO = "vofdem_case.json"
POROSITY_FILE = "porosity.npy"
"""Porosity per cell (nz, nx) the case was written with."""
POROSITY_CLASSES = 8
"""cellZones (each its own drag source) that the mound's porosity is grouped into."""

SPONGE_ZONES = 10
"""Porous zones of stepwise increasing damping that make up the outlet sponge."""
SPONGE_STRENGTH = 2.0
"""Relaxation rate at the outlet end of the sponge, in units of the wave's angular frequency."""


# --------------------------------------------------------------------------------------------
# porosity and sponge (pure functions)
# --------------------------------------------------------------------------------------------
def mound_porosity(mound: Mound, x_edges: np.ndarray, z_edges: np.ndarray) -> np.ndarray:
    """Volume porosity gamma_v (eq. 1, 6) per cell, shape (nz, nx): ``mound.porosity`` inside, 1 outside.

    The incipient mound is the bed (from z = 0 up to z_b = ``Mound.bed_top``, under the mound's
    footprint) and on it the design trapezoid (``Mound.trapezoid``, orchestrator.case.geometry).
    A cell belongs to the mound when its centre does (cells are smaller than the stones' layers).
    """
    xc = 0.5 * (x_edges[:-1] + x_edges[1:])
    zc = 0.5 * (z_edges[:-1] + z_edges[1:])
    x, z = np.meshgrid(xc, zc)
    trapezoid = mound.trapezoid
    bed = (x >= trapezoid.toe) & (x <= trapezoid.heel) & (z <= trapezoid.base)
    inside = trapezoid.contains(x, z)
    return np.where(bed | inside, mound.porosity, 1.0)


def sponge_damping(x_centres: np.ndarray, length: float, sponge_length: float, period: float) -> np.ndarray:
    """Relaxation rate sigma(x) [1/s] of the outlet sponge, graded in ``SPONGE_ZONES`` steps.

    sigma = S omega xi^2 with xi = (x - (length - sponge_length)) / sponge_length in [0, 1] taken at each
    zone's centre, omega = 2 pi / T and S = ``SPONGE_STRENGTH``: the quadratic ramp keeps the
    reflection from the sponge's own front small while the waves lose most of their energy before
    the outlet. The momentum equation gets -sigma rho U (the DarcyForchheimer ``d = sigma / nu``;
    the same d damps the air nu_air / nu faster, which only calms the air above the sponge).
    """
    if sponge_length <= 0:
        return np.zeros_like(x_centres)
    xi = (x_centres - (length - sponge_length)) / sponge_length
    zone = np.floor(np.clip(xi, 0, 1 - 1e-12) * SPONGE_ZONES)
    xi_zone = (zone + 0.5) / SPONGE_ZONES
    return np.where(xi > 0, SPONGE_STRENGTH * (2 * math.pi / period) * xi_zone**2, 0.0)


# --------------------------------------------------------------------------------------------
# the case
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class WaveCase:
    """What the case writer decided, saved as ``vofdem_case.json`` for the run and the export."""

    theory: str
    ursell: float
    kh: float
    end_time: float
    export_interval: float
    x_edges: list[float]
    z_edges: list[float]
    sample_x: list[float]
    sample_z: list[float]
    probe_z: list[float]
    gauge_x: list[float]
    gauge_z: list[float]
    velocity: str
    porous_cells: int

    def save(self, case_dir: Path) -> None:
        (case_dir / CASE_INFO).write_text(json.dumps(asdict(self), indent=1) + "\n")

    @classmethod
    def load(cls, case_dir: Path) -> WaveCase:
        path = Path(case_dir) / CASE_INFO
        if not path.is_file():
            raise FileNotFoundError(f"{path}: not a case written by write_wave_case")
        return cls(**json.loads(path.read_text()))



def write_wave_case(case: Case, case_dir: Path, porosity: np.ndarray | None = None) -> WaveCase:
    """Render the interFoam wave-flume case of ``case`` into the new folder ``case_dir``.

    Raises :class:`CaseError` (bad wave or porosity input) and :class:`FileExistsError` (``case_dir``
    exists) before anything is written.
    """
    case_dir = Path(case_dir)
    flume = case.flume
    try:
        theory = case.waves.selected_theory(flume.depth)
    except ValueError as exc:
        raise CaseError(str(exc)) from None
    grid = FlumeGrid.from_flume(flume)
    porosity = _cell_porosity(case, grid, porosity)
    if case_dir.exists():
        raise FileExistsError(f"{case_dir} exists; the wave case is written into a new folder only")
    shutil.copytree(TEMPLATE, case_dir)

    geometric = flume.porosity_model == "geometric"
    write_staircase(case_dir, grid, porosity if geometric else None, width=flume.thickness)
    classes = porosity_classes(porosity, POROSITY_CLASSES)
    sponge = sponge_zones(case, grid)
    write_cell_zones(case_dir, {**{c.zone: c.cells for c in classes}, **{z.zone: z.cells for z in sponge}})
    _set_physics(case, case_dir, theory)
    _write_sources(case, case_dir, grid, classes, sponge)
    _set_still_water(case_dir, grid, flume.depth)
    sampling = export_grid(case, grid)
    _set_control(case, case_dir, sampling)
    set_time_scheme(case_dir, flume.crank_nicolson)
    set_solver(case_dir, flume.solver)
    (case_dir / "case.foam").touch()
    regime = wave_regime(case.waves.height, case.waves.period, flume.depth)
    info = WaveCase(
        theory=theory,
        ursell=regime.ursell,
        kh=regime.kh,
        end_time=case.wave_time,
        export_interval=case.stages.export_interval,
        x_edges=grid.x.tolist(),
        z_edges=grid.z.tolist(),
        sample_x=sampling.x.tolist(),
        sample_z=sampling.z.tolist(),
        probe_z=sampling.probe_z.tolist(),
        gauge_x=sampling.gauge_x.tolist(),
        gauge_z=sampling.gauge_z.tolist(),
        velocity="pore" if geometric else "superficial",
        porous_cells=int(np.count_nonzero(porosity < 1)),
    )
    info.save(case_dir)
    np.save(case_dir / POROSITY_FILE, porosity)
    return info


@dataclass(frozen=True)
class ExportGrid:
    """Where the run is sampled and onto which grid the export puts it.

    The probes read the cells' own values at cell centres: the kinematics at x * probe_z, the surface gauges
    at gauge_x * gauge_z (whole columns of cells). The export interpolates the kinematics linearly in z onto
    the equally spaced heights z that the DEM's trilinear lookup needs.
    """

    x: np.ndarray
    z: np.ndarray
    probe_z: np.ndarray
    gauge_x: np.ndarray
    gauge_z: np.ndarray


def export_grid(case: Case, grid: FlumeGrid) -> ExportGrid:
    """The sampling points of a case and the regular export grid.

    Export heights: as many equally spaced heights as z cells on a uniform z grid (the cell centres); on a
    graded one (``flume.z_grading``) spaced no wider than its finest cells, those at the surface. Kinematics:
    the cell centres along x over the whole flume; with a mound only over its footprint +- ``MOUND_MARGIN``
    mound heights, and up to h + H (the DEM needs no more, and the whole flume at 0.01 s would be gigabytes);
    probed at the cell centres from the bed to the first above the highest export height. Surface gauges:
    full columns of cells every ``stride`` cells along the whole flume, at most ``MAX_GAUGES`` of them.
    """
    span = grid.z[-1] - grid.z[0]
    count = grid.nz if case.flume.z_grading == 1 else math.ceil(span / grid.dz.min())
    heights = grid.z[0] + (np.arange(count) + 0.5) * span / count
    columns = np.arange(grid.nx)
    if case.mound is not None:
        margin = MOUND_MARGIN * case.mound.height
        lo, hi = case.mound.toe - margin, case.mound.trapezoid.heel + margin
        columns = columns[(grid.xc >= lo) & (grid.xc <= hi)]
        heights = heights[heights <= case.flume.depth + case.waves.height + grid.dz.max()]
    rows = min(int(np.searchsorted(grid.zc, heights[-1])) + 1, grid.nz)
    stride = max(1, math.ceil(grid.nx / MAX_GAUGES))
    return ExportGrid(grid.xc[columns], heights, grid.zc[:rows], grid.xc[::stride], grid.zc)


MAX_GAUGES = 250
"""Most surface gauges (full alpha columns) sampled along the flume."""


@dataclass(frozen=True)
class SpongeZone:
    zone: str
    sigma: float
    """Relaxation rate [1/s] of :func:`sponge_damping`."""
    cells: np.ndarray


def sponge_zones(case: Case, grid: FlumeGrid) -> list[SpongeZone]:
    """The outlet sponge as cellZones ``sponge0..`` (whole columns of cells), one per damping step."""
    flume = case.flume
    sigma = sponge_damping(grid.xc, flume.length, flume.sponge_length, case.waves.period)
    labels = np.arange(grid.n_cells).reshape(grid.shape)
    zones = []
    for value in np.unique(sigma[sigma > 0]):
        cells = labels[:, sigma == value].ravel()
        zones.append(SpongeZone(f"sponge{len(zones)}", float(value), np.sort(cells)))
    return zones


def _cell_porosity(case: Case, grid: FlumeGrid, given: np.ndarray | None) -> np.ndarray:
    if given is None:
        if case.mound is None:
            return np.ones(grid.shape)
        return mound_porosity(case.mound, grid.x, grid.z)
    given = np.asarray(given, dtype=float)
    if given.shape != grid.shape:
        raise CaseError(f"porosity has shape {given.shape}; the flume grid has (nz, nx) = {grid.shape}")
    if not np.all(np.isfinite(given)) or given.min() < MIN_POROSITY or given.max() > 1:
        raise CaseError(f"porosity must lie in [{MIN_POROSITY}, 1], got {given.min():.4g} .. {given.max():.4g}")
    return given


def _set_still_water(case_dir: Path, grid: FlumeGrid, depth: float) -> None:
    """alpha.water = the fraction of each cell below z = h: the water volume is exactly h per column."""
    below = np.clip((depth - grid.z[:-1]) / grid.dz, 0.0, 1.0)
    alpha = np.repeat(below[:, None], grid.nx, axis=1)
    FoamFile(case_dir / "0" / "alpha.water")["internalField"] = alpha.ravel()


def _write_sources(
    case: Case, case_dir: Path, grid: FlumeGrid, classes: list[PorosityClass], sponge: list[SpongeZone]
) -> None:
    options = FoamFile(case_dir / "constant" / "fvOptions")
    for zone in sponge:
        # sigma rho U = mu d U in water: d = sigma / nu
        d = zone.sigma / case.fluid.viscosity
        options[zone.zone] = darcy_forchheimer_option(zone.zone, DarcyForchheimer((d, d, d), (0.0, 0.0, 0.0)))
    for name, entry in _mound_sources(case, grid, classes).items():
        options[name] = entry


def _set_physics(case: Case, case_dir: Path, theory: str) -> None:
    fluid, waves = case.fluid, case.waves
    transport = FoamFile(case_dir / "constant" / "transportProperties")
    transport["water"]["nu"] = fluid.viscosity
    transport["water"]["rho"] = fluid.density
    transport["air"]["nu"] = fluid.air_viscosity
    transport["air"]["rho"] = fluid.air_density
    gravity = FoamFile(case_dir / "constant" / "g")
    gravity["value"] = [0.0, 0.0, -relations.GRAVITY]
    inlet = FoamFile(case_dir / "constant" / "waveProperties")["inlet"]
    inlet["waveModel"] = theory
    inlet["rampTime"] = waves.ramp_time
    if theory == IRREGULAR_THEORY:
        # one direction (along the flume); v1912 reads each as a list of lists, one per direction
        heights, periods, phases = waves.components()
        for key in ("waveHeight", "wavePeriod"):
            del inlet[key]
        inlet["waveHeights"] = [heights.tolist()]
        inlet["wavePeriods"] = [periods.tolist()]
        inlet["wavePhases"] = [phases.tolist()]
        inlet["waveDirs"] = [[0.0] * heights.size]
    else:
        inlet["waveHeight"] = waves.height
        inlet["wavePeriod"] = waves.period
    if theory == STREAM_FUNCTION_THEORY:
        wave = relations.stream_function_wave(waves.height, waves.period, case.flume.depth)
        inlet["uMean"] = wave.mean_speed
        inlet["waveLength"] = wave.wavelength
        inlet["Bjs"] = wave.B.tolist()
        inlet["Ejs"] = wave.E.tolist()


def _set_control(case: Case, case_dir: Path, sampling: ExportGrid) -> None:
    control = FoamFile(case_dir / "system" / "controlDict")
    end = case.wave_time
    interval = case.stages.export_interval
    control["endTime"] = end
    # full fields about once per wave period (ParaView; the kinematics come from the probes),
    # spaced so that the end time is written too
    control["writeInterval"] = end / max(1, round(end / max(case.waves.period, interval)))
    control["maxCo"] = case.flume.max_cell_courant
    control["maxAlphaCo"] = case.flume.courant
    control["maxDeltaT"] = interval
    control["functions"] = {
        name: {
            # probes read the cells' own values; sets interpolating at the same points cost a demo wave run
            # about a tenth more wall time than probes did
            "type": "probes",
            "libs": ["sampling"],
            # adjustableRunTime makes the time step land on every sampling time exactly
            "writeControl": "adjustableRunTime",
            "writeInterval": interval,
            "timeStart": start,
            "fields": fields,
            "#include": f'"{_write_probe_locations(case_dir, name, x, z)}"',
        }
        for name, fields, x, z, start in (
            # the record is made of full waves only, from the frame before them on (field_export); the
            # grid's frames before that are never read
            (KINEMATICS_PROBES, ["U", "alpha.water"], sampling.x, sampling.probe_z, _record_sampling_start(case)),
            # the gauges record the whole run, arrival and ramp included
            (SURFACE_PROBES, ["alpha.water"], sampling.gauge_x, sampling.gauge_z, 0.0),
        )
    }
    set_decomposition(case_dir, case.resources.openfoam_ranks)


def set_decomposition(case_dir: Path, ranks: int) -> None:
    """``system/decomposeParDict`` of the case in ``case_dir``: ``ranks`` slabs along the flume."""
    decompose = FoamFile(Path(case_dir) / "system" / "decomposeParDict")
    decompose["numberOfSubdomains"] = ranks
    decompose["coeffs"]["n"] = [ranks, 1, 1]


def _record_sampling_start(case: Case) -> float:
    """When the kinematics grid starts sampling: a sampling time at least one interval before full waves.

    v1912 samples first at the first time step at or after ``timeStart``, on the sampling grid or not;
    a start a hair before a sampling time (the steps land on those exactly) keeps the frames equally spaced.
    """
    interval = case.stages.export_interval
    frames = math.floor(case.full_waves_time / interval) - 1
    return max(0.0, (frames - START_MARGIN) * interval)


START_MARGIN = 1e-6
"""A sampling start this fraction of an interval before a sampling time (far below any time step)."""


def set_time_scheme(case_dir: Path, psi: float) -> None:
    """interFoam's ddt in the case ``case_dir``: Euler (psi = 0) or Crank-Nicolson off-centred by psi (U and alpha).

    v1912's MULES cannot sub-cycle a Crank-Nicolson alpha: one alpha step per time step then.
    """
    schemes = FoamFile(case_dir / "system" / "fvSchemes")
    schemes["ddtSchemes"] = {"default": ("CrankNicolson", psi) if psi > 0 else "Euler"}
    if psi > 0:
        solution = FoamFile(case_dir / "system" / "fvSolution")
        solution["solvers"][ALPHA_SOLVER]["nAlphaSubCycles"] = 1


ALPHA_SOLVER = '"alpha.water.*"'
"""fvSolution's entry of the alpha (MULES) controls."""
ISOADVECTOR = {"isoFaceTol": 1e-10, "surfCellTol": 1e-2, "nAlphaBounds": 3, "snapTol": 1e-12, "clip": True,
               "nAlphaSubCycles": 1}
"""interIsoFoam's alpha controls, those of v1912's own wave tutorial (interIsoFoam/waveExampleStreamFunction)."""


def set_solver(case_dir: Path, solver: Solver) -> None:
    """The OpenFOAM application of the case ``case_dir`` (controlDict's ``application``, which
    :func:`orchestrator.flow.wave_run.run_wave_case` runs), with isoAdvector's alpha controls for interIsoFoam."""
    FoamFile(case_dir / "system" / "controlDict")["application"] = solver
    if solver == "interIsoFoam":
        alpha = FoamFile(case_dir / "system" / "fvSolution")["solvers"][ALPHA_SOLVER]
        for key, value in ISOADVECTOR.items():
            alpha[key] = value


def _write_probe_locations(case_dir: Path, name: str, xs: np.ndarray, zs: np.ndarray) -> str:
    """``system/probes.<name>``: the ``probeLocations`` of xs x {0} x zs in the flume's centre plane, row by
    row (z outer, x inner), for the controlDict's function object to include. Written as text because
    foamlib parses a controlDict holding thousands of vectors slowly, at every later read."""
    points = "\n".join(f"({x!r} 0 {z!r})" for z in zs.tolist() for x in xs.tolist())
    path = case_dir / "system" / f"{PROBES_FILE}.{name}"
    path.write_text(f"probeLocations\n(\n{points}\n);\n")
    return path.name


PROBES_FILE = "probes"
"""Prefix of the files in system/ that hold each probes function object's locations."""
KINEMATICS_PROBES = "kinematics"
"""Function object probing U and alpha.water (output: postProcessing/kinematics/<start time>/<field>)."""
SURFACE_PROBES = "surface"
"""Function object probing the alpha.water columns of the surface gauges."""


def mound_d50(mound: Mound) -> float:
    """Mass-weighted mean stone diameter of the mound's gradation: sum(N r^3 2r) / sum(N r^3)."""
    weights = np.array([g.count * g.radius**3 for g in mound.gradation])
    diameters = np.array([2 * g.radius for g in mound.gradation])
    return float((weights * diameters).sum() / weights.sum())


def _mound_sources(case: Case, grid: FlumeGrid, classes: list[PorosityClass]) -> dict[str, dict]:
    """Drag (eq. 4-5 or van Gent) and C_M inertia per porosity class, for the case's porosity form."""
    if not classes:
        return {}
    porous = case.porous
    cells = np.concatenate([c.cells for c in classes])
    dx = grid.dx[cells % grid.nx]
    dz = grid.dz[cells // grid.nx]
    d50 = porous.d50 if porous.d50 is not None else (mound_d50(case.mound) if case.mound is not None else None)
    if porous.law == "van-gent" and d50 is None:
        raise CaseError("porous.d50 is needed for the van-gent law when the case has no [mound] gradation")
    return porous_fv_options(
        [(c.zone, c.porosity) for c in classes],
        porous.law,
        case.flume.porosity_model,
        a=porous.a,
        b=porous.b,
        d50=d50,
        c_d=case.morison.drag,
        # eq. 4-5 divide by the cell size: the porous cells' mean size (uniform dx; dz graded at most mildly)
        dx=float(dx.mean()),
        dz=float(dz.mean()),
        c_m=case.morison.inertia,
    )
