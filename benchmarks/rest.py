"""Overlaps of a resting pile: the channel's rest phase, each contact solver and overlap limit.

    python benchmarks/rest.py --dim 3 --t-rest 5      # the paper's 5 s rest, 6.6k spheres

At the end of the rest (zeta = 1e-6 m): the largest overlap [m and zeta], the
kinetic energy of the free grains [J (2D: J/m)] at the end and its median and
largest value over the last second (one step's value is noisy: a slip anywhere in
the pile shows in it), and the CPU time. Today's behaviour is ``queue`` without a limit (``overlap_limit =
inf``). Written to ``benchmarks/results/rest.json`` with the commit and date.
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np

from flow import CONFIGS, SIZES, solver_options, stamp
from gransuspension.scenes import channel_scene


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dim", type=int, default=3)
    ap.add_argument("--t-rest", type=float, default=5.0, help="[s]")
    ap.add_argument("--tolerance", type=float, default=1e-6, help="zeta [m]")
    ap.add_argument("--configs", default=",".join(CONFIGS), help="comma-separated, from: " + ", ".join(CONFIGS))
    ap.add_argument("--output", default=str(Path(__file__).parent / "results" / "rest.json"))
    a = ap.parse_args()
    st = stamp()  # the code that runs: taken before, not after, the long runs
    size = SIZES["6.6k"] if a.dim == 3 else {}
    cases = []
    for name in a.configs.split(","):
        solver, limit = CONFIGS[name]
        sc = channel_scene(a.dim, t_rest=a.t_rest, t_flow=1.0, tolerance=a.tolerance, progress_every=0, **size)
        sc.solver.solver = solver
        sc.solver.set_overlap_limit(limit)
        overlaps, energies = [], []

        def record(s, info, o=overlaps, e=energies):
            o.append(info.grains.max_overlap)
            e.append(s.grains.kinetic_energy())  # Grains.kinetic_energy: free grains, with rotation

        undo = solver_options(name)  # the config's own options of the Anderson kernel (flow.SOLVER_OPTIONS)
        tic = time.process_time()
        try:
            sc.run(t_end=a.t_rest - 0.5 * sc.params["dt"], callback=record)
        finally:
            undo()
        cpu = time.process_time() - tic
        gr = sc.grains
        ov, ke_steps = np.array(overlaps), np.array(energies)
        last = max(1, int(round(1.0 / sc.params["dt"])))
        case = {"config": name, "solver": solver, "overlap_limit": sc.solver.overlap_limit, "dim": a.dim,
                "n_grains": int(gr.n), "t_rest": a.t_rest, "tolerance": a.tolerance,
                "max_overlap_end": float(ov[-1]), "max_overlap_end_over_zeta": float(ov[-1] / a.tolerance),
                "max_overlap_last_second": float(ov[-last:].max()), "kinetic_energy_end": float(ke_steps[-1]),
                "kinetic_energy_median_last_second": float(np.median(ke_steps[-last:])),
                "kinetic_energy_max_last_second": float(ke_steps[-last:].max()), "cpu_seconds": cpu}  # fmt: skip
        print(case, flush=True)
        cases.append(case)
    out = dict(st, cases=cases)
    Path(a.output).write_text(json.dumps(out, indent=1))
    print("wrote", a.output)


if __name__ == "__main__":
    main()
