"""A case of clumps (mound.shape = "clump") through `vofdem run` on the real solvers: its porosity counts each clump's
overlaps once, every stage's DEM goes on with the same rigid clumps, and the metrics count a clump as one stone."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from orchestrator.case.config import parse_case
from orchestrator.case.geometry import REGIONS
from orchestrator.coupling.bodies import LONE, Bodies
from orchestrator.coupling.particles import ParticleState
from orchestrator.coupling.porosity import PorosityField, case_porosity
from orchestrator.coupling.profile import mound_dn50, mound_stones, nominal_diameter
from tests.case.test_config import write_case
from tests.pipeline.test_pipeline import finish, reduced_demo, vofdem_run

pytestmark = pytest.mark.slow


def clump_demo() -> dict:
    """The reduced demo's case with 30 clumps of 1-1.2 cm grades (40 deg friction, no rolling resistance)."""
    data = reduced_demo()
    data["name"] = "clumps-reduced"
    data["mound"].update(shape="clump", gradation=[{"radius": 0.012, "count": 15}, {"radius": 0.01, "count": 15}])
    data["contact"].update(friction_angle=40.0, rolling_friction=0.0)
    return data


@pytest.fixture(scope="module")
def clump_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    case = write_case(tmp_path_factory.mktemp("case"), clump_demo())
    out = tmp_path_factory.mktemp("runs") / "clumps"
    finish(vofdem_run(case, out))
    return out


def sphere_gaps(state: ParticleState, bodies: Bodies) -> np.ndarray:
    """The distance of every sphere of a clump from its clump's first sphere."""
    member = np.flatnonzero(bodies.body != LONE)
    first = {b: row for row, b in reversed(list(zip(member, bodies.body[member])))}
    anchors = np.array([first[b] for b in bodies.body[member]])
    return np.linalg.norm(state.x[member] - state.x[anchors], axis=1)


def test_every_stage_goes_on_with_the_same_rigid_clumps(clump_run: Path) -> None:
    incipient = clump_run / "constant/mound/shaped/final.npz"
    bodies = Bodies.beside(incipient)
    assert bodies is not None and bodies.count > 0
    gaps = sphere_gaps(ParticleState.load(incipient), bodies)
    for stage in (1, 2):
        final = clump_run / f"constant/stage-{stage}/dem/final.npz"
        carried = Bodies.beside(final)
        assert carried is not None and np.array_equal(carried.body, bodies.body)
        assert np.allclose(sphere_gaps(ParticleState.load(final), bodies), gaps, atol=1e-9)


def test_the_porosity_counts_each_clumps_overlaps_once(clump_run: Path) -> None:
    case = parse_case(clump_demo())
    incipient = clump_run / "constant/mound/shaped/final.npz"
    state, bodies = ParticleState.load(incipient), Bodies.beside(incipient)
    saved = PorosityField.load(clump_run / "constant/mound-porosity/porosity.npz")
    union = case_porosity(case, state, None, bodies)
    summed = case_porosity(case, state, None)
    assert np.allclose(saved.solid_fraction, union.solid_fraction, rtol=0, atol=1e-12)
    # the spheres' sum counts the overlaps twice: more solid in the mound's cells than the union
    assert float(np.sum(summed.solid_fraction[saved.mound])) > 1.05 * float(np.sum(saved.solid_fraction[saved.mound]))


def test_the_metrics_count_a_clump_as_one_stone_of_its_own_volume(clump_run: Path) -> None:
    rows = json.loads((clump_run / "report/metrics.json").read_text())["rows"]
    incipient = clump_run / "constant/mound/shaped/final.npz"
    state, bodies = ParticleState.load(incipient), Bodies.beside(incipient)
    assert bodies is not None
    # a grade's clumps have its sphere's volume: D_n50 is the gradation's, not that of the clumps' smaller spheres
    assert rows[0]["dn50"] == pytest.approx(mound_dn50(state, bodies), rel=1e-12)
    assert rows[0]["dn50"] == pytest.approx(nominal_diameter(bodies.radius), rel=1e-12)
    assert rows[0]["dn50"] > 1.2 * nominal_diameter(mound_stones(state).radius)
    for row in rows:
        assert sum(row[f"count_{region}"] for region in REGIONS) == bodies.count
        assert row["displaced_over_0.5_dn50"] <= bodies.count
