"""Grain solver benchmark: ours against MigFlow's ``scontact``, same packings, same run.

For each case (dimension, number of grains) a dense packing is made (a
triangular / FCC lattice of polydisperse grains, r = 1 mm +- 5 %, in a box of
walls) and settled under gravity by our solver (cached in
``benchmarks/work/``). From that state both codes run the same steps
(dt = 1e-3 s, friction 0.3 grain-grain and grain-wall, rotations on) at two
geometric tolerances, zeta = 1e-4 r and 1e-6 r, without step splitting
(MigFlow's ``iterate`` with forced motion; ours ``max_splits=0``), both
giving up after 2000 solves per contact. Ours runs twice: with its defaults
(push-out of overlaps, convergence verified by a last sweep) and
"migflow-like" (``overlap_recovery=0, verify=False``: the same semantics as
MigFlow's solver), so that the ratio compares the same algorithm too. Each code's time per step is the
median of the CPU time (``time.process_time``) of its step call over the
timed steps; the overlap is measured after each step by one function
(``benchmarks/overlap.py``) for both.

Run with ``make bench`` (builds the MigFlow venv) or
``.venv/bin/python benchmarks/grains.py [--quick]``. Writes
``benchmarks/results/grains.json``::

    {"cases": [{"dim": 2, "n_grains": 16000, "tolerance": 1e-6,
                "ours": {"seconds_per_step": ..., "max_overlap": ...},
                "migflow": {"seconds_per_step": ..., "max_overlap": ...},
                "ratio": ours/migflow}, ...]}

``tolerance`` is relative to r (zeta / r); absolute values are in the entries.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
from overlap import max_overlap  # noqa: E402
from packing import lattice_packing, read_case, write_case  # noqa: E402

from gransuspension import Boundaries, GrainSolver, Grains  # noqa: E402

R = 1e-3
DT = 1e-3
MU = 0.3
WORK = HERE / "work"
MIGFLOW_PY = ROOT / ".venv-migflow" / "bin" / "python"


#: our solver's settings per mode: "default" (the normal law with push-out of
#: overlaps, convergence verified by a last sweep) and "migflow-like" (no
#: push-out, stop when the queue empties: MigFlow 1.4's semantics)
MODES = {"default": {}, "migflow-like": {"overlap_recovery": 0.0, "verify": False}}


def build(case: dict, settle: bool = False, mode: str = "default"):
    """Our grains, walls and solver for a case (the box walls as planes)."""
    dim = int(case["dim"])
    g = Grains(dim)
    a = float(case.get("inertia_factor", 0.5 if dim == 2 else 0.4))
    g.add(case["positions"], case["radii"], float(case["density"]), case.get("velocities"), inertia_factor=a)
    b = Boundaries(dim)
    b.add_box(case["box_lo"], case["box_hi"], friction=float(case["mu_walls"]))
    s = GrainSolver(
        g, b, gravity=case["gravity"], friction=float(case["mu_grains"]),
        tolerance=float(case["tolerance"]), max_sweeps=2000, max_splits=2 if settle else 0,
        **MODES[mode],
    )  # fmt: skip
    return g, b, s


def settled_packing(dim: int, n: int, steps: int) -> Path:
    """Settle a lattice packing with our solver (overlaps pushed out, i.e.
    ``overlap_recovery=1``) at zeta = 1e-2 r, then 1e-3 r; cached. Its overlaps stay below 1e-3 r, so that
    neither code starts from deep overlaps (MigFlow never removes them)."""
    path = WORK / f"packing_{dim}d_{n}.npz"
    if path.exists():
        return path
    WORK.mkdir(parents=True, exist_ok=True)
    x, r, lo, hi = lattice_packing(dim, n, R, polydispersity=0.05, seed=0, lattice="hex")
    grav = np.zeros(dim)
    grav[-1] = -9.81
    case = dict(dim=dim, positions=x, radii=r, density=2500.0, box_lo=lo, box_hi=hi, gravity=grav, dt=DT,
                tolerance=1e-3 * R, mu_grains=MU, mu_walls=MU, n_warmup=0, n_steps=1,
                inertia_factor=0.5 if dim == 2 else 0.4)  # fmt: skip
    g, _, s = build(case, settle=True)
    s.overlap_recovery = 1.0  # push the overlaps of the fall out: a clean packing
    t0 = time.perf_counter()
    for i in range(steps):
        # fall and compact at a loose tolerance, then clean the overlaps
        s.tolerance = (1e-2 if i < steps - 20 else 1e-3) * R
        rep = s.step(DT)
        if i % 50 == 0 or i == steps - 1:
            print(f"  settle {dim}D {n}: step {i} {rep} [{time.perf_counter() - t0:.0f} s]", flush=True)
    case.update(positions=g.x, velocities=g.u)
    write_case(path, **case)
    return path


def run_ours(case: dict, mode: str) -> dict:
    g, b, s = build(case, mode=mode)
    for _ in range(int(case["n_warmup"])):
        s.step(DT)
    cpu, wall, overlap, sweeps, conv = [], [], [], [], []
    for _ in range(int(case["n_steps"])):
        t0, c0 = time.perf_counter(), time.process_time()
        rep = s.step(DT)
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - t0)
        overlap.append(max_overlap(g.x, g.r, case["box_lo"], case["box_hi"]))
        sweeps.append(rep.solves / max(rep.contacts, 1))
        conv.append(rep.converged)
    return {
        "seconds_per_step": float(np.median(cpu)),
        "wall_seconds_per_step": float(np.median(wall)),
        "max_overlap": float(max(overlap)),
        "sweeps_all": sweeps,
        "converged": bool(all(conv)),
        "n_not_converged": int(len(conv) - sum(conv)),
        "contacts": int(rep.contacts),
    }


def run_migflow(case_path: Path) -> dict | None:
    if not MIGFLOW_PY.exists():
        print("  (no MigFlow venv: `make migflow-venv`)")
        return None
    out = case_path.with_suffix(".migflow.json")
    env = dict(os.environ, MKL_NUM_THREADS="1", OMP_NUM_THREADS="1")
    cmd = [str(MIGFLOW_PY), str(HERE / "migflow_grains.py"), str(case_path), str(out), "--quiet"]
    res = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if res.returncode != 0:
        print("  MigFlow failed:", res.stderr[-2000:])
        return None
    d = json.loads(out.read_text())
    return {
        "seconds_per_step": d.get("cpu_seconds_per_step", d["seconds_per_step"]),
        "wall_seconds_per_step": d["seconds_per_step"],
        "max_overlap": d["max_overlap"],
        "sweeps_all": d.get("sweeps_all"),
        "converged": d.get("converged"),
        "n_not_converged": d.get("n_not_converged"),
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="small cases only (1k and 4k grains)")
    ap.add_argument("--sizes2d", type=int, nargs="*", default=[1000, 4000, 16000])
    ap.add_argument("--sizes3d", type=int, nargs="*", default=[1000, 4000, 16000])
    ap.add_argument("--out", default=str(HERE / "results" / "grains.json"))
    ap.add_argument("--append", action="store_true", help="add to the cases already in --out")
    ap.add_argument("--tolerances", type=float, nargs="*", default=[1e-4, 1e-6], help="zeta / r of the cases")
    args = ap.parse_args(argv)
    sizes = [(2, n) for n in args.sizes2d] + [(3, n) for n in args.sizes3d]
    if args.quick:
        sizes = [(d, n) for d, n in sizes if n <= 4000]
    previous = json.loads(Path(args.out).read_text())["cases"] if args.append and Path(args.out).exists() else []
    results = {"machine": platform.processor() or platform.machine(), "cases": previous,
               "settings": {"r": R, "dt": DT, "mu": MU, "polydispersity": 0.05, "splitting": False,
                            "time": "median CPU seconds of the step call"}}  # fmt: skip
    for dim, n in sizes:
        packing = read_case(settled_packing(dim, n, steps=150 if dim == 2 else 100))
        for rel in args.tolerances:
            if dim == 3 and n >= 16000 and rel < 1e-5:
                continue  # MigFlow: > 3 min per step already at 8k (does not converge)
            # MigFlow needs tens of seconds to minutes per step here: fewer steps
            big = (n >= 16000 and rel < 1e-5) or (dim == 3 and (n >= 16000 or rel < 1e-5)) or n >= 64000
            case = dict(packing, tolerance=rel * R, n_warmup=2 if big else 5, n_steps=3 if big else 8)
            case_path = WORK / f"case_{dim}d_{n}_{rel:g}.npz"
            write_case(case_path, **case)
            ours = run_ours(case, "default")
            like = run_ours(case, "migflow-like")
            mig = run_migflow(case_path)
            entry = {
                "dim": dim, "n_grains": n, "tolerance": rel, "tolerance_m": rel * R,
                "ours": ours, "ours_migflow_like": like, "migflow": mig,
                "ratio": ours["seconds_per_step"] / mig["seconds_per_step"] if mig else None,
                "ratio_migflow_like": like["seconds_per_step"] / mig["seconds_per_step"] if mig else None,
                "ours_microseconds_per_grain_step": 1e6 * ours["seconds_per_step"] / n,
                "ours_migflow_like_microseconds_per_grain_step": 1e6 * like["seconds_per_step"] / n,
            }  # fmt: skip
            results["cases"].append(entry)
            ms = f"{mig['seconds_per_step']:.4f} s (overlap {mig['max_overlap']:.2e})" if mig else "n/a"
            rt = (lambda x: "n/a" if x is None else f"{x:.3f}")
            print(
                f"{dim}D N={n:6d} zeta={rel:g} r: ours {ours['seconds_per_step']:.4f} s "
                f"(overlap {ours['max_overlap']:.2e}, {np.median(ours['sweeps_all']):.0f} sweeps; migflow-like "
                f"{like['seconds_per_step']:.4f} s, overlap {like['max_overlap']:.2e})  MigFlow {ms}  "
                f"ratio {rt(entry['ratio'])} (migflow-like {rt(entry['ratio_migflow_like'])})",
                flush=True,
            )
            Path(args.out).parent.mkdir(parents=True, exist_ok=True)
            Path(args.out).write_text(json.dumps(results, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
