"""Immersed grains over MPI ranks: a 3D pile slumping in a closed box of fluid, 1 and 2 ranks.

The dry channel of ``benchmarks/flow.py`` times the distributed grain solver
alone. Here the fluid, the coupling and the grains run together: a pile of
spheres (r = 1 mm, 2500 kg/m^3, friction 0.3) in the lower corner of a closed
40 x 80 x 40 mm box of a viscous fluid (1000 kg/m^3, 0.01 Pa s, cells of
3 mm: the fluid's iterative solver), slumping under gravity tilted sideways
(as ``tests/mpi/immersed_distributed.py``, in 3D), at zeta = 1e-7 m, for
``--steps`` steps of 1 ms. Three configs, each under ``mpirun -n k``:

* ``1 rank``: :class:`~gransuspension.GrainSolver`, the serial run;
* ``2 ranks, replicated grains``: the fluid distributed, every rank solving
  every contact (the coupling sums the grains' forces over the ranks);
* ``2 ranks, distributed grains``: :class:`~gransuspension.grains.DistributedGrainSolver`
  and :mod:`gransuspension.distcoupling` (each rank its own grains and ghosts).

Per config: wall seconds per step (the slowest rank's, median over the
steps after the first ``--skip``), the grain arrays' bytes of the largest rank
(distributed only), contact sweeps, and, to check that the three solve the same
problem, the pile's mean displacement along the tilt and its mean speed at the
end (they differ by the contact solve's own iterations to Eq. 15: a few zeta
per step, growing in a slump). Written to ``benchmarks/results/immersed_ranks.json``
with the commit, date and machine.

    python benchmarks/immersed_ranks.py [--steps 80 --skip 20]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent
RESULTS = ROOT / "results" / "immersed_ranks.json"
#: the box [m], cells [m], grain radius [m] and spacing of the pile's lattice [m], the pile's extent [m]
BOX, CELL, RADIUS, SPACING, PILE = (0.04, 0.08, 0.04), 0.003, 1e-3, 2.1e-3, (0.02, 0.045, 0.04)
RHO_P, RHO_F, ETA, FRICTION, ZETA, DT = 2500.0, 1000.0, 1e-2, 0.3, 1e-7, 1e-3
GRAVITY = (4.0, -9.81, 0.0)  # tilted towards +x: the pile slumps across the box
#: name: (ranks, distributed grains)
CONFIGS = {"1 rank": (1, False), "2 ranks, replicated grains": (2, False), "2 ranks, distributed grains": (2, True)}


def pile(seed: int = 0) -> np.ndarray:
    """(N, 3) centres [m] of the pile: a cubic lattice in the box's lower corner, jittered by 2 % of r."""
    rng = np.random.default_rng(seed)
    axes = [np.arange(RADIUS * 1.05, extent - RADIUS, SPACING) for extent in PILE]
    x = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return x + rng.uniform(-0.02 * RADIUS, 0.02 * RADIUS, x.shape)


def build(distributed: bool):
    """The scene's :class:`~gransuspension.simulation.Simulation` (on MPI.COMM_WORLD)."""
    from gransuspension import Boundaries, Grains, GrainSolver
    from gransuspension.grains import DistributedGrainSolver
    from gransuspension.scenes import fluid_box
    from gransuspension.simulation import Simulation

    x = pile()
    grains = Grains(3)
    grains.add(x, np.full(len(x), RADIUS), density=RHO_P)
    walls = Boundaries(3)
    walls.add_box((0.0, 0.0, 0.0), BOX, friction=FRICTION)
    fluid = fluid_box(BOX, CELL, density=RHO_F, viscosity=ETA, gravity=GRAVITY, solver="auto")
    kind = DistributedGrainSolver if distributed else GrainSolver
    return Simulation(kind(grains, walls, gravity=GRAVITY, friction=FRICTION, tolerance=ZETA), fluid)


def worker(distributed: bool, steps: int, skip: int) -> dict | None:
    """Run one config on MPI.COMM_WORLD; its numbers on rank 0, None elsewhere."""
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    sim = build(distributed)
    gs = sim.grains

    def totals():  # (grains, sum of x, sum of |u|) over the grains, whoever holds them
        g = gs.grains
        local = np.array([g.n, g.x[:, 0].sum(), np.linalg.norm(g.u, axis=1).sum()])
        return comm.allreduce(local) if distributed else local

    n, x0, _ = totals()
    wall, sweeps, grain_bytes = [], [], []
    for _ in range(steps):
        comm.Barrier()
        tic = time.perf_counter()
        info = sim.step(DT)
        wall.append(comm.allreduce(time.perf_counter() - tic, op=MPI.MAX))
        sweeps.append(float(info.grains.sweeps))
        if distributed:
            grain_bytes.append(comm.allreduce(gs.grain_bytes(), op=MPI.MAX))
    n, x1, speed = totals()
    if comm.rank != 0:
        return None
    w = slice(skip, None)
    return {
        "ranks": comm.size, "distributed": distributed, "n_grains": int(n),
        "vertices": int(sim.fluid.mesh.geometry.index_map().size_global),
        "fluid_solver": sim.fluid.linear.name,
        "seconds_per_step": float(np.median(wall[w])), "sweeps": float(np.median(sweeps[w])),
        "grain_bytes_per_rank": int(max(grain_bytes)) if grain_bytes else None,
        "mean_displacement_x": float((x1 - x0) / n), "mean_speed_end": float(speed / n),
        "converged": bool(info.grains.converged),
    }  # fmt: skip


def run(config: str, a) -> dict:
    """One config through mpirun (1 rank: the script alone); its numbers."""
    ranks, distributed = CONFIGS[config]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "case.json"
        mpirun = [] if ranks == 1 else [str(Path(sys.executable).parent / "mpirun"), "-n", str(ranks)]
        cmd = [*mpirun, sys.executable, __file__, "--worker", str(out), "--steps", str(a.steps), "--skip", str(a.skip)]
        if distributed:
            cmd.append("--distributed")
        subprocess.run(cmd, check=True)
        return json.loads(out.read_text())


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=80, help="steps of 1 ms per config")
    ap.add_argument("--skip", type=int, default=20, help="steps left out of the median (the start)")
    ap.add_argument("--output", default=str(RESULTS))
    ap.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--distributed", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if not 0 <= a.skip < a.steps:
        raise SystemExit(f"--skip {a.skip}: must be in [0, --steps = {a.steps})")
    if a.worker is not None:
        o = worker(a.distributed, a.steps, a.skip)
        if o is not None:
            Path(a.worker).write_text(json.dumps(o))
        return
    from flow import stamp  # benchmarks/ is the script's directory

    st = stamp()  # the code that runs: taken before the runs
    cases = []
    for config in CONFIGS:
        print(config, flush=True)
        o = run(config, a)
        print(f"  {o['seconds_per_step']:.3f} s/step, {o['sweeps']:.0f} sweeps, displacement "
              f"{o['mean_displacement_x'] * 1e3:.4f} mm, speed {o['mean_speed_end'] * 1e3:.3f} mm/s", flush=True)  # fmt: skip
        cases.append({"config": config, **o})
    one = cases[0]
    for c in cases[1:]:
        c["time_over_one_rank"] = c["seconds_per_step"] / one["seconds_per_step"]
        c["displacement_rel_diff"] = c["mean_displacement_x"] / one["mean_displacement_x"] - 1.0
    out = dict(st, steps=a.steps, skip=a.skip, zeta=ZETA, dt=DT, cases=cases)
    Path(a.output).parent.mkdir(parents=True, exist_ok=True)
    Path(a.output).write_text(json.dumps(out, indent=1))
    print(f"wrote {a.output}")


if __name__ == "__main__":
    main()
