"""Run MigFlow 1.4's drop scene (its testcase ``2d_drop_mono.py``) on a given mesh
and cloud, timing each step. Run with the peer venv, one core::

    MKL_NUM_THREADS=1 OMP_NUM_THREADS=1 .venv-migflow/bin/python \\
        benchmarks/migflow_drop.py CASE.npz MESH.msh OUT.json

CASE.npz holds ``x`` (N, 2) [m], ``r`` (N,) [m], ``rho_p``, ``rho_f``, ``eta``,
``dt``, ``steps``. The loop is the testcase's, without its re-meshing (both
codes run on the same fixed mesh): ``set_particles``, ``implicit_euler(dt)``,
fluid force + weight, ``iterate(dt, forces, tol=0.1 r, force_motion=1)``.
OUT.json: ``{"seconds_per_step": median CPU seconds, "cpu_seconds_all": [...],
"time": [...], "cloud_velocity": [...] (mean grain v_y [m/s] after each step),
"vertices": n, "final_positions": (N, 2) [m]}``.
"""

import json
import sys
import time

import numpy as np

from migflow import fluid, scontact


def main(case_path, mesh_path, out_path):
    case = np.load(case_path)
    x, r = case["x"], case["r"]
    rho_p, rho_f, eta = float(case["rho_p"]), float(case["rho_f"]), float(case["eta"])
    dt, steps = float(case["dt"]), int(case["steps"])
    g = np.array([0.0, -9.81])
    p = scontact.ParticleProblem(2)
    for xi, ri in zip(x, r):
        p.add_particle(xi, ri, ri**2 * np.pi * rho_p)
    f = fluid.FluidProblem(2, g, eta, rho_f)
    f.load_msh(mesh_path)
    for name in ("Bottom", "Top", "Lateral"):
        f.set_wall_boundary(name)
    f.set_mean_pressure(0)
    weight = g * np.pi * p.r() ** 2 * rho_p
    cpu, times, vel = [], [], []
    t = 0.0
    for _ in range(steps):
        tic = time.process_time()
        f.set_particles(p.delassus(), p.volume(), p.position(), p.velocity(), p.omega(), p.contact_forces())
        f.implicit_euler(dt)
        fext = weight + f.compute_node_force()
        p.iterate(dt, fext, tol=0.1 * float(r.max()), force_motion=1)
        cpu.append(time.process_time() - tic)
        t += dt
        times.append(t)
        vel.append(float(p.velocity()[:, 1].mean()))
    out = {
        "seconds_per_step": float(np.median(cpu)),
        "cpu_seconds_all": cpu,
        "time": times,
        "cloud_velocity": vel,
        "vertices": int(f.n_nodes()),
        "final_positions": p.position().tolist(),
    }
    with open(out_path, "w") as fh:
        json.dump(out, fh)


if __name__ == "__main__":
    main(*sys.argv[1:4])
