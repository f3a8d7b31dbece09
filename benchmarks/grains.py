"""Grain solver benchmark: ours against MigFlow's ``scontact``, same packings, same run.

For each case (dimension, number of grains) a dense packing is made (a
triangular / FCC lattice of polydisperse grains, r = 1 mm +- 5 %, in a box of
walls) and settled under gravity by our solver (cached in
``benchmarks/work/``). From that state both codes run the same steps
(dt = 1e-3 s, friction 0.3 grain-grain and grain-wall, rotations on) at two
geometric tolerances, zeta = 1e-4 r and 1e-6 r, without step splitting
(MigFlow's ``iterate`` with forced motion; ours ``max_splits=0``) and
without sub-steps (ours ``max_displacement=1``: parts may move a grain by up
to one radius; MigFlow does not sub-step. With the default 0.25 the 2D 64k
pile, whose rattlers move at 0.2 m/s, is cut into 2 parts, each up to the
sweep cap: twice MigFlow's work per step), both
giving up after MigFlow's cap of solves per contact (2000 in 2D, 4500 in 3D). Ours runs twice: with its defaults
(convergence verified by a last sweep) and
"migflow-like" (``overlap_recovery=0, verify=False``: the same semantics as
MigFlow's solver), so that the ratio compares the same algorithm too. Each code's time per step is the
median of the CPU time (``time.process_time``) of its step call over the
timed steps; the overlap is measured after each step by one function
(``benchmarks/overlap.py``) for both. Where ours stops at the cap with a
larger overlap than MigFlow's, ours runs again with twice (then four times)
the cap, and ``ratio_equal_overlap`` is that run's time over MigFlow's.
``scaling`` holds the cost per grain-step and per solve against N, and
``--fixed-sweeps`` adds ours at exactly 2 and 20 sweeps per step.

It takes about 1.5 h here (most of it MigFlow's 3D 16k steps at 1e-6 r, 5
minutes each, and the settling of the 2D 64k packing, 17 minutes, cached in
``benchmarks/work``).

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
import time
from pathlib import Path

import numpy as np

from overlap import max_overlap  # benchmarks/, the script's directory, is on the path
from packing import lattice_packing, read_case, write_case

from gransuspension import Boundaries, GrainSolver, Grains

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

R = 1e-3
DT = 1e-3
MU = 0.3
WORK = HERE / "work"
MIGFLOW_PY = ROOT / ".venv-migflow" / "bin" / "python"


#: solves per contact before the queue gives up: MigFlow 1.4's hard-coded
#: caps (2000 in 2D, 4500 in 3D; see ``migflow_grains.py``), so that both
#: codes stop at the same point when a step does not converge
MAX_SWEEPS = {2: 2000, 3: 4500}

#: our solver's settings per mode: "default" (the normal law with push-out of
#: overlaps, convergence verified by a last sweep) and "migflow-like" (no
#: push-out, stop when the queue empties: MigFlow 1.4's semantics)
MODES = {"default": {}, "migflow-like": {"overlap_recovery": 0.0, "verify": False}}


def build(case: dict, settle: bool = False, mode: str = "default", max_displacement: float = 1.0):
    """Our grains, walls and solver for a case (the box walls as planes);
    ``max_displacement`` 1 for the timed steps (no sub-steps, as MigFlow), the
    solver's default 0.25 for settling."""
    dim = int(case["dim"])
    g = Grains(dim)
    a = float(case.get("inertia_factor", 0.5 if dim == 2 else 0.4))
    g.add(case["positions"], case["radii"], float(case["density"]), case.get("velocities"), inertia_factor=a)
    b = Boundaries(dim)
    b.add_box(case["box_lo"], case["box_hi"], friction=float(case["mu_walls"]))
    s = GrainSolver(
        g, b, gravity=case["gravity"], friction=float(case["mu_grains"]),
        tolerance=float(case["tolerance"]), max_sweeps=MAX_SWEEPS[dim], max_splits=2 if settle else 0,
        max_displacement=max_displacement, **MODES[mode],
    )  # fmt: skip
    return g, b, s


def _loose_packing(dim: int, n: int, steps: int) -> Path:
    """A lattice packing fallen and compacted by our solver (overlaps pushed
    out, i.e. ``overlap_recovery=1``) at zeta = 1e-2 r, then 1e-3 r; cached.
    Still moving: :func:`settled_packing` brings it to rest."""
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
    g, _, s = build(case, settle=True, max_displacement=0.25)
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


#: steps of the three settling phases of :func:`settled_packing`
SETTLE_PHASES = (100, 50, 20)


def settled_packing(dim: int, n: int) -> Path:
    """A dense packing at rest under gravity; cached in ``benchmarks/work``.

    From :func:`_loose_packing`, our solver runs three phases (dt = 1e-3 s):
    (1) ``SETTLE_PHASES[0]`` steps at zeta = 1e-4 r and (2)
    ``SETTLE_PHASES[1]`` at 1e-6 r, both quenched (grain velocities halved
    before each step, which drains the kinetic energy of the compaction
    waves: a quench, not a physical damping) and with overlaps pushed out
    (``overlap_recovery=1``); then (3) ``SETTLE_PHASES[2]`` free steps at 1e-6 r without push-out,
    the law both codes then run. What is left is the creep of a pile at
    rest and its rattlers: the largest grain speed at the end was 3e-5 m/s
    (2D 4k), 0.008-0.03 m/s (2D 1k and 16k, 3D; single grains), against
    g dt = 0.01 m/s gained per step, and 0.2 m/s in the 2D 64k pile, whose
    steps stay at the 2000-sweep cap at 1e-6 r; the largest overlap at the end,
    3e-9 to 3e-7 m (3e-6 to 3e-4 r). The last phase's velocities
    are stored with the positions, so that
    both codes start from the same state (each builds its own warm start in
    the untimed warm-up steps).
    """
    path = WORK / f"settled_{dim}d_{n}.npz"
    if path.exists():
        return path
    case = read_case(_loose_packing(dim, n, steps=150 if dim == 2 else 100))
    g, _, s = build(case, max_displacement=0.25)  # no splitting: a step at the sweep cap just goes on
    n1, n2, n3 = SETTLE_PHASES
    t0 = time.perf_counter()
    for i in range(n1 + n2 + n3):
        if i < n1 + n2:
            g.u[:] *= 0.5
            g.omega[:] *= 0.5
        s.tolerance = (1e-4 if i < n1 else 1e-6) * R
        s.overlap_recovery = 1.0 if i < n1 + n2 else 0.0
        rep = s.step(DT)
        if i % 25 == 0 or i == n1 + n2 + n3 - 1:
            vmax = float(np.max(np.linalg.norm(g.u, axis=1)))
            print(f"  rest {dim}D {n}: step {i} {rep} |u|max {vmax:.1e} m/s [{time.perf_counter() - t0:.0f} s]",
                  flush=True)  # fmt: skip
    case.update(positions=g.x, velocities=g.u, description="settled: benchmarks/grains.py settled_packing")
    write_case(path, **case)
    return path


def run_ours(case: dict, mode: str, max_sweeps: int | None = None) -> dict:
    g, b, s = build(case, mode=mode)
    if max_sweeps is not None:
        s.max_sweeps = int(max_sweeps)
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


def scaling(cases: list) -> list:
    """Cost against N, per (dim, tolerance): microseconds per grain and step,
    the median sweeps (solves per contact) and nanoseconds per single-contact
    solve (median CPU seconds per step over the median solves per step), for
    ours and MigFlow (MigFlow's with our count of contacts: its own is not
    reported; both list the pairs within the alert distance). A linear code
    has a constant cost per solve; the cost per grain and step then follows
    the sweeps the packing needs."""
    out = []
    for c in sorted(cases, key=lambda c: (c["dim"], c["tolerance"], c["n_grains"])):
        row = {"dim": c["dim"], "tolerance": c["tolerance"], "n_grains": c["n_grains"]}
        contacts = c["ours"]["contacts"]
        for who in ("ours", "migflow"):
            r = c.get(who)
            if not r or not r.get("sweeps_all"):
                continue
            sweeps = float(np.median(r["sweeps_all"]))
            row[who] = {
                "microseconds_per_grain_step": 1e6 * r["seconds_per_step"] / c["n_grains"],
                "median_sweeps": sweeps,
                "nanoseconds_per_solve": 1e9 * r["seconds_per_step"] / max(sweeps * contacts, 1.0),
            }
        out.append(row)
    return out


def fixed_sweep_scaling(sizes, sweeps=(2, 20), steps=5) -> list:
    """Our cost per grain and step at a fixed number of sweeps: each settled
    packing stepped with a tolerance no step meets (1e-12 r), so that every
    step does exactly ``max_sweeps`` solves per contact (detection, packing
    and the sweeps; no splitting). Linear in N means a constant cost per
    grain. Median CPU seconds over ``steps`` steps after one."""
    rows = []
    for dim, n in sizes:
        case = read_case(settled_packing(dim, n))
        for k in sweeps:
            g, b, s = build(dict(case, tolerance=1e-12 * R))
            s.max_sweeps = k
            s.verify = False
            cpu = []
            for i in range(steps + 1):
                c0 = time.process_time()
                rep = s.step(DT)
                if i:
                    cpu.append(time.process_time() - c0)
            t = float(np.median(cpu))
            rows.append({"dim": dim, "n_grains": n, "sweeps": k, "contacts": int(rep.contacts),
                         "seconds_per_step": t, "microseconds_per_grain_step": 1e6 * t / n,
                         "nanoseconds_per_solve": 1e9 * t / max(rep.solves, 1)})  # fmt: skip
            print(f"  fixed sweeps {dim}D N={n:6d} {k:3d} sweeps: {1e6 * t / n:.2f} us per grain and step, "
                  f"{1e9 * t / max(rep.solves, 1):.1f} ns per solve", flush=True)  # fmt: skip
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="small cases only (1k and 4k grains)")
    ap.add_argument("--sizes2d", type=int, nargs="*", default=[1000, 4000, 16000, 64000])
    ap.add_argument("--sizes3d", type=int, nargs="*", default=[1000, 4000, 16000])
    ap.add_argument("--out", default=str(HERE / "results" / "grains.json"))
    ap.add_argument("--append", action="store_true", help="add to the cases already in --out")
    ap.add_argument("--tolerances", type=float, nargs="*", default=[1e-4, 1e-6], help="zeta / r of the cases")
    ap.add_argument(
        "--fixed-sweeps", action="store_true", help="only the fixed-sweep scaling of ours (adds it to --out)"
    )
    args = ap.parse_args(argv)
    sizes = [(2, n) for n in args.sizes2d] + [(3, n) for n in args.sizes3d]
    if args.quick:
        sizes = [(d, n) for d, n in sizes if n <= 4000]
    if args.fixed_sweeps:
        data = json.loads(Path(args.out).read_text()) if Path(args.out).exists() else {"cases": []}
        data["fixed_sweeps"] = fixed_sweep_scaling(sizes)
        Path(args.out).write_text(json.dumps(data, indent=1))
        print(f"wrote {args.out}")
        return
    previous = json.loads(Path(args.out).read_text())["cases"] if args.append and Path(args.out).exists() else []
    results = {"machine": platform.processor() or platform.machine(), "cases": previous, "scaling": [],
               "settings": {"r": R, "dt": DT, "mu": MU, "polydispersity": 0.05, "splitting": False,
                            "time": "median CPU seconds of the step call"}}  # fmt: skip
    for dim, n in sizes:
        packing = read_case(settled_packing(dim, n))
        for rel in args.tolerances:
            # MigFlow needs tens of seconds to minutes per step here: fewer steps
            # (3D 16k at 1e-4 r keeps 5 + 8: its sweeps per step vary 30-1000 while
            # the packing settles further, and 3 steps gave a median off by 2x)
            big = (n >= 16000 and rel < 1e-5) or (dim == 3 and rel < 1e-5) or n >= 64000
            huge = dim == 3 and n >= 16000 and rel < 1e-5  # MigFlow: minutes per step at its cap
            warmup, timed = (1, 2) if huge else (2, 3) if big else (5, 8)
            case = dict(packing, tolerance=rel * R, n_warmup=warmup, n_steps=timed)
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
            # at the cap, the overlap that is left depends on the order of the
            # solves: where ours ends above MigFlow's, ours again with a larger
            # cap until it is at or below it (the issue's "at an equal or
            # smaller overlap"; measured: 3D 16k at 1e-6 r, the bottom layer's
            # pairs under the pile's weight, 8.6e-8 m at 4500 sweeps against
            # MigFlow's 5.5e-8 m, 4.3e-8 m at 9000)
            if mig and not ours["converged"] and ours["max_overlap"] > mig["max_overlap"]:
                for factor in (2, 4):
                    eq = run_ours(case, "default", max_sweeps=factor * MAX_SWEEPS[dim])
                    eq["max_sweeps"] = factor * MAX_SWEEPS[dim]
                    if eq["max_overlap"] <= mig["max_overlap"]:
                        break
                entry["ours_equal_overlap"] = eq
                entry["ratio_equal_overlap"] = eq["seconds_per_step"] / mig["seconds_per_step"]
                print(f"  at MigFlow's overlap or below: ours with a cap of {eq['max_sweeps']} sweeps, "
                      f"{eq['seconds_per_step']:.4f} s (overlap {eq['max_overlap']:.2e}), ratio "
                      f"{entry['ratio_equal_overlap']:.3f}", flush=True)  # fmt: skip
            key = (dim, n, rel)
            results["cases"] = [c for c in results["cases"] if (c["dim"], c["n_grains"], c["tolerance"]) != key]
            results["cases"].append(entry)
            ms = f"{mig['seconds_per_step']:.4f} s (overlap {mig['max_overlap']:.2e})" if mig else "n/a"

            def rt(x):
                return "n/a" if x is None else f"{x:.3f}"

            print(
                f"{dim}D N={n:6d} zeta={rel:g} r: ours {ours['seconds_per_step']:.4f} s "
                f"(overlap {ours['max_overlap']:.2e}, {np.median(ours['sweeps_all']):.0f} sweeps; migflow-like "
                f"{like['seconds_per_step']:.4f} s, overlap {like['max_overlap']:.2e})  MigFlow {ms}  "
                f"ratio {rt(entry['ratio'])} (migflow-like {rt(entry['ratio_migflow_like'])})",
                flush=True,
            )
            results["scaling"] = scaling(results["cases"])
            Path(args.out).parent.mkdir(parents=True, exist_ok=True)
            Path(args.out).write_text(json.dumps(results, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
