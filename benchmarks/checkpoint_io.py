"""Checkpoint size and write / restart times: this code against another commit's, on 1 and 2 ranks.

    python benchmarks/checkpoint_io.py --baseline a9ef427      # writes benchmarks/results/checkpoint_io.json

The immersed box of tests/mpi/restart_parallel.py on a finer mesh (``--h``):
a few steps, then ``repeat`` checkpoints (``Simulation.checkpoint``, timed,
the median kept) and as many restarts of a fresh scene from the last one
(``Simulation.restart``: read, check, load; timed, the median kept). Each case
runs in its own process (``mpirun -n`` ranks), with the package of this tree
or, for the baseline, of ``git archive <commit>`` on ``PYTHONPATH``. Sizes are
the bytes of the checkpoint (a folder's files, or the one file of the old
layout). One thread per process; the machine's other jobs make the times
indicative: compare ratios within one run.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def case(h, steps, repeat, folder):
    """One case, under mpirun: rank 0 prints its numbers as a JSON line."""
    import numpy as np
    from mpi4py import MPI

    from gransuspension import Boundaries, Grains, GrainSolver
    from gransuspension.scenes import fluid_box
    from gransuspension.simulation import Simulation

    comm = MPI.COMM_WORLD

    # the scene of tests/mpi/restart_parallel.py, written out here: that script imports modules a
    # baseline commit's package may lack, and this case runs against it too
    def build():
        fluid = fluid_box([0.03, 0.04], h, density=1000.0, viscosity=5e-3, gravity=[0, -9.81], solver="direct")
        rng = np.random.default_rng(11)
        n = 60
        i, j = np.divmod(np.arange(n), 10)
        x = np.column_stack([0.006 + 0.002 * j, 0.02 + 0.0018 * i]) + rng.uniform(-2e-4, 2e-4, (n, 2))
        grains = Grains(2)
        grains.add(x, np.full(n, 5e-4), density=2500.0)
        walls = Boundaries(2)
        walls.add_box((0.0, 0.0), (0.03, 0.04), friction=0.3)
        gs = GrainSolver(grains, walls, gravity=[0, -9.81], friction=0.3, tolerance=1e-8)
        return Simulation(gs, fluid, seed=4)

    sim = build()
    sim.run(steps * 2e-3, 2e-3)
    folder = Path(folder)
    writes, path = [], None
    for k in range(repeat):
        path = folder / f"ck{k}" / "checkpoint_000000001.gsck"
        comm.Barrier()
        t0 = time.perf_counter()
        sim.checkpoint(path)
        comm.Barrier()
        writes.append(time.perf_counter() - t0)
    reads = []
    for _ in range(repeat):
        fresh = build()
        comm.Barrier()
        t0 = time.perf_counter()
        fresh.restart(path)
        comm.Barrier()
        reads.append(time.perf_counter() - t0)
    if comm.rank == 0:
        files = [p for p in path.rglob("*") if p.is_file()] if path.is_dir() else [path]
        n_dofs = (
            sim.fluid.w.function_space.dofmap.index_map.size_global * sim.fluid.w.function_space.dofmap.index_map_bs
        )
        print(json.dumps({"ranks": comm.size, "fluid_dofs_w": int(n_dofs), "bytes": sum(p.stat().st_size for p in files),
                          "files": sorted(p.name for p in files),
                          "write_seconds_median": statistics.median(writes),
                          "restart_seconds_median": statistics.median(reads), "repeat": repeat}))  # fmt: skip


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--baseline", default=None, help="a git commit to compare with (its package from git archive)")
    ap.add_argument("--h", type=float, default=5e-4, help="the fluid mesh's cell size [m]")
    ap.add_argument("--steps", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--ranks", default="1,2")
    ap.add_argument("--output", default=str(Path(__file__).parent / "results" / "checkpoint_io.json"))
    ap.add_argument("--case", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.case:
        case(a.h, a.steps, a.repeat, a.case)
        return
    from gransuspension.provenance import stamp

    st = stamp()
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    mpirun = Path(sys.executable).parent / "mpirun"
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        codes = [("this", None)]
        if a.baseline:
            src = Path(tmp) / "baseline"
            src.mkdir()
            archive = subprocess.run(["git", "archive", a.baseline, "gransuspension", "forms", "meshes"], cwd=ROOT,
                                     check=True, capture_output=True).stdout  # fmt: skip
            with tarfile.open(fileobj=__import__("io").BytesIO(archive)) as t:
                t.extractall(src, filter="data")
            # the package's forms and meshes subpackages, as the editable install maps them
            (src / "gransuspension" / "forms").symlink_to(src / "forms")
            (src / "gransuspension" / "meshes").symlink_to(src / "meshes")
            codes.append((a.baseline, src))
        for label, src in codes:
            for n in map(int, a.ranks.split(",")):
                e = dict(env, PYTHONPATH=str(src)) if src else env
                cmd = [str(mpirun), "-n", str(n), sys.executable, __file__, "--case", f"{tmp}/{label}-{n}",
                       "--h", str(a.h), "--steps", str(a.steps), "--repeat", str(a.repeat)]  # fmt: skip
                out = subprocess.run(cmd, env=e, capture_output=True, text=True, check=False, cwd=tmp)
                if out.returncode:
                    raise SystemExit(f"{label} on {n} ranks failed:\n{out.stdout}\n{out.stderr}")
                r = json.loads(out.stdout.strip().splitlines()[-1])
                r["code"] = label if label == "this" else f"baseline {a.baseline}"
                print(r, flush=True)
                results.append(r)
    Path(a.output).write_text(json.dumps(dict(st, h=a.h, baseline=a.baseline, cases=results), indent=1))
    print("wrote", a.output)


if __name__ == "__main__":
    main()
