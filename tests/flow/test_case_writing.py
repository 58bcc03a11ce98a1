"""The wave case writer without running the solver: refusals, rendered dictionaries."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from foamlib import FoamFile

from orchestrator.case.config import CaseError, parse_case
from orchestrator.flow.case_writing import (
    ALPHA_SOLVER,
    CASE_INFO,
    ISOADVECTOR,
    KINEMATICS_PROBES,
    SURFACE_PROBES,
    WaveCase,
    export_grid,
    mound_d50,
    mound_porosity,
    sponge_damping,
    write_wave_case,
)
from orchestrator.flow.mesh import FlumeGrid
from orchestrator.physics import relations

BASE = {
    "name": "writer-test",
    # 43 cells per wavelength: the writer's rules, not a wave to trust (flume.check_propagation off)
    "flume": {"length": 4.0, "height": 0.4, "depth": 0.3, "dx": 0.05, "dz": 0.01, "sponge_length": 1.0,
              "check_propagation": False},
    "waves": {"height": 0.08, "period": 1.4, "ramp_time": 1.0},
    "stages": {"duration": 2.0, "wave_duration": 5.2, "export_interval": 0.02},
}
MOUND = {
    "toe": 1.2, "height": 0.1, "crest_width": 0.2, "offshore_slope": 1.5, "onshore_slope": 1.5,
    "gradation": [{"radius": 0.02, "count": 40}, {"radius": 0.015, "count": 40}],
    "bed_radius": 0.01, "bed_count": 100, "bed_layers": 1, "porosity": 0.4,
}


def make_case(**sections):
    data = copy.deepcopy(BASE)
    for key, value in sections.items():
        if isinstance(value, dict) and isinstance(data.get(key), dict):
            data[key].update(value)
        else:
            data[key] = value
    return parse_case(data)


def test_theory_out_of_range_is_refused_by_the_case_model():
    with pytest.raises(CaseError, match="waves.theory"):
        make_case(waves={"height": 0.2, "period": 2.0, "theory": "StokesII"},
                  flume={"length": 10.0, "height": 0.8, "depth": 0.5, "dx": 0.05, "dz": 0.025})


def test_rendered_dictionaries_read_back(tmp_path):
    case = make_case(resources={"openfoam_ranks": 2})
    info = write_wave_case(case, tmp_path / "case")
    root = tmp_path / "case"
    inlet = FoamFile(root / "constant" / "waveProperties")["inlet"]
    assert inlet["waveModel"] == info.theory == "streamFunction"
    wave = relations.stream_function_wave(0.08, 1.4, 0.3)
    assert inlet["waveLength"] == pytest.approx(wave.wavelength) and inlet["uMean"] == pytest.approx(wave.mean_speed)
    assert np.allclose(inlet["Bjs"], wave.B) and np.allclose(inlet["Ejs"], wave.E)
    assert inlet["waveHeight"] == 0.08 and inlet["wavePeriod"] == 1.4 and inlet["rampTime"] == 1.0
    assert FoamFile(root / "constant" / "waveProperties")["outlet"]["waveModel"] == "shallowWaterAbsorption"
    control = FoamFile(root / "system" / "controlDict")
    assert control["endTime"] == 5.2 and control["adjustTimeStep"] in (True, "yes")
    assert control["maxCo"] == control["maxAlphaCo"] == case.flume.courant
    # the gauges sample throughout; the grid from a hair before a sampling time (so that v1912 samples on the
    # grid) that comes at least one frame before full waves (the record's dU/dt needs it) and not much earlier
    assert control["functions"][SURFACE_PROBES]["timeStart"] == 0.0
    frames = control["functions"][KINEMATICS_PROBES]["timeStart"] / 0.02
    assert 0 < math.ceil(frames) - frames < 1e-4
    assert case.full_waves_time - 0.06 < math.ceil(frames) * 0.02 <= case.full_waves_time - 0.02 + 1e-9
    grid = FlumeGrid.from_flume(case.flume)
    for name, x, z in ((KINEMATICS_PROBES, info.sample_x, info.probe_z), (SURFACE_PROBES, info.gauge_x, info.gauge_z)):
        sampler = control["functions"][name]
        assert sampler["type"] == "probes"
        assert sampler["writeControl"] == "adjustableRunTime" and sampler["writeInterval"] == 0.02
        # row by row at the cells' centres in the flume's centre plane, in a file the function object includes
        included = (root / "system" / sampler["#include"].strip('"')).read_text()
        assert included.startswith("probeLocations\n(") and included.endswith(");\n")
        points = np.loadtxt(included.translate(str.maketrans("()", "  ")).splitlines()[1:-1])
        assert points.shape == (len(x) * len(z), 3) and np.all(points[:, 1] == 0.0)
        assert np.array_equal(points[: len(x), 0], x) and np.all(np.isin(points[:, 2], grid.zc))
    # the probed rows reach the first cell centre above the highest export height
    assert info.probe_z[-2] < max(info.sample_z) <= info.probe_z[-1] or len(info.probe_z) == grid.nz
    # no mound: kinematics over the whole flume, a gauge in every column
    assert len(info.sample_x) == len(info.gauge_x) == 80 and len(info.sample_z) == 40
    transport = FoamFile(root / "constant" / "transportProperties")
    assert transport["water"]["rho"] == 1000.0 and transport["air"]["nu"] == 1.48e-5
    assert FoamFile(root / "system" / "decomposeParDict")["numberOfSubdomains"] == 2
    assert (root / "case.foam").is_file() and (root / CASE_INFO).is_file()
    assert WaveCase.load(root) == info


def _column_depths(root, grid: FlumeGrid) -> np.ndarray:
    alpha = np.asarray(FoamFile(root / "0" / "alpha.water")["internalField"]).reshape(grid.shape)
    return (alpha * grid.dz[:, None]).sum(axis=0)


@pytest.mark.parametrize("psi, ddt, sub_cycles", [(0.0, "Euler", 2), (0.4, ("CrankNicolson", 0.4), 1)])
def test_time_scheme_is_written_as_set(tmp_path, psi, ddt, sub_cycles):
    write_wave_case(make_case(flume={"crank_nicolson": psi}), tmp_path / "case")
    assert FoamFile(tmp_path / "case" / "system" / "fvSchemes")["ddtSchemes"]["default"] == ddt
    # Crank-Nicolson's alpha cannot be sub-cycled in v1912; Euler keeps the template's two sub-cycles
    alpha = FoamFile(tmp_path / "case" / "system" / "fvSolution")["solvers"][ALPHA_SOLVER]
    assert alpha["nAlphaSubCycles"] == sub_cycles


@pytest.mark.parametrize("solver", ["interFoam", "interIsoFoam"])
def test_solver_is_the_application_with_its_alpha_controls(tmp_path, solver):
    write_wave_case(make_case(flume={"solver": solver}), tmp_path / "case")
    assert FoamFile(tmp_path / "case" / "system" / "controlDict")["application"] == solver
    alpha = FoamFile(tmp_path / "case" / "system" / "fvSolution")["solvers"][ALPHA_SOLVER]
    assert ("isoFaceTol" in alpha) == (solver == "interIsoFoam")
    if solver == "interIsoFoam":
        assert alpha["surfCellTol"] == ISOADVECTOR["surfCellTol"] and alpha["nAlphaSubCycles"] == 1
    with pytest.raises(CaseError, match="solver"):
        make_case(flume={"solver": "interPhaseChangeFoam"})


def test_courant_number_is_the_adjustable_steps_limit(tmp_path):
    write_wave_case(make_case(flume={"courant": 0.35}), tmp_path / "case")
    control = FoamFile(tmp_path / "case" / "system" / "controlDict")
    assert control["maxCo"] == control["maxAlphaCo"] == 0.35
    # the cost estimate follows the step: Courant 0.2 takes 2.5 times the steps of 0.5
    hours = {co: make_case(flume={"courant": co}).estimates()["hours"][0] for co in (0.2, 0.5)}
    ratio = hours[0.2] / hours[0.5]
    assert ratio == pytest.approx(2.5, rel=0.05)


def test_the_cells_courant_number_may_exceed_the_surfaces(tmp_path):
    write_wave_case(make_case(flume={"courant": 0.2, "cell_courant": 0.4}), tmp_path / "case")
    control = FoamFile(tmp_path / "case" / "system" / "controlDict")
    assert control["maxCo"] == 0.4 and control["maxAlphaCo"] == 0.2


@pytest.mark.parametrize("key, flume", [("crank_nicolson", {"crank_nicolson": 1.5}), ("courant", {"courant": 0.0}),
                                        ("courant", {"courant": 1.2}), ("cell_courant", {"cell_courant": 1.2}),
                                        ("cell_courant", {"courant": 0.2, "cell_courant": 0.1})])
def test_time_scheme_outside_its_range_is_refused(key, flume):
    with pytest.raises(CaseError, match=key):
        make_case(flume=flume)


@pytest.mark.parametrize("depth", [0.3, 0.3037])
def test_still_water_depth_is_exact_even_off_the_grid_lines(tmp_path, depth):
    case = make_case(flume={"depth": depth})
    write_wave_case(case, tmp_path / "case")
    depths = _column_depths(tmp_path / "case", FlumeGrid.from_flume(case.flume))
    assert np.allclose(depths, depth, rtol=0, atol=1e-12)


def test_sponge_is_graded_and_only_at_the_outlet():
    x = np.linspace(0.025, 3.975, 80)
    sigma = sponge_damping(x, 4.0, 1.0, 1.4)
    assert np.all(sigma[x < 3.0] == 0) and np.all(sigma[x > 3.0] > 0)
    assert np.all(np.diff(sigma[x > 3.0]) >= 0) and sigma[-1] > 5 * sigma[x > 3.0][0]


def test_sponge_zones_become_drag_sources(tmp_path):
    write_wave_case(make_case(), tmp_path / "case")
    options = FoamFile(tmp_path / "case" / "constant" / "fvOptions")
    d = [options[k]["explicitPorositySourceCoeffs"]["d"][0] for k in options if str(k).startswith("sponge")]
    assert len(d) >= 5 and d == sorted(d)


def test_mound_porosity_covers_the_trapezoid_and_bed():
    case = make_case(mound=MOUND)
    mound = case.mound
    grid = FlumeGrid.uniform(4.0, 0.4, 0.005, 0.002)
    n = mound_porosity(mound, grid.x, grid.z)
    assert set(np.unique(n)) == {mound.porosity, 1.0}
    porous_area = (grid.areas() * (n < 1)).sum()
    bed = mound.bed_top * mound.trapezoid.footprint
    trapezoid = mound.height * (mound.trapezoid.footprint + mound.crest_width) / 2
    assert porous_area == pytest.approx(bed + trapezoid, rel=0.03)
    # nothing porous above the crest or offshore of the toe
    zc, xc = np.meshgrid(grid.zc, grid.xc, indexing="ij")
    assert np.all(n[zc > mound.bed_top + mound.height + 0.002] == 1)
    assert np.all(n[xc < mound.toe] == 1)


@pytest.mark.parametrize("form", ["geometric", "drag-only"])
def test_mound_case_has_zones_drag_and_inertia(tmp_path, form):
    case = make_case(mound=MOUND, flume={"porosity_model": form})
    info = write_wave_case(case, tmp_path / "case")
    root = tmp_path / "case"
    assert info.velocity == ("pore" if form == "geometric" else "superficial")
    assert info.porous_cells > 0
    # kinematics only around the mound (+- 2 mound heights) and up to h + H; gauges along the whole flume
    mound = case.mound
    assert min(info.sample_x) >= mound.toe - 2 * mound.height - 0.05
    assert max(info.sample_x) <= mound.toe + mound.trapezoid.footprint + 2 * mound.height + 0.05
    assert max(info.sample_z) <= case.flume.depth + case.waves.height + 0.02 and len(info.gauge_x) == 80
    options = FoamFile(root / "constant" / "fvOptions")
    drags = [k for k in options if str(k).endswith("Drag")]
    assert drags and "porousInertia" in options
    zones = (root / "constant" / "polyMesh" / "cellZones").read_text()
    assert all(options[k]["explicitPorositySourceCoeffs"]["cellZone"] in zones for k in drags)
    points = np.asarray(FoamFile(root / "constant" / "polyMesh" / "points")[None])
    thickness = points[:, 1].max() - points[:, 1].min()
    assert thickness == pytest.approx(case.flume.thickness)
    thin = np.unique(np.round(np.abs(points[:, 1]) * 2 / case.flume.thickness, 6))
    assert (0.4 in thin) == (form == "geometric")


@pytest.mark.parametrize("grading", [1.0, 4.0])
def test_export_heights_are_as_fine_as_the_cells_at_the_surface(grading):
    case = make_case(flume={"z_grading": grading})
    grid = FlumeGrid.from_flume(case.flume)
    sampling = export_grid(case, grid)
    heights = sampling.z
    spacing = np.diff(heights)
    assert np.allclose(spacing, spacing[0])
    # the gauges probe whole columns of cells, the kinematics the cells up to the export's top
    assert np.array_equal(sampling.gauge_z, grid.zc) and np.array_equal(sampling.probe_z, grid.zc)
    surface = grid.dz[int(np.searchsorted(grid.z, case.flume.depth)) - 1]
    if grading == 1.0:
        assert np.allclose(heights, grid.zc, atol=0.05 * surface) and heights.size == grid.nz
    else:
        assert spacing[0] <= surface and heights.size > grid.nz


def test_given_porosity_must_match_the_grid(tmp_path):
    case = make_case(porous={"d50": 0.03})
    grid = FlumeGrid.from_flume(case.flume)
    with pytest.raises(CaseError, match="shape"):
        write_wave_case(case, tmp_path / "a", porosity=np.ones((grid.nz + 1, grid.nx)))
    with pytest.raises(CaseError, match="porosity must lie"):
        write_wave_case(case, tmp_path / "b", porosity=np.zeros(grid.shape))
    porosity = np.ones(grid.shape)
    porosity[:5, 20:30] = 0.45
    info = write_wave_case(case, tmp_path / "c", porosity=porosity)
    assert info.porous_cells == 50


def test_existing_case_folder_is_not_overwritten(tmp_path):
    (tmp_path / "case").mkdir()
    (tmp_path / "case" / "keep").write_text("earlier result")
    with pytest.raises(FileExistsError):
        write_wave_case(make_case(), tmp_path / "case")
    assert (tmp_path / "case" / "keep").read_text() == "earlier result"


def test_d50_is_mass_weighted():
    mound = make_case(mound=MOUND).mound
    # equal counts of r = 0.02 and 0.015 m: weights 8 : 3.375 on diameters 0.04 and 0.03 m
    assert mound_d50(mound) == pytest.approx((8 * 0.04 + 3.375 * 0.03) / (8 + 3.375))
