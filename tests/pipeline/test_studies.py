"""Study files: the design (grid, LHS, Sobol, ensembles), member validation, bad input, the tables."""

from __future__ import annotations

import json
import socket
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import tomli_w
from typer.testing import CliRunner

from orchestrator.case.config import load_case
from orchestrator.cli import app
from orchestrator.pipeline.studies import Ensemble, Study, StudyError, design_points, ensemble_seeds, members_of
from orchestrator.pipeline.cluster import QUIET_WORKERS, Cluster, cluster_client, quiet_worker_env
from orchestrator.pipeline.study_tables import ensemble_statistics

ROOT = Path(__file__).resolve().parents[2]
DEMO = ROOT / "tests" / "data" / "regular.toml"
runner = CliRunner()


def study(**fields) -> Study:
    return Study.model_validate({"name": "s", "case": str(DEMO), **fields})


def write_study(folder: Path, data: dict) -> Path:
    path = folder / "study.toml"
    path.write_text(tomli_w.dumps({"name": "s", "case": str(DEMO), **data}))
    return path


def refused(tmp_path: Path, data: dict, *fragments: str, options: tuple[str, ...] = ()) -> str:
    out = tmp_path / "out"
    result = runner.invoke(app, ["study", str(write_study(tmp_path, data)), "--out", str(out), *options])
    text = " ".join(result.output.split())
    assert result.exit_code == 2, text
    assert "Traceback" not in text
    for fragment in fragments:
        assert fragment in text, f"{fragment!r} not in {text!r}"
    assert not out.exists(), "a refused study must start nothing"
    return text


def test_grid_is_the_full_factorial_of_values_and_ranges() -> None:
    points = design_points(study(axis=[{"key": "waves.height", "values": [0.08, 0.1]},
                                       {"key": "contact.friction_angle", "range": [25, 35], "steps": 3}]))
    assert points == [{"waves.height": h, "contact.friction_angle": f} for h in (0.08, 0.1) for f in (25, 30, 35)]


@pytest.mark.parametrize("method", ["lhs", "sobol"])
def test_samples_fill_the_ranges_and_repeat_with_the_seed(method: str) -> None:
    s = study(sampling={"method": method, "size": 8, "seed": 3},
              axis=[{"key": "waves.height", "range": [0.06, 0.12]}, {"key": "contact.stiffness", "range": [5e3, 2e4]}])
    points = design_points(s)
    assert points == design_points(s) and len(points) == 8
    h = np.array([p["waves.height"] for p in points])
    k = np.array([p["contact.stiffness"] for p in points])
    assert h.min() >= 0.06 and h.max() <= 0.12 and k.min() >= 5e3 and k.max() <= 2e4
    # Latin hypercube and a scrambled Sobol' sample of 2^3 points: one point in each eighth of each range
    assert sorted(np.floor((h - 0.06) / 0.06 * 8).astype(int)) == list(range(8))
    assert sorted(np.floor((k - 5e3) / 1.5e4 * 8).astype(int)) == list(range(8))
    other = design_points(s.model_copy(update={"sampling": s.sampling.model_copy(update={"seed": 4})}))
    assert other != points


def test_ensemble_seeds_are_derived_and_stable_when_members_are_added() -> None:
    four, six = ensemble_seeds(Ensemble(members=4, seed=7)), ensemble_seeds(Ensemble(members=6, seed=7))
    assert six[:4] == four and len(set(six)) == 6
    assert ensemble_seeds(Ensemble(members=4, seed=8)) != four


def test_members_keep_their_ids_when_an_axis_grows() -> None:
    small = members_of(study(axis=[{"key": "waves.height", "values": [0.1, 0.12]}], ensemble={"members": 2}))
    large = members_of(study(axis=[{"key": "waves.height", "values": [0.1, 0.11, 0.12]}], ensemble={"members": 3}))
    assert {m.id for m in small} < {m.id for m in large} and len(large) == 9
    member = large[0]
    assert member.coefficients == "random" and member.case.monte_carlo.enabled
    assert member.case.monte_carlo.seed == member.seed == ensemble_seeds(Ensemble(members=3))[member.replica]
    # the demo asks for 2 OpenFOAM ranks; a member gets its worker's share (workers.cores = 1)
    assert member.case.resources.openfoam_ranks == 1


def test_per_stage_wave_keys_can_be_varied() -> None:
    members = members_of(study(case={**_demo(), "stages": {**_demo()["stages"], "waves": [{}, {"height": 0.1}]}},
                               axis=[{"key": "stages.waves.1.height", "values": [0.12, 0.1]}]))
    assert [m.case.stage_waves(1).height for m in members] == [0.12, 0.1]
    assert all(m.case.stage_waves(0).height == _demo()["waves"]["height"] for m in members)


def _demo() -> dict:
    import tomllib

    return tomllib.loads(DEMO.read_text())


def test_invalid_member_refuses_the_study_naming_member_key_value_and_rule(tmp_path: Path) -> None:
    text = refused(tmp_path, {"axis": [{"key": "waves.height", "values": [0.1, 0.5]}]},
                   "1 invalid member", "{'waves.height': 0.5}", "waves.height = 0.5 m breaks", "Miche")
    assert "0.1}" not in text


@pytest.mark.parametrize(("axis", "fragments"), [
    ({"key": "waves.heigth", "values": [0.1]}, ("waves.heigth", "'heigth' is not a case key")),
    ({"key": "stages.waves.x.height", "values": [0.1]}, ("'x' is not a case key",)),
    ({"key": "waves.height", "values": []}, ("values is empty",)),
    ({"key": "waves.height", "range": [0.1, 0.05], "steps": 3}, ("low < high",)),
    ({"key": "waves.height", "range": [0.05, 0.1]}, ("a range on a grid needs steps",)),
])
def test_bad_axis_is_refused(tmp_path: Path, axis: dict, fragments: tuple[str, ...]) -> None:
    refused(tmp_path, {"axis": [axis]}, *fragments)


def test_empty_ensemble_and_unknown_study_keys_are_refused(tmp_path: Path) -> None:
    refused(tmp_path, {"ensemble": {"members": 0}}, "ensemble.members = 0", "greater than 0")
    refused(tmp_path, {"ensembel": {"members": 2}}, "ensembel", "unknown key")
    refused(tmp_path, {"sampling": {"method": "lhs", "size": 4}, "axis": [{"key": "waves.height", "values": [0.1]}]},
            "lhs sampling needs a range")


def test_member_ranks_above_the_worker_share_are_refused(tmp_path: Path) -> None:
    refused(tmp_path, {"axis": [{"key": "resources.openfoam_ranks", "values": [1, 2]}]},
            "resources.openfoam_ranks = 2 exceeds the worker's share, workers.cores = 1")


def test_slurm_without_sbatch_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PATH", str(tmp_path))
    refused(tmp_path, {}, "--slurm: no sbatch on PATH", options=("--slurm",))


def test_unreachable_scheduler_is_refused(tmp_path: Path) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    refused(tmp_path, {}, f"--scheduler tcp://127.0.0.1:{port}: cannot reach the dask scheduler",
            options=("--scheduler", f"tcp://127.0.0.1:{port}"))


def test_local_workers_run_without_profiler_and_fast_ticks(tmp_path: Path) -> None:
    """The workers only wait on member processes: dask's 10 ms profiler and 20 ms tick are off / slowed."""
    import dask

    def settings() -> dict:
        return {key: dask.config.get(key) for key in QUIET_WORKERS}

    with cluster_client(Cluster(2), tmp_path) as client:
        seen = client.run(settings)
    assert len(seen) == 2
    assert all(values == QUIET_WORKERS for values in seen.values())


def test_slurm_workers_get_the_quiet_settings_from_their_environment() -> None:
    """The variables a Slurm job exports read back, through dask's own parser, as the same settings."""
    import dask

    read = dask.config.collect_env(quiet_worker_env())
    for key, value in QUIET_WORKERS.items():
        assert dask.config.get(key, config=read) == value, key


def test_ensemble_statistics_per_point_and_stage() -> None:
    rng = np.random.default_rng(1)
    values = rng.normal(size=(2, 5))
    table = pd.DataFrame([{"point": f"p{i}", "waves.height": h, "member": f"m{i}{j}", "replica": j, "seed": j,
                           "variant": "random", "stage": 1, "damage_level": values[i, j]}
                          for i, h in enumerate((0.08, 0.1)) for j in range(5)])
    stats = ensemble_statistics(table, ["waves.height"])
    assert list(stats["point"]) == ["p0", "p1"] and set(stats["metric"]) == {"damage_level"}
    np.testing.assert_allclose(stats["mean"], values.mean(axis=1))
    np.testing.assert_allclose(stats["std"], values.std(axis=1, ddof=1))
    np.testing.assert_allclose(stats["p05"], np.quantile(values, 0.05, axis=1))
    np.testing.assert_allclose(stats["p95"], np.quantile(values, 0.95, axis=1))
    assert list(stats["members"]) == [5, 5]


def test_shipped_studies_are_valid() -> None:
    from orchestrator.pipeline.studies import load_study

    shipped = sorted((ROOT / "studies").glob("*.toml"))
    assert {p.stem for p in shipped} >= {"wave-height", "ensemble"}
    for path in shipped:
        members = members_of(load_study(path), path)
        assert members, path
    wave = members_of(load_study(ROOT / "studies" / "wave-height.toml"), ROOT / "studies" / "wave-height.toml")
    assert len({m.case.waves.height for m in wave}) >= 4
    ensemble = members_of(load_study(ROOT / "studies" / "ensemble.toml"), ROOT / "studies" / "ensemble.toml")
    assert len(ensemble) >= 8 and len({m.seed for m in ensemble}) == len(ensemble)
    assert json.dumps([m.values for m in ensemble]) == json.dumps([{}] * len(ensemble))


def test_member_folder_from_another_base_case_is_refused_before_anything_runs(tmp_path: Path) -> None:
    from orchestrator.runtime.runfolder import RunFolder

    axis = [{"key": "waves.height", "values": [0.1]}]
    member = members_of(study(axis=axis))[0]
    case_file = tmp_path / "member.toml"
    case_file.write_text(tomli_w.dumps(member.case.model_dump(mode="json", exclude_none=True)))
    RunFolder.open(tmp_path / "out" / "members" / member.id, case_file).close()
    base = {**_demo(), "fluid": {"density": 1025.0}}
    path = write_study(tmp_path, {"case": base, "axis": axis})
    result = runner.invoke(app, ["study", str(path), "--out", str(tmp_path / "out")])
    text = " ".join(result.output.split())
    assert result.exit_code == 2, text
    assert f"member {member.id}" in text and "fluid.density: 1000.0 -> 1025.0" in text
    assert not (tmp_path / "out" / "study.json").exists()


def test_a_stage_wave_key_needs_the_list_in_the_base_case(tmp_path: Path) -> None:
    refused(tmp_path, {"axis": [{"key": "stages.waves.1.height", "values": [0.1]}]},
            "stages.waves.1.height: the base case has no such list item")


def test_a_wave_theory_out_of_its_range_is_refused_before_the_run(tmp_path: Path) -> None:
    refused(tmp_path, {"axis": [{"key": "waves.theory", "values": ["auto", "StokesI"]}]},
            "1 invalid member", "{'waves.theory': 'StokesI'}", "waves.theory = 'StokesI' is outside its validity range")


def test_a_shipped_case_by_name_is_a_base_case_and_a_missing_one_is_refused() -> None:
    members = members_of(Study.model_validate({"name": "s", "case": "demo"}))
    assert len(members) == 1 and members[0].case.waves == load_case("demo").waves
    with pytest.raises(StudyError, match="case = 'no-such-case': .*no such case file"):
        members_of(Study.model_validate({"name": "s", "case": "no-such-case"}))


def test_a_random_only_member_builds_its_own_mound() -> None:
    shared = {**_demo(), "monte_carlo": {**_demo()["monte_carlo"], "shared_mound": True}}
    members = members_of(study(case=shared, ensemble={"members": 2}))
    assert all(m.coefficients == "random" and not m.case.monte_carlo.shared_mound for m in members)
    both = members_of(study(case=shared, coefficients="both"))
    assert both[0].case.monte_carlo.shared_mound


def test_random_coefficients_of_a_case_without_monte_carlo_are_refused() -> None:
    plain = {**_demo(), "monte_carlo": {**_demo()["monte_carlo"], "enabled": False, "shared_mound": False}}
    with pytest.raises(StudyError, match="--coefficients random: the case has monte_carlo.enabled = false"):
        members_of(study(case=plain, coefficients="random"))
    assert members_of(study(case=plain, ensemble={"members": 2}))  # an ensemble turns Monte Carlo on itself
