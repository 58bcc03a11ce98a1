"""Wall time of a storm of distinct waves: cases/stability at H_m0 = 0.14 m, every step, on this machine's cores.

The case's mound (built and settled as a run builds it) under a JONSWAP storm of ``--waves`` waves (T_m02; default
WAVES: five 80 s sea realisations), one variant (constant coefficients), ``stages.rebuild = "adaptive"``: each
realisation a wave run over the mound as it then stands, its DEM continuing the previous one's, the porosity
rebuilt after each (orchestrator.pipeline.storms). Each wave run on all of the machine's cores
(``resources.openfoam_ranks``; ``--ranks 1`` runs it on one and the next realisation's ahead on the other):
nearly every realisation of this storm changes the mound past the tolerances, so a realisation run ahead over
the mound as it stood is mostly thrown away. Everything `vofdem run` does is timed, from the empty run folder to
the report: the mound, every wave run, every DEM and rebuild. The cost of a storm grows with its number of
realisations, so 1000 waves take 1000 / waves times the measured wall time: the figure is that linear scaling,
said in the output (the run itself must be at least 200 waves). Last line: ``minutes_per_1000_distinct_waves: X`` (must be <= 120, aim <= 60).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from orchestrator.case.config import load_case
from orchestrator.case.shipped import shipped
from orchestrator.pipeline.stages import run_case

WAVES = 230
HEIGHT = 0.14
STORM = 1000


def storm_case(waves: int, ranks: int) -> str:
    """The benchmark's case file: cases/stability at H_m0 = HEIGHT, a storm of ``waves`` waves, one variant,
    its wave runs on ``ranks`` MPI ranks."""
    import tomli_w

    case = load_case(shipped("cases") / "stability" / "case.toml")
    data = case.model_dump(mode="json", exclude_none=True)
    data["name"] = "storm-distinct"
    data["waves"]["height"] = HEIGHT
    data["monte_carlo"]["enabled"] = False
    data["stages"].update(count=1, number_of_waves=float(waves), rebuild="adaptive")
    data["resources"] = {**data.get("resources", {}), "openfoam_ranks": ranks}
    return tomli_w.dumps(data)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--waves", type=int, default=WAVES, help=f"waves of the storm run (>= 200; default {WAVES})")
    parser.add_argument("--ranks", type=int, default=os.cpu_count() or 1,
                        help="MPI ranks of each wave run (default: this machine's cores)")
    parser.add_argument("--keep", type=Path, help="run in this (new) folder and keep it")
    args = parser.parse_args()
    if args.waves < 200:
        parser.error(f"--waves = {args.waves}: the storm must be at least 200 waves long")
    with tempfile.TemporaryDirectory(prefix="vofdem-storm-distinct-") as tmp:
        root = args.keep or Path(tmp) / "run"
        case_file = Path(tmp) / "case.toml"
        case_file.write_text(storm_case(args.waves, args.ranks))
        wall0 = time.perf_counter()
        run, stages = run_case(case_file, root, show_progress=False)
        wall = time.perf_counter() - wall0
        journal = json.loads((root / "journal.json").read_text())
    kinds = {kind: sum(r["seconds"] for name, r in journal.items() if name.endswith(kind)) / 60
             for kind in ("waves", "dem", "porosity", "mound")}
    rebuilds = sum(bool(r.get("rebuild")) for name, r in journal.items() if name.endswith("/porosity"))
    discarded = sum(1 for name in journal if name.startswith("discarded/"))
    ranks = f"{args.ranks} rank{'s' if args.ranks > 1 else ''}"
    print(f"{args.waves} waves of H_m0 = {HEIGHT} m in {len(stages)} sea realisations on {run.case.resources.core_budget} "
          f"cores, wave runs on {ranks}: {wall / 60:.1f} min wall; steps' minutes: "
          + ", ".join(f"{k} {v:.1f}" for k, v in kinds.items())
          + f"; {rebuilds} rebuilds, {discarded} wave runs run ahead and discarded")
    print(f"scaled linearly from {args.waves} to {STORM} waves")
    print(f"minutes_per_1000_distinct_waves: {wall / 60 * STORM / args.waves:.1f}")


if __name__ == "__main__":
    main()
