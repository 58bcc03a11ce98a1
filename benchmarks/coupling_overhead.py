"""Cost of the wave-force coupling: coupled DEM run / the same run of bare LIGGGHTS, paper's 2,100 particles.

Both runs start from the same particles (the paper's bed of 1,500 r = 1 cm spheres in 3 fixed rows,
300 x 2 cm and 300 x 1.5 cm stones in loose rows above it), one core, the same steps, one ``run``
each. The bare run has LIGGGHTS' own gravity, reduced to the buoyant weight, on the same masses.
The coupled run has LIGGGHTS call Python every ``COUPLING`` steps (``fix external pf/callback``
through the project's shim), which samples a wave field from a kinematics file at every stone and
evaluates eq. 7-9/29. Times are the children's loop times (start-up excluded), the best of
``REPEATS`` alternating runs each (the machine is shared). Last line: ``ratio: X`` (target <= 1.05).
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

from orchestrator.case.config import parse_case
from orchestrator.coupling.forces import inertial_density
from orchestrator.dem.job import DemResult, Forcing, case_domain, case_forcing, case_tables, prepare_job, run_job
from orchestrator.dem.mound import initial_state
from orchestrator.flow.kinematics import Kinematics

STEPS = 4000
REPEATS = 5
COUPLING = 100


def paper_case():
    return parse_case({
        "name": "benchmark",
        "flume": {"length": 14.0, "height": 0.9, "depth": 0.6, "dx": 0.02, "dz": 0.02},
        "waves": {"height": 0.2, "period": 2.0},
        "mound": {"toe": 5.0, "height": 0.35, "crest_width": 0.6, "offshore_slope": 2.0, "onshore_slope": 2.0,
                  "gradation": [{"radius": 0.02, "count": 300}, {"radius": 0.015, "count": 300}],
                  "bed_radius": 0.01, "bed_count": 1500, "bed_layers": 3, "porosity": 0.38},
        "monte_carlo": {"enabled": True},
        "stages": {"duration": 1.0, "wave_duration": 20.0, "coupling_interval": COUPLING},
    })


def wave_field(path: Path, length: float, depth: float, amplitude: float = 0.3) -> Path:
    """Wave-like kinematics (L 4 m, T 2 s, orbital speed ``amplitude``) on a 0.02 m grid, 2 s at
    0.01 s: an export of realistic size. Both runs print their mean kinetic energy (comparable work)."""
    x, z, t = np.arange(0.01, length, 0.02), np.arange(0.01, depth + 0.3, 0.02), np.arange(0.0, 2.0001, 0.01)
    k, w = 2 * np.pi / 4.0, np.pi
    phase = k * x[None, None, :] - w * t[:, None, None]
    decay = np.exp(k * (z[None, :, None] - depth))
    a = amplitude
    u = np.stack([a * decay * np.cos(phase), a * decay * np.sin(phase)], axis=-1)
    dudt = np.stack([a * w * decay * np.sin(phase), -a * w * decay * np.cos(phase)], axis=-1)
    # Water everywhere, as for the bare run's buoyant weight: the loose initial rows reach above the
    # still-water level, and stones falling through air would make the two runs' physics differ.
    alpha = np.ones((t.size, z.size, x.size))
    Kinematics(x=x, z=z, t=t, U=u, dUdt=dudt, alpha=alpha, porosity=np.ones((z.size, x.size)),
               eta_x=np.array([0.0]), eta=np.zeros((t.size, 1)), velocity="pore", depth=depth).save(path)
    return path


def main() -> None:
    case = paper_case()
    state, classes = initial_state(case)
    tables = case_tables(case, classes)
    dt = case.dem_timestep
    with tempfile.TemporaryDirectory(prefix="vofdem-bench-") as tmp:
        root = Path(tmp)
        kin = wave_field(root / "waves.npz", case.flume.length, case.flume.depth)
        water = case_forcing(case, kin)
        # The bare run falls like the coupled one in still water: same mass (added mass included),
        # gravity reduced to the buoyant weight's acceleration.
        density = inertial_density(water.rho_p, water.rho, water.c_m)
        dry = Forcing(mode="gravity", rho_p=density, g=water.g * (water.rho_p - water.rho) / density)
        best: dict[str, DemResult] = {}
        # Alternate and keep each one's fastest: the machine is shared, and a slow moment must not
        # land on one side only.
        for repeat in range(REPEATS):
            for name, forcing in (("bare", dry), ("coupled", water)):
                folder = root / f"{name}{repeat}"
                job = prepare_job(folder, state, tables, case_domain(case, state), dt=dt, duration=STEPS * dt,
                                  forcing=forcing, coupling_interval=COUPLING, extra=classes)
                result = run_job(job, folder, label=name, show_progress=sys.stdout.isatty())
                if name not in best or result.wall_seconds < best[name].wall_seconds:
                    best[name] = result
    for name, result in best.items():
        print(f"{name:8s} {state.count} particles, {result.steps} steps: {result.wall_seconds:.3f} s "
              f"(best of {REPEATS}), {result.particle_steps_per_second:.4g} particle-steps/s, "
              f"mean kinetic energy {result.kinetic_energy:.3g} J")
    print(f"coupling every {COUPLING} steps (dt = {dt:.3g} s); CPU-time ratio "
          f"{best['coupled'].cpu_seconds / best['bare'].cpu_seconds:.3f} (less sensitive to other load)")
    print(f"ratio: {best['coupled'].wall_seconds / best['bare'].wall_seconds:.3f}")


if __name__ == "__main__":
    main()
