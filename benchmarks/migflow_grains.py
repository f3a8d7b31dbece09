"""Time MigFlow 1.4's NSCD contact solver (``migflow.scontact``) on a case.

Run with the peer venv, one core::

    MKL_NUM_THREADS=1 OMP_NUM_THREADS=1 \\
        .venv-migflow/bin/python benchmarks/migflow_grains.py CASE.npz OUT.json \\
        [--mode iterate|split] [--max-nsub 8] [--alert METRES] [--quiet]
        [--time-budget SECONDS]

CASE.npz is a case of ``benchmarks/packing.py``; OUT.json receives::

    {"seconds_per_step": median over the timed steps,
     "seconds_per_step_all": [...],
     "cpu_seconds_per_step": median of time.process_time() around the same
                    call (robust when the machine is shared), "..._all": [...],
     "max_overlap": max over the timed steps of overlap.max_overlap(...)
                    measured after each step [m],
     "initial_overlap": overlap.max_overlap of the case's positions [m]
                    (MigFlow does not push existing overlaps apart, so this
                    is a floor for max_overlap),
     "n_grains": N, "dim": d, "tolerance": zeta [m],
     "converged": true if every timed step converged,
     "n_not_converged": timed steps in which the queue did not converge,
     "converged_all": [...], "queue_failures_all": [...],
     "n_substeps_all": [...], "warmup_queue_failures": n,
     "contact_solves_all": [...],
     "n_contacts_all": [...], "sweeps_all": [...] (solves / contacts),
     "migflow_time_solve_all": MigFlow's own contact-solve timer for the
                    last iterate call [s] (its detection timer,
                    get_time_detection(), returns garbage when no detection
                    ran, so it is not recorded),
     "max_overlap_all": [...], "settings": {...}, "notes": "..."}

How the MigFlow problem is built (``scontact.ParticleProblem(dim)``)
--------------------------------------------------------------------
- Grains: ``add_particle(x, r, m, "grain", inverse_inertia=1/(a m r^2))``,
  one rigid body per grain (grains are added first, so particle i == body i
  == grain i of the case); m = rho*pi*r^2 (2D, per metre of depth) or
  rho*4/3*pi*r^3 (3D); a = the case's ``inertia_factor`` (MigFlow's own
  default is 1/2 for disks and 2/5 for spheres). Rotations are ON
  (non-zero inverse inertia): Coulomb friction acts on the rotation.
  Optional case field ``velocities`` sets the initial velocities.
- Walls: the 2*dim sides of ``[box_lo, box_hi]`` with material "wall":
  2D: 4 ``add_boundary_segment`` (the box edges); 3D: 2
  ``add_boundary_triangle`` per face (12 triangles; no edge segments or
  corner disks: a grain inside the box only ever touches the faces). Each
  creates a body of zero inverse mass (infinite mass, fixed).
- Friction: ``set_friction_coefficient(mu_grains, "grain", "grain")`` and
  ``set_friction_coefficient(mu_walls, "grain", "wall")`` (set after all
  materials exist).
- Gravity: an external force per grain, ``forces = m g`` (N, dim), passed
  to every step.
- Contact solver: MigFlow's defaults (queue Gauss-Seidel on, fixed contact
  geometry on, warm start from the previous step's impulses, which
  MigFlow keeps in its contact list).

The tolerance
-------------
``ParticleProblem.iterate(dt, forces, tol=..., force_motion=...)``: ``tol``
is "the interpenetration tolerance to stop the NLGS iterations", an
ABSOLUTE length in metres (MigFlow's own examples write
``tol = 1e-4 * r  # [m]``); it is the geometric tolerance zeta of the
paper's Eq. 15 (``|change of correction| * dt < zeta``). Measured here: the
residual overlap follows zeta in metres (see the report). We pass the
case's ``tolerance`` unchanged, so both codes run at the same absolute zeta.
On non-convergence ``iterate`` prints "Warning : Convergence of the queue
not reached" and returns 0 with ``force_motion=0`` but 1 (!) with
``force_motion=1``, so we count the printed warnings. It gives up after
2000 (2D) / 4500 (3D) solves per contact in its list (measured:
get_iters_contacts_solve() == 2000*contacts+1 resp. 4500*contacts+1).
With ``force_motion=0`` such a step does NOT move the grains (the state is
left as it was, and a loop would retry the same step forever); with
``force_motion=1`` the grains move with the unconverged velocities.
MigFlow never pushes existing overlaps apart (two grains placed 0.1 r
into each other stay so, at rest), so residual overlaps only accumulate.

The alert (contact-detection) distance
--------------------------------------
``iterate`` takes an ``alert`` distance from ``ParticleProblem.
contact_detection_d`` (default None -> the largest grain radius). Pairs
whose gap is below ``alert`` become potential contacts (they enter the
contact list and the queue; contacts with a positive gap receive no
impulse unless the step would close the gap); contact detection is
repeated only when grains have moved enough relative to this margin, so it
is a Verlet-like skin. We set it explicitly to the largest radius (the
value MigFlow's own grain examples use by default); ``--alert`` overrides.

Modes (what one timed "step" is)
--------------------------------
- ``iterate`` (default): one ``p.iterate(dt, forces, tol=zeta,
  force_motion=1)`` per step: the raw solver; a non-converged step still
  advances, and is counted in ``n_not_converged``.
- ``split``: MigFlow's own time stepping with the paper's recursive
  splitting, ``time_integration._advance_particles(p, forces, dt,
  min_nsub=1, contact_tol=zeta, max_nsub=--max-nsub)``: a non-converged
  step is retried as 2 half steps at zeta/2, then 4 at zeta/4, ... until
  the number of sub-steps reaches max_nsub, where motion is forced. It
  also sub-steps on its own when a grain would move more than r/8 in a
  step. Timed around the ``_advance_particles`` call. A step counts as
  converged when the splitting ended converged (no forced motion).

Only the step call is inside ``time.perf_counter()``; the overlap is
measured after it, outside the timing.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

from packing import read_case  # benchmarks/, the script's directory, is on the path
from overlap import max_overlap


def grain_masses(dim, radii, density):
    if dim == 2:
        return density * np.pi * radii**2
    return density * 4.0 / 3.0 * np.pi * radii**3


def box_walls(p, dim, lo, hi):
    """Add the 2*dim sides of the box as fixed boundaries of material 'wall'."""
    if dim == 2:
        c = [np.array([lo[0], lo[1]]), np.array([hi[0], lo[1]]), np.array([hi[0], hi[1]]), np.array([lo[0], hi[1]])]
        for i in range(4):
            p.add_boundary_segment(c[i], c[(i + 1) % 4], "wall", "wall")
        return
    for axis in range(3):
        u, v = [k for k in range(3) if k != axis]
        for side in (lo[axis], hi[axis]):
            q = []
            for a, b in ((lo[u], lo[v]), (hi[u], lo[v]), (hi[u], hi[v]), (lo[u], hi[v])):
                x = np.empty(3)
                x[axis], x[u], x[v] = side, a, b
                q.append(x)
            p.add_boundary_triangle(q[0], q[1], q[2], "wall", "wall")
            p.add_boundary_triangle(q[0], q[2], q[3], "wall", "wall")


def build_problem(case, alert=None):
    from migflow import scontact

    dim = case["dim"]
    x, r = case["positions"], case["radii"]
    m = grain_masses(dim, r, case["density"])
    a = case["inertia_factor"]
    p = scontact.ParticleProblem(dim)
    for xi, ri, mi in zip(x, r, m):
        p.add_particle(
            np.array(xi, dtype=np.float64), float(ri), float(mi), "grain", inverse_inertia=1.0 / (a * mi * ri * ri)
        )
    box_walls(p, dim, case["box_lo"], case["box_hi"])
    p.set_friction_coefficient(case["mu_grains"], "grain", "grain")
    p.set_friction_coefficient(case["mu_walls"], "grain", "wall")
    if "velocities" in case:
        p.body_velocity()[: len(r), :] = np.asarray(case["velocities"])
    p.contact_detection_d = float(r.max()) if alert is None else float(alert)
    if p.n_particles() != len(r):
        raise RuntimeError("unexpected particle count in MigFlow problem")
    forces = np.ascontiguousarray(m[:, None] * case["gravity"][None, :])
    return p, forces


class _StdoutLog:
    """Send fd 1 (MigFlow's C printf and its Python prints) to a temporary
    file, so that the solver's messages can be counted step by step:
    ``iterate(..., force_motion=1)`` returns 1 even when the queue did not
    converge; only the printed "Warning : Convergence of the queue not
    reached" tells."""

    def __init__(self):
        import ctypes
        import tempfile

        self._libc = ctypes.CDLL(None)
        self._file = tempfile.TemporaryFile()
        sys.stdout.flush()
        self._libc.fflush(None)
        self._saved = os.dup(1)
        os.dup2(self._file.fileno(), 1)
        self._pos = 0

    def read(self) -> str:
        """Text written since the last call (outside the timed region)."""
        sys.stdout.flush()
        self._libc.fflush(None)
        self._file.seek(self._pos)
        data = self._file.read()
        self._pos += len(data)
        return data.decode(errors="replace")

    def close(self):
        sys.stdout.flush()
        self._libc.fflush(None)
        os.dup2(self._saved, 1)
        os.close(self._saved)
        self._file.close()


QUEUE_WARNING = "Convergence of the queue not reached"


def run(case, mode="iterate", max_nsub=8, alert=None, quiet=False, time_budget=None):
    from migflow import time_integration

    p, forces = build_problem(case, alert)
    dt, tol = case["dt"], case["tolerance"]
    lo, hi, r = case["box_lo"], case["box_hi"], case["radii"]

    def step():
        if mode == "iterate":
            return bool(p.iterate(dt, forces, tol=tol, force_motion=1))
        # _advance_particles returns the number of sub-steps; convergence
        # of the last sub-step is not returned, so report sub-steps > 1.
        nsub = time_integration._advance_particles(p, forces, dt, 1, tol, max_nsub=max_nsub)
        return nsub

    initial_overlap = max_overlap(case["positions"], r, lo, hi)
    rec = {
        k: [] for k in ("seconds", "converged", "solves", "contacts", "overlap", "failures", "nsub", "cpu", "t_solve")
    }
    warmup_failures = 0
    nsteps = case["n_warmup"] + case["n_steps"]
    log = _StdoutLog()
    start = time.perf_counter()
    stopped_early = None
    try:
        for i in range(nsteps):
            if time_budget is not None and rec["seconds"] and time.perf_counter() - start > time_budget:
                stopped_early = len(rec["seconds"])
                break
            c0 = time.process_time()
            t0 = time.perf_counter()
            res = step()
            t1 = time.perf_counter()
            c1 = time.process_time()
            txt = log.read()
            nfail = txt.count(QUEUE_WARNING)
            if i < case["n_warmup"]:
                warmup_failures += nfail
                if not quiet:
                    print(f"warm-up {i}: {t1 - t0:.4g} s, queue failures {nfail}", file=sys.stderr, flush=True)
                continue
            ncont = len(p.contacts())
            rec["seconds"].append(t1 - t0)
            rec["cpu"].append(c1 - c0)
            rec["failures"].append(nfail)
            rec["nsub"].append(1 if mode == "iterate" else int(res))
            # iterate: converged iff the queue emptied. split: iff the
            # splitting ended converged (no forced motion, which MigFlow's
            # time_integration announces with "Moving Particles ...").
            rec["converged"].append(bool(res) and nfail == 0 if mode == "iterate" else "Moving Particles" not in txt)
            rec["solves"].append(int(p.get_iters_contacts_solve()))
            rec["t_solve"].append(float(p.get_time_contacts_solve()))
            rec["contacts"].append(int(ncont))
            rec["overlap"].append(max_overlap(p.position(), r, lo, hi))
            if not quiet:
                print(
                    f"step {i - case['n_warmup']}: {t1 - t0:.4g} s, "
                    f"queue failures {nfail}, sub-steps {rec['nsub'][-1]}, "
                    f"solves {rec['solves'][-1]}, contacts {ncont}, "
                    f"overlap {rec['overlap'][-1]:.3g} m",
                    file=sys.stderr,
                    flush=True,
                )
    finally:
        log.close()
    sweeps = [s / c if c else 0.0 for s, c in zip(rec["solves"], rec["contacts"])]
    nnc = sum(1 for c in rec["converged"] if not c)
    out = {
        "seconds_per_step": float(np.median(rec["seconds"])),
        "seconds_per_step_all": rec["seconds"],
        "cpu_seconds_per_step": float(np.median(rec["cpu"])),
        "cpu_seconds_per_step_all": rec["cpu"],
        "max_overlap": float(max(rec["overlap"])),
        "max_overlap_all": rec["overlap"],
        "initial_overlap": initial_overlap,
        "n_grains": int(len(r)),
        "dim": int(case["dim"]),
        "tolerance": tol,
        "dt": dt,
        "converged": nnc == 0,
        "n_not_converged": nnc,
        "converged_all": rec["converged"],
        "queue_failures_all": rec["failures"],
        "n_substeps_all": rec["nsub"],
        "warmup_queue_failures": warmup_failures,
        "contact_solves_all": rec["solves"],
        "n_contacts_all": rec["contacts"],
        "sweeps_all": sweeps,
        "migflow_time_solve_all": rec["t_solve"],
        "median_sweeps": float(np.median(sweeps)),
        "settings": {
            "code": "MigFlow scontact",
            "version": _migflow_version(),
            "mode": mode,
            "max_nsub": max_nsub if mode == "split" else None,
            "alert": p.contact_detection_d,
            "tolerance_m": tol,
            "mu_grains": case["mu_grains"],
            "mu_walls": case["mu_walls"],
            "inertia_factor": case["inertia_factor"],
            "rotations": True,
            "use_queue": "default (on)",
            "n_warmup": case["n_warmup"],
            "n_steps": case["n_steps"],
            "threads": os.environ.get("MKL_NUM_THREADS", "unset"),
        },
        "stopped_early_after": stopped_early,
        "notes": (
            "MigFlow scontact, tol = absolute zeta [m]; alert = "
            f"{p.contact_detection_d:.3g} m; rotations and friction on; "
            "mode "
            + mode
            + ("" if mode == "iterate" else f" (_advance_particles, max_nsub {max_nsub})")
            + "; a step is converged when MigFlow printed no 'Convergence"
            " of the queue not reached' during it (queue_failures_all "
            "counts them; in split mode a failure triggers the "
            "splitting, n_substeps_all); contact_solves_all = "
            "get_iters_contacts_solve() of the last iterate call "
            "(single contact solves; sweeps = solves/contacts, "
            "contacts = MigFlow's contact list within the alert "
            "distance)."
        ),
    }
    return out


def _migflow_version():
    try:
        from importlib.metadata import version

        return version("migflow")
    except Exception:
        return "unknown"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("case")
    ap.add_argument("out")
    ap.add_argument("--mode", choices=("iterate", "split"), default="iterate")
    ap.add_argument("--max-nsub", type=int, default=8)
    ap.add_argument("--alert", type=float, default=None)
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument(
        "--time-budget",
        type=float,
        default=None,
        help="stop timing (keeping >= 1 timed step) once this "
        "many wall seconds have passed since the first step; "
        "'stopped_early_after' then gives the steps done",
    )
    args = ap.parse_args(argv)
    case = read_case(args.case)
    out = run(case, args.mode, args.max_nsub, args.alert, args.quiet, args.time_budget)
    with open(args.out, "w") as f:
        json.dump(out, f, indent=1)
    print(
        f"{out['dim']}D N={out['n_grains']} tol={out['tolerance']:.3g} m: "
        f"{out['seconds_per_step']:.4g} s/step (median; CPU "
        f"{out['cpu_seconds_per_step']:.4g} s), max overlap "
        f"{out['max_overlap']:.3g} m, not converged "
        f"{out['n_not_converged']}, median sweeps {out['median_sweeps']:.1f}"
    )


if __name__ == "__main__":
    main()
