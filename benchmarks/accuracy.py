"""Run time against error on the DFG cylinder benchmarks and the porous cases,
both codes in the same run.

Each case (benchmarks/dfg_case.py: definitions, reference values and their
sources) on a ladder of graded gmsh meshes (meshes/dfg.py; 3D: the cross-section
graded at the cylinder and the inlet, extruded along the cylinder, :func:`mesh_3d`),
the same .msh for both codes; ours (benchmarks/dfg_ours.py, .venv) and MigFlow 1.4
(benchmarks/dfg_migflow.py, .venv-migflow, inlet by set_open_boundary as in its
own examples) each in a subprocess with one thread, interleaved; the forces of
both by the same volume integral from their nodal fields (benchmarks/p1_forces.py).
CPU seconds: the process time of the time steps (the set-up excluded), steady
cases run with dt = 1 s until the velocity change of a step is below 1e-10 of
the velocity.

``time_ratio_at_equal_error``: our CPU time over MigFlow's at the error of
MigFlow's finest run (``time_ratio_at_migflow_best``: at its most accurate run;
``error_ratios_at_equal_time``: our error over MigFlow's at each of its runs'
CPU times, MigFlow's runs by time), our time interpolated on the log-log curve of our error
against our CPU time (``time_ratio_found``: "interpolated"; "bound" when all our
runs are more accurate: our cheapest time, an upper bound; "extrapolated" along
the last segment when none is); ``order``: the slope of log(error) against
log(h), h = vertices^(-1/dim), between the two finest meshes of the smallest
time step run on at least two meshes.

Our fluid runs with its default time scheme (BDF2, forms/vans.py); on DFG 2D-2 and
2D-3 also with implicit Euler (the entries' ``ours_euler``, MigFlow's scheme), not
used for the ratios.

The porous cases (benchmarks/porous_case.py: definitions, the model's values
and why MigFlow runs only the block): "Porous block" and "Porous block,
random", a fixed lattice of grains or the same number at random across a
free-slip channel (both codes, ours also without the grain's own part:
``ours_no_own_part``, not used for the ratios), and "MMS porous 2D/3D", the
manufactured solution with phi(x, t) of tests/fluid_mms.py (ours only; the
quantity the L2 error relative to the exact field's norm, reference 0).

DFG 2D-3's inflow depends on time (dfg_case.inflow_factor): each code's inlet
velocity is set at every step's new time (ours: the VelocityInlet callable;
MigFlow: its boundary callbacks, evaluated at each implicit_euler step).

Writes benchmarks/results/accuracy.json and accuracy.png.
Usage: .venv/bin/python benchmarks/accuracy.py [--quick | --reanalyse | --cases "DFG 2D-2,DFG 3D-1Z"]
(``--reanalyse``: the orders and ratios again from the stored runs; ``--cases``
(or ``--only``): run only these benchmarks and replace their entries in the
stored file, the others kept; each entry stamped with the commit and date it
was measured on, the file's top-level stamp the latest run's, taken at its
start: the code that ran.)
Timings: 2 CPU cores shared with other jobs: the ratios, measured in the same
run, are what to read.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
import dfg_case  # noqa: E402
import porous_case  # noqa: E402
from flow import stamp  # noqa: E402
from fluid import run_json  # noqa: E402  (benchmarks/fluid.py: a subprocess's last JSON line)

WORK = HERE / "work"
RESULTS = HERE / "results"
PY = Path(sys.executable)
MIGFLOW_PY = ROOT / ".venv-migflow" / "bin" / "python"
if not MIGFLOW_PY.exists():
    MIGFLOW_PY = Path("/work/main/.venv-migflow/bin/python")

#: case -> ([(mesh, dt [s]), ...], end time [s], our solver); mesh: the mesh size far
#: from the cylinder [m] (2D, meshes.dfg_2d) or the scale of :func:`mesh_3d` (3D),
#: stored as each run's "h".
#: Sized for 2 shared cores (the finest 2D mesh 18k vertices). DFG 2D-3: three
#: meshes at dt = 0.01 s (the order between the two finest) and the finest at
#: dt = 0.005 s too.
PLAN = {
    "DFG 2D-1": ([(0.04, 1.0), (0.02, 1.0), (0.01, 1.0)], 200.0, "lu"),
    "DFG 3D-1Z": ([(1.25, 1.0), (1.0, 1.0), (0.8, 1.0)], 120.0, "lu"),
    "DFG 2D-2": ([(0.02, 0.01), (0.02, 0.005), (0.01, 0.005)], 8.0, "lu"),
    "DFG 2D-3": ([(0.04, 0.01), (0.02, 0.01), (0.01, 0.01), (0.01, 0.005)], 8.0, "lu"),
    # the block: cells from 6.7 grain diameters down to 0.83 (spacing 5 mm, d = 3 mm); steady at dt = 1 s
    "Porous block": ([(0.02, 1.0), (0.01, 1.0), (0.005, 1.0), (0.0025, 1.0)], 300.0, None),
    "Porous block (random)": ([(0.02, 1.0), (0.01, 1.0), (0.005, 1.0), (0.0025, 1.0)], 300.0, None),
    # 3D: cells from 3.3 grain diameters down to 1.25 (spacing 10 mm, d = 6 mm; sized for 2 shared cores)
    "Porous block 3D": ([(0.02, 1.0), (0.01, 1.0), (0.0075, 1.0)], 300.0, None),
    "MMS porous 2D": ([(1 / 16, 0.1), (1 / 32, 0.1), (1 / 64, 0.1)], None, None),
    "MMS porous 3D": ([(1 / 4, 0.1), (1 / 8, 0.1), (1 / 16, 0.1)], None, None),
}
QUICK = {"DFG 2D-1": ([(0.04, 1.0), (0.02, 1.0)], 200.0, "lu")}
#: the cases also run with our implicit Euler (``ours_euler``)
EULER = {"DFG 2D-2", "DFG 2D-3"}
#: the series of an entry: the codes compared, then ours' variants (plotted, not used for the ratios)
SERIES = ("ours", "migflow", "ours_euler", "ours_no_own_part")


def definition(case: str) -> dict:
    """The case's definition: benchmarks/dfg_case.py's or benchmarks/porous_case.py's."""
    return dfg_case.CASES[case] if case in dfg_case.CASES else porous_case.CASES[case]


def references(case: str) -> dict:
    """The case's reference values by quantity; None for the manufactured
    solutions (their quantity is already the relative error)."""
    if case in dfg_case.CASES:
        return dfg_case.CASES[case]["reference"]
    if case.startswith("Porous block"):
        return porous_case.reference(case, np.load(grains_file(case)))
    return {"velocity L2": None, "pressure L2": None}


def grains_file(case: str) -> Path:
    """The porous block's grain centres (benchmarks/porous_case.py), written once under benchmarks/work."""
    WORK.mkdir(parents=True, exist_ok=True)
    c = porous_case.CASES[case]
    path = WORK / f"porous_{c['packing']}_{c['dim']}d.npy"
    if not path.exists():
        porous_case.positions(case, path)
    return path


def commands(case: str, h: float, dt: float, end: float, solver) -> dict:
    """Each series' command line for one rung of the ladder (mesh or mesh size h, step dt [s])."""
    if case.startswith("MMS"):
        return {"ours": [str(PY), str(HERE / "porous_ours.py"), case, str(h), str(dt)]}
    path = str(mesh_file(case, h))
    if case.startswith("Porous block"):
        args = [case, path, str(grains_file(case)), str(dt), str(end)]
        ours = [str(PY), str(HERE / "porous_ours.py"), *args]
        return {"ours": ours + ["default"], "ours_no_own_part": ours + ["no_own_part"],
                "migflow": [str(MIGFLOW_PY), str(HERE / "porous_migflow.py"), *args]}  # fmt: skip
    ours = [str(PY), str(HERE / "dfg_ours.py"), case, path, str(dt), str(end), solver, "{}"]
    out = {"ours": ours + ["bdf2"],
           "migflow": [str(MIGFLOW_PY), str(HERE / "dfg_migflow.py"), case, path, str(dt), str(end)]}  # fmt: skip
    if case in EULER:
        out["ours_euler"] = ours + ["euler"]
    return out


def mesh_3d(scale: float) -> dict:
    """The DFG 3D-1Z ladder's mesh of ``scale`` (meshes.dfg_3d_extruded's
    arguments): the cross-section's size ``0.01 scale`` m on the cylinder, growing
    by 0.2 of the distance to 0.1 m, ``0.04 scale`` m at the inlet, and
    ``8 / scale`` layers along the cylinder. The inlet's size bounds the shortfall
    of the inflow's P1 interpolant in flow rate (both codes impose it at the
    nodes): 7 % at 0.1 m (4 cells across the channel), which lowered C_D and
    Delta p by about as much."""
    return dict(h_cylinder=0.01 * scale, h_far=0.1, layers=int(round(8 / scale)), growth=0.2, h_inlet=0.04 * scale)


def mesh_file(case: str, h: float) -> Path:
    import gmsh

    from gransuspension import meshes

    WORK.mkdir(parents=True, exist_ok=True)
    if case.startswith("Porous block"):
        dim = porous_case.CASES[case]["dim"]
        path = WORK / f"porous_block_{dim}d_h{h:g}.msh"
        if not path.exists():
            porous_case.mesh(h, path, dim)
            gmsh.model.remove()
        return path
    dim = dfg_case.CASES[case]["dim"]
    path = WORK / (f"dfg_2d_h{h:g}.msh" if dim == 2 else f"dfg_3d_extruded_s{h:g}.msh")
    if not path.exists():
        if dim == 2:
            meshes.dfg_2d(h, path=path)
        else:
            spec = mesh_3d(h)
            meshes.dfg_3d_extruded(spec.pop("h_cylinder"), spec.pop("h_far"), spec.pop("layers"), path=path, **spec)
        gmsh.model.remove()
    return path


def interpolate_time(runs: list[dict], error: float) -> tuple[float | None, str]:
    """Our CPU time at ``error`` on the log-log curve (error, CPU seconds) and how
    it was found: "interpolated"; "bound" when every run of ours is at least as
    accurate (our cheapest run's time: an upper bound); "extrapolated" along the
    last segment when none is and the error still falls along it, "unreached"
    (None) when it does not."""
    pts = sorted((r["cpu_seconds"], r["rel_error"]) for r in runs if r["rel_error"] and r["rel_error"] > 0)
    if not pts or not error or error <= 0:
        return None, "none"
    if all(e <= error for _, e in pts):
        return float(pts[0][0]), "bound"
    if len(pts) < 2:
        return None, "none"
    lt, le = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    target = np.log(error)
    for i in range(len(pts) - 1):
        lo, hi = sorted((le[i], le[i + 1]))
        if lo <= target <= hi and le[i] != le[i + 1]:
            s = (target - le[i]) / (le[i + 1] - le[i])
            return float(np.exp(lt[i] + s * (lt[i + 1] - lt[i]))), "interpolated"
    if le[-1] >= le[-2]:  # the error no longer falls with more time: not reached by refining
        return None, "unreached"
    s = (target - le[-2]) / (le[-1] - le[-2])  # along the last segment
    return float(np.exp(lt[-2] + s * (lt[-1] - lt[-2]))), "extrapolated"


def error_at_time(runs: list[dict], seconds: float) -> float | None:
    """Our relative error at ``seconds`` of CPU time: interpolated on the log-log
    curve of our runs sorted by CPU time; None outside their range."""
    pts = sorted((r["cpu_seconds"], r["rel_error"]) for r in runs if r["rel_error"] and r["rel_error"] > 0)
    if len(pts) < 2 or not pts[0][0] <= seconds <= pts[-1][0]:
        return None
    lt, le = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return float(np.exp(np.interp(np.log(seconds), lt, le)))


def order(runs: list[dict], dim: int) -> float | None:
    """The observed order between the two finest meshes of the smallest time step
    run on at least two meshes; None without one."""
    ok = [r for r in runs if r["rel_error"]]
    steps = [dt for dt in sorted({r["dt"] for r in ok}) if len({r["vertices"] for r in ok if r["dt"] == dt}) > 1]
    if not steps:
        return None
    a, b = sorted((r for r in ok if r["dt"] == steps[0]), key=lambda r: r["vertices"])[-2:]
    if a["rel_error"] <= 0 or b["rel_error"] <= 0 or a["vertices"] == b["vertices"]:
        return None
    return float(np.log(a["rel_error"] / b["rel_error"]) / np.log((b["vertices"] / a["vertices"]) ** (1 / dim)))


def relative_error(value, reference) -> float | None:
    """|value - reference| / |reference|; the value itself where the reference is
    None (a manufactured solution's relative L2 error); None without a value."""
    if value is None:
        return None
    return abs(value) if reference is None else abs(value - reference) / abs(reference)


def analyse(cases: list[dict]) -> None:
    """Orders and ``time_ratio_at_equal_error`` of each entry from its runs (in place)."""
    for entry in cases:
        dim = definition(entry["benchmark"])["dim"]
        for name in ("ours", "migflow"):
            entry[f"order_{name}"] = order(entry[name], dim)
        # MigFlow's finest run: the most vertices, then the smallest dt
        finest = min(entry["migflow"], key=lambda r: (-r["vertices"], r["dt"]), default=None)
        ratio, how = None, "none"
        if finest and finest["rel_error"]:
            t_ours, how = interpolate_time(entry["ours"], finest["rel_error"])
            ratio = None if t_ours is None else t_ours / finest["cpu_seconds"]
        entry["time_ratio_at_equal_error"] = ratio
        entry["time_ratio_found"] = how
        # and at MigFlow's most accurate run (where refining stops helping it: the porous block)
        best = min((r for r in entry["migflow"] if r["rel_error"]), key=lambda r: r["rel_error"], default=None)
        ratio_best, how_best = None, "none"
        if best:
            t_best, how_best = interpolate_time(entry["ours"], best["rel_error"])
            ratio_best = None if t_best is None else t_best / best["cpu_seconds"]
        entry["time_ratio_at_migflow_best"], entry["time_ratio_best_found"] = ratio_best, how_best
        # at equal CPU time: our error over MigFlow's at each of its runs' times (None outside our range)
        ratios = []
        for r in sorted(entry["migflow"], key=lambda r: r["cpu_seconds"]):
            e = error_at_time(entry["ours"], r["cpu_seconds"]) if r["rel_error"] else None
            ratios.append(None if e is None else e / r["rel_error"])
        entry["error_ratios_at_equal_time"] = ratios
        entry.pop("time_ratio_extrapolated", None)
        print(f"  {entry['benchmark']} {entry['quantity']}: ratio {ratio} ({how}), orders ours "
              f"{entry['order_ours']}, migflow {entry['order_migflow']}", flush=True)  # fmt: skip


def reanalyse() -> dict:
    """Recompute the orders and ratios of benchmarks/results/accuracy.json from its
    stored runs (no run), and the plot."""
    path = RESULTS / "accuracy.json"
    result = json.loads(path.read_text())
    analyse(result["cases"])
    path.write_text(json.dumps(result, indent=1))
    plot(result["cases"], RESULTS / "accuracy.png")
    return result


def main(quick: bool = False, only: list[str] | None = None) -> dict:
    tic = time.perf_counter()
    plan = QUICK if quick else PLAN
    if only:
        unknown = [c for c in only if c not in plan]
        if unknown:
            raise SystemExit(f"--cases: unknown {unknown}; allowed {list(plan)}")
        plan = {k: v for k, v in plan.items() if k in only}
    cases = []
    measured = stamp()
    for case, (ladder, end, solver) in plan.items():
        c = definition(case)
        runs = {name: [] for name in SERIES}
        for h, dt in ladder:
            print(f"{case} h={h:g} dt={dt}", flush=True)
            for name, argv in commands(case, h, dt, end, solver).items():  # interleaved, rung by rung
                r = run_json(argv, timeout=3600)
                print(f"  {name}: {r}", flush=True)
                if r is not None:
                    r["h"] = h
                    runs[name].append(r)
        for q, ref in references(case).items():
            entry = {
                "benchmark": case,
                "quantity": q,
                "reference": 0.0 if ref is None else ref,
                "reference_range": c.get("ranges", {}).get(q),
                "measured": {k: measured[k] for k in ("commit", "date") if k in measured},
            }
            for name in [k for k in SERIES if runs[k] or k in ("ours", "migflow")]:
                entry[name] = [
                    {"vertices": r["vertices"], "h": r["h"], "dt": r["dt"], "steps": r["steps"],
                     "cpu_seconds": r["cpu_seconds"], "value": r["values"][q], "last_change": r.get("last_change"),
                     "rel_error": relative_error(r["values"][q], ref)}
                    for r in runs[name]
                ]  # fmt: skip
            cases.append(entry)
    analyse(cases)
    path = RESULTS / "accuracy.json"
    if only and path.exists():  # the other benchmarks' entries as they were stored
        stored = json.loads(path.read_text())
        kept = [e for e in stored["cases"] if e["benchmark"] not in plan]
        for e in kept:  # the commit they were measured on (the file's stamp before per-entry ones)
            e.setdefault("measured", {k: stored[k] for k in ("commit", "date") if k in stored})
        cases = kept + cases
    result = {**measured, "machine_note": "2 CPU cores shared with other jobs: timings noisy, ratios from the same run",
              "cases": cases, "total_seconds": time.perf_counter() - tic}  # fmt: skip
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "accuracy.json").write_text(json.dumps(result, indent=1))
    plot(cases, RESULTS / "accuracy.png")
    print(f"wrote {RESULTS / 'accuracy.json'} in {result['total_seconds']:.0f} s", flush=True)
    return result


def plot(cases: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(dict.fromkeys(c["benchmark"] for c in cases))
    fig, axes = plt.subplots(1, len(names), figsize=(5 * len(names), 4), squeeze=False)
    for ax, name in zip(axes[0], names):
        for i, c in enumerate(x for x in cases if x["benchmark"] == name):
            for code, style in zip(SERIES, ("-o", "--s", ":^", "-.v")):
                pts = [(r["cpu_seconds"], r["rel_error"]) for r in c.get(code, []) if r["rel_error"]]
                if pts:
                    ax.loglog(*zip(*pts), style, color=f"C{i}", label=f"{c['quantity']} {code}")
        ax.set_title(name)
        ax.set_xlabel("CPU seconds")
        ax.set_ylabel("relative error")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    if "--reanalyse" in sys.argv:
        reanalyse()
    elif "--cases" in sys.argv or "--only" in sys.argv:
        flag = "--cases" if "--cases" in sys.argv else "--only"
        main(only=[c.strip() for c in sys.argv[sys.argv.index(flag) + 1].split(",")])
    else:
        main(quick="--quick" in sys.argv)
