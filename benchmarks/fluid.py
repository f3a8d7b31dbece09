"""Fluid benchmark: our VANS step against MigFlow's FluidProblem, same .msh, same run.

Cases: the 2D channel with a cylinder (D = 38.1 mm) at three mesh sizes up to
~100k vertices (1 rank; the largest also on 2 ranks) and a 3D channel with a
cylinder (~20k vertices). Problem: water (rho = 1000 kg/m^3, eta = 1e-3 Pa s),
uniform inlet 0.1 m/s, no slip on walls and cylinder, natural outlet, porosity 1,
dt = 1e-3 s (the paper's), started from rest; medians over the timed steps after
one warm-up step, the best of two interleaved repeats. Ours runs in benchmarks/fluid_case.py (.venv), MigFlow in
benchmarks/migflow_fluid.py (.venv-migflow, GPL, only run side by side), each a
subprocess with one thread. Then our time per step against the manufactured-solution
error (tests/fluid_mms.py, 2D). Writes benchmarks/results/fluid.json.

Usage: .venv/bin/python benchmarks/fluid.py [--quick]
Timings are wall-clock on whatever machine runs it (here: 2 shared cores).
"""

from __future__ import annotations

import json
import os
import runpy
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

WORK = HERE / "work"
RESULTS = HERE / "results" / "fluid.json"
PY = Path(sys.executable)
MIGFLOW_PY = ROOT / ".venv-migflow" / "bin" / "python"
MPIRUN = PY.parent / "mpirun"
RHO, ETA, U_IN, DT = 1000.0, 1e-3, 0.1, 1e-3
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}

# (dim, mesh size [m], timed steps); 2D: ~15k, ~40k, ~100k vertices; 3D: ~20k
CASES = [(2, 0.0032, 8), (2, 0.0019, 6), (2, 0.00122, 5), (3, 0.0042, 3)]
QUICK = [(2, 0.006, 3), (3, 0.012, 2)]
REPEATS = 2


def mesh_file(dim: int, h: float) -> tuple[Path, int]:
    """Write (once) the channel mesh of size h; return its path and vertex count."""
    import gmsh

    from gransuspension import meshes

    WORK.mkdir(parents=True, exist_ok=True)
    path = WORK / f"channel_cylinder_{dim}d_h{h:g}.msh"
    make = meshes.channel_cylinder_2d if dim == 2 else meshes.channel_cylinder_3d
    info = make(h, path)
    gmsh.model.remove()
    return path, info["vertices"]


def run_json(cmd: list[str], timeout: float) -> dict | None:
    """Run ``cmd``; return the JSON of its last stdout line (None on failure)."""
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=ENV, cwd=ROOT)
    except subprocess.TimeoutExpired:
        print(f"  timed out: {' '.join(cmd[:3])}", flush=True)
        return None
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith('{"')]
    if proc.returncode != 0 or not lines:
        print(f"  failed ({proc.returncode}): {proc.stderr[-800:]}", flush=True)
        return None
    return json.loads(lines[-1])


def case_args(path: Path, dim: int, steps: int) -> list[str]:
    """The command-line arguments of one case, the same for both codes."""
    return [str(v) for v in (path, dim, steps, DT, RHO, ETA, U_IN)]


def ours(path: Path, dim: int, steps: int, ranks: int = 1) -> dict | None:
    cmd = [str(PY), str(HERE / "fluid_case.py"), *case_args(path, dim, steps)]
    if ranks > 1:
        cmd = [str(MPIRUN), "-n", str(ranks)] + cmd
    return run_json(cmd, timeout=600)


def migflow(path: Path, dim: int, steps: int) -> dict | None:
    if not MIGFLOW_PY.exists():
        return None
    cmd = [str(MIGFLOW_PY), str(HERE / "migflow_fluid.py"), *case_args(path, dim, steps)]
    return run_json(cmd, timeout=600)


def best(results: list) -> dict | None:
    """The run with the smallest median seconds per step; all medians kept."""
    ok = [r for r in results if r]
    if not ok:
        return None
    out = dict(min(ok, key=lambda r: r["seconds_per_step"]))
    out["repeats_seconds_per_step"] = [r["seconds_per_step"] for r in ok]
    return out


def mms_series() -> list[dict]:
    """Our seconds per step against the velocity L2 error of the 2D manufactured solution."""
    fluid_mms = SimpleNamespace(**runpy.run_path(str(ROOT / "tests" / "fluid_mms.py")))  # a test script, by path

    out = []
    for h in fluid_mms.MESH_SIZES[2] + [1 / 128]:
        r = fluid_mms.run_mms(2, h)
        out.append({k: r[k] for k in ("h", "vertices", "seconds", "velocity_l2_error", "pressure_l2_error")})
        print(f"  mms h={h:.4g}: {out[-1]}", flush=True)
    return out


def main(quick: bool = False) -> dict:
    from gransuspension import provenance

    st = provenance.stamp(Path(__file__).resolve().parent)  # the code that runs: taken before the runs
    tic = time.perf_counter()
    cases = []
    plan = QUICK if quick else CASES
    largest_2d = max(h for d, h, _ in plan if d == 2) if quick else min(h for d, h, _ in plan if d == 2)
    for dim, h, steps in plan:
        path, nv = mesh_file(dim, h)
        print(f"{dim}D h={h} ({nv} vertices)", flush=True)
        rank_list = [1, 2] if (dim == 2 and h == largest_2d) else [1]
        # interleaved repeats, best median kept: the machine is shared, so load from
        # other jobs hits both codes alike and the least-disturbed run is reported
        runs = {"migflow": [], **{r: [] for r in rank_list}}
        for _ in range(REPEATS):
            runs["migflow"].append(migflow(path, dim, steps))
            for ranks in rank_list:
                runs[ranks].append(ours(path, dim, steps, ranks))
        mig = best(runs["migflow"])
        print(f"  migflow: {mig}", flush=True)
        for ranks in rank_list:
            o = best(runs[ranks])
            print(f"  ours ({ranks} rank): {o}", flush=True)
            case = {"dim": dim, "vertices": nv, "ranks": ranks, "h": h, "steps": steps, "ours": o,
                    "migflow": mig if ranks == 1 else None}  # fmt: skip
            case["ratio"] = o["seconds_per_step"] / mig["seconds_per_step"] if (o and mig and ranks == 1) else None
            cases.append(case)
    one = [c for c in cases if c["dim"] == 2 and c["h"] == largest_2d]
    speedup = None
    if len(one) == 2 and one[0]["ours"] and one[1]["ours"]:
        speedup = one[0]["ours"]["seconds_per_step"] / one[1]["ours"]["seconds_per_step"]
    result = {
        **st,
        "problem": {
            "density": RHO,
            "viscosity": ETA,
            "inlet_velocity": U_IN,
            "dt": DT,
            "porosity": 1.0,
            "start": "rest",
        },  # fmt: skip
        "machine_note": "2 CPU cores: timings are noisy; ratios of the same run",
        "cases": cases,
        "speedup_2_ranks_largest_2d": speedup,
        "mms": [] if quick else mms_series(),
        "total_seconds": None,
    }
    result["total_seconds"] = time.perf_counter() - tic
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(result, indent=1))
    print(f"wrote {RESULTS} in {result['total_seconds']:.0f} s", flush=True)
    return result


if __name__ == "__main__":
    main(quick="--quick" in sys.argv)
