"""MigFlow 1.4's side of the silo benchmark (``benchmarks/silo.py``); run in ``.venv-migflow``.

    MKL_NUM_THREADS=1 .venv-migflow/bin/python benchmarks/migflow_silo.py SETTLED.npz OUT.json \\
        [--steps 300 --warmup 150 --time-budget SECONDS]

The problem is built from MigFlow's own API, as its ``3d_hopper.py`` testcase
does: ``ParticleProblem(3)``, the grains first (``add_particle(x, r, m,
"grain", inverse_inertia=1/(a m r^2))``: particle i is grain i), then the
silo's walls from the same ``.msh`` as ours (``load_msh_boundaries(mesh,
["walls"], material="wall")``: triangles, their edges and vertices),
friction grain-grain and grain-wall, gravity as an external force ``m g``.
One step is ``iterate(dt, forces, tol=zeta, force_motion=1)``, MigFlow's
raw solver (no splitting; a step whose queue did not converge prints
"Convergence of the queue not reached", counted as not converged). Grains
falling ``drop`` below the floor are removed (``remove_bodies_flag``) as in
its testcases. Only the step is timed (``time.process_time``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

import silo_scene as scene
from migflow_grains import QUEUE_WARNING, _StdoutLog


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("settled")
    ap.add_argument("out")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--warmup", type=int, default=150)
    ap.add_argument("--time-budget", type=float, default=None, help="wall seconds; stops the window early")
    a = ap.parse_args(argv)
    from migflow import scontact

    with np.load(a.settled) as f:
        case = {k: f[k] for k in f.files}
    p = scene.PARAMS
    x, r = case["positions"], case["radii"]
    m = scene.masses(r)
    pp = scontact.ParticleProblem(3)
    for xi, ri, mi in zip(x, r, m, strict=True):
        pp.add_particle(np.array(xi, dtype=np.float64), float(ri), float(mi), "grain",
                        inverse_inertia=1.0 / (p["inertia_factor"] * mi * ri * ri))  # fmt: skip
    n = len(r)
    pp.body_velocity()[:n, :] = case["velocities"]
    pp.load_msh_boundaries(str(case["mesh"]), ["walls"], material="wall")
    pp.set_friction_coefficient(p["mu_p"], "grain", "grain")
    pp.set_friction_coefficient(p["mu_w"], "grain", "wall")
    pp.contact_detection_d = float(r.max())
    g = np.array([0.0, -p["gravity"], 0.0])
    log = _StdoutLog()
    rec = {k: [] for k in ("cpu", "sweeps", "converged", "overlap", "grains")}
    gone = gone_at_warmup = 0
    start = time.perf_counter()
    try:
        for i in range(a.warmup + a.steps):
            if a.time_budget and i > a.warmup and time.perf_counter() - start > a.time_budget:
                break
            rr = pp.r()[:, 0]
            grain = rr > 0  # boundary vertices are particles of radius 0
            forces = np.zeros((len(rr), 3))
            forces[grain] = scene.masses(rr[grain])[:, None] * g[None, :]
            c0 = time.process_time()
            ok = pp.iterate(p["dt"], forces, tol=p["tolerance"], force_motion=1)
            c1 = time.process_time()
            nfail = log.read().count(QUEUE_WARNING)
            pos = pp.position()
            rr = pp.r()[:, 0]
            grain = rr > 0
            ncont = len(pp.contacts())
            solves = int(pp.get_iters_contacts_solve())
            out = grain & (pos[:, 1] < -p["drop"])
            if out.any():
                gone += int(out.sum())
                keep = np.ones(len(pp.body_position()), dtype=bool)
                keep[: len(rr)][out] = False  # grains are the first bodies
                pp.remove_bodies_flag(keep.astype(np.int32))
            if i == a.warmup - 1:
                gone_at_warmup = gone
            if i >= a.warmup:
                pos = pp.position()
                rr = pp.r()[:, 0]
                grain = rr > 0
                rec["cpu"].append(c1 - c0)
                rec["sweeps"].append(solves / max(ncont, 1))
                rec["converged"].append(bool(ok) and nfail == 0)
                rec["overlap"].append(scene.overlap_now(pos[grain], rr[grain]))
                rec["grains"].append(int(grain.sum()))
    finally:
        log.close()
    res = scene.summarise(rec, gone - gone_at_warmup)
    res.update(code="MigFlow scontact", mode="iterate(force_motion=1)", alert=pp.contact_detection_d)
    with open(a.out, "w") as f:
        json.dump(res, f, indent=1)
    print(f"MigFlow silo: {res['seconds_per_step']:.4g} s/step over {res['window_steps']} steps", file=sys.stderr)


if __name__ == "__main__":
    main()
