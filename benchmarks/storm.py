"""Wall time of a storm: 1000 waves (T = 2 s) on the kim2008 mound, the automatic DEM step, 2 cores.

The mound of cases/kim2008 (2,100 particles: 1,500 held-fixed bed spheres, 600 stones) is built as a run
builds it (orchestrator.dem.mound.build_mound: poured into its formwork, trimmed, settled in still water),
with the case's contacts and ``contact.timestep = "auto"`` (a tenth of sqrt(m_min / K_max) of the mobile
stones). Its DEM then runs ``WAVES`` waves as one long stage would (orchestrator.dem.job.run_dem_stage:
the periodic wave record repeated, an output every wave, a LIGGGHTS restart every 10): on the case's
LIGGGHTS rank (``--ranks 2``: two, 1.57x faster than one for these ~600 moving stones on a quiet machine). The record is a linear (Airy) wave of the kim2008 height and period on the export
grid of a real one (--kinematics takes the kinematics.npz of a real kim2008 wave run instead).

Once the mound has settled the cost per wave is steady (the same particles, contacts and coupling
every period), so 1000 waves take 1000 / WAVES times the measured wall time: the figure is that linear
scaling, said in the output. Start-up of the DEM child (about a second) is left out, the mound build
is timed apart. Last line: ``minutes_per_1000_waves: X`` (aim <= 60).

``--shape clump`` builds and runs the same storm on the mound as rigid clumps (``mound.shape = "clump"``, one LIGGGHTS
rank, as a job with clumps runs) right after the spheres, the spheres' figure measured in the same run beside it;
the last line is then the clumps' figure, the spheres' and their ratio (aim for clumps: <= 3x the spheres').
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

from orchestrator.case.config import Case, load_case
from orchestrator.case.shipped import shipped
from orchestrator.dem.job import run_dem_stage
from orchestrator.dem.mound import build_mound

sys.path.insert(0, str(Path(__file__).resolve().parent))
from coupling_overhead import wave_field  # noqa: E402  (the benchmarks' shared synthetic record)

WAVES = 50
STORM = 1000


def storm_case(ranks: int | None = None, shape: str = "sphere") -> Case:
    case = load_case(shipped("cases") / "kim2008" / "case.toml")
    case = case.model_copy(update={"mound": case.mound.model_copy(update={"shape": shape})})
    stages = case.stages.model_copy(update={"duration": None, "number_of_waves": float(WAVES), "count": 1,
                                            "output_interval": case.waves.period, "restart_interval": 10})
    contact = case.contact.model_copy(update={"timestep": "auto"})
    resources = case.resources.model_copy(update={"liggghts_ranks": ranks or case.resources.liggghts_ranks})
    return case.model_copy(update={"stages": stages, "contact": contact, "resources": resources})


def storm(case: Case, root: Path, kinematics: Path | None) -> float:
    """Build the mound, run its storm, print what it cost; returns the minutes per STORM waves."""
    period = case.waves.period
    wall0 = time.perf_counter()
    start, report = build_mound(case, root / "mound")
    build = time.perf_counter() - wall0
    # Airy orbital speed at the surface, pi H / T, on the record's grid
    record = kinematics or wave_field(root / "waves.npz", case.flume.length, case.flume.depth,
                                      amplitude=math.pi * case.waves.height / period)
    result = run_dem_stage(case, record, start, root / "storm", show_progress=sys.stdout.isatty())
    waves = result.steps * case.dem_timestep / period
    per_wave = result.wall_seconds / waves
    shape = case.mound.shape
    print(f"{shape}s: mound built and settled in {build:.0f} s ({report.stones_placed} stones placed, lost "
          f"{report.lost})")
    print(f"{shape}s: {waves:.1f} waves of T = {period} s after settling: {result.steps} steps of "
          f"{case.dem_timestep:.3g} s on {case.resources.liggghts_ranks} LIGGGHTS ranks, {result.wall_seconds:.1f} s "
          f"wall, {result.particle_steps_per_second:.3g} particle-steps/s, "
          f"record {'from ' + str(kinematics) if kinematics else 'linear (Airy), synthetic'}")
    print(f"{shape}s: scaled linearly from {waves:.1f} to {STORM} waves: {per_wave:.2f} s per wave; from the CPU "
          f"time of LIGGGHTS rank 0 ({result.cpu_seconds:.1f} s: its own work, not its waits for a core or the other "
          f"rank): {result.cpu_seconds / waves * STORM / 60:.1f} min per {STORM} waves")
    return per_wave * STORM / 60


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kinematics", type=Path, help="kinematics.npz of a real kim2008 wave run")
    parser.add_argument("--ranks", type=int, help="LIGGGHTS ranks of the spheres (default: the case's, 1)")
    parser.add_argument("--shape", choices=("sphere", "clump"), default="sphere",
                        help="clump: the clumps' storm beside the spheres'")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="vofdem-storm-") as tmp:
        spheres = storm(storm_case(args.ranks), Path(tmp) / "spheres", args.kinematics)
        if args.shape == "sphere":
            print(f"minutes_per_1000_waves: {spheres:.1f}")
            return
        clumps = storm(storm_case(1, "clump"), Path(tmp) / "clumps", args.kinematics)
    print(f"minutes_per_1000_waves: {clumps:.1f} (clumps; spheres {spheres:.1f} in the same run: {clumps / spheres:.2f}x, "
          f"aim <= 3x)")


if __name__ == "__main__":
    main()
