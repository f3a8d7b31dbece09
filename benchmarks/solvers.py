"""Contact solvers on captured flowing states, at equal accuracy (issue 12, part 2).

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/solvers.py            # all states found
    .venv/bin/python benchmarks/solvers.py --states tests/data/channel3d_flowing.npz --cap 300

Each state is the input of one NSCD step captured in the flowing channel
(``benchmarks/flow_states.py``: packed contact rows, grain rows, zeta/h): by
default the four 3D states of ``benchmarks/work/states3d`` (6,651 spheres,
31-37k contacts, zeta = 1e-6 m, dt = 1 ms; made by flow_states.py, not in
git) when present, and the two of ``tests/data``. Every solver starts from
the same warm start and stops on the same test, Eq. 15: a whole plain
Gauss-Seidel sweep over every contact that changes none by more than zeta
(the global solvers end on such a sweep too). ``anderson`` is the default
(over the working set of GrainSolver's margin), ``anderson_every`` the same
over every contact (the default before the working set). Per state and solver:

* ``sweeps``: work in sweeps-equivalent (single-contact solves / contacts;
  for the global solvers a gather or a scatter pass over the contacts
  counts one half, a W product one, a verifying sweep one);
* ``cpu_s`` and ``time_vs_anderson``: CPU time (``time.process_time``) of
  the solve, and its ratio to the Anderson solver's in the same run;
* ``max_overlap``: the largest overlap the answer implies at the end of the
  step, ``h max(u_N - d/h)`` over the contacts [m];
* ``verify_off``: contacts one more plain sweep finds off the tolerance
  (0 for a converged answer); ``dv_vs_anderson``: the largest difference of
  a grain velocity from the Anderson solver's answer [m/s].

Per state, ``passes``: the CPU time of one plain sweep, one gather, one
scatter and one W product (gather + scatter) over every contact, medians of
7, and each relative to the sweep. Writes ``benchmarks/results/solvers.json``
stamped with the commit and date (:mod:`gransuspension.provenance`).
"""

from __future__ import annotations

import argparse
import functools
import json
import time
from pathlib import Path

import numpy as np

from gransuspension import provenance
from gransuspension.grains import delassus, nscd
from gransuspension.grains.anderson import solve_contacts_anderson, working_margin
from gransuspension.grains.apgd import solve_contacts_apgd
from gransuspension.grains.mpgp import solve_contacts_mpgp
from gransuspension.grains.nscg import solve_contacts_nscg

HERE = Path(__file__).resolve().parent
#: the captured channel states' gravity [m/s^2] (their free velocities have no other acceleration)
GRAVITY = 9.81
ROOT = HERE.parent


def _queue(C, ends, G, zh, cap):
    dim = 2 if C.shape[1] == 8 else 3
    return nscd.solve_contacts(C, ends, G, zh, cap, True, nscd.SWEEP_ABOVE, nscd.QUEUE_BELOW[dim])


def _anderson(C, ends, G, zh, cap, h=None):
    """The default: Anderson over the working set of GrainSolver's margin, working_margin(h, |g|) (the
    captured channel states: gravity only, |g| = 9.81 m/s^2; ``h`` None: over every contact)."""
    dim = 2 if C.shape[1] == 8 else 3
    margin = np.inf if h is None else working_margin(h, GRAVITY)
    return solve_contacts_anderson(C, ends, G, zh, cap, queue_below=nscd.QUEUE_BELOW[dim], margin=margin)


def _anderson_every(C, ends, G, zh, cap):
    """Anderson over every contact (the default before the working set)."""
    return _anderson(C, ends, G, zh, cap)


def _plain(C, ends, G, zh, cap):
    """Plain sweeps, in order, to the end (no queue)."""
    return nscd.solve_contacts(C, ends, G, zh, cap, True, 2.0, 0.0)


SOLVERS = {
    "queue": _queue,
    "plain_sweeps": _plain,
    "anderson": _anderson,
    "anderson_every": _anderson_every,
    "apgd": solve_contacts_apgd,
    "nscg": solve_contacts_nscg,
    "mpgp": solve_contacts_mpgp,
}


def _ssnewton():
    from gransuspension.grains.ssnewton import solve_contacts_ssnewton

    return solve_contacts_ssnewton


def load(path):
    st = np.load(path)
    return st["C"].astype(float), st["ends"], st["G"].astype(float), float(st["zh"])


def _cpu(f, repeat=7):
    ts = []
    for _ in range(repeat):
        t = time.process_time()
        f()
        ts.append(time.process_time() - t)
    return float(np.median(ts))


def passes(C, ends, G, zh):
    """CPU time of one plain sweep, gather, scatter and W product over every contact [s]."""
    m = len(C)
    nr = 2 if C.shape[1] == 8 else 4
    dim = 2 if nr == 2 else 3
    adj = nscd.contact_adjacency(ends, G, dim)
    order = np.arange(m, dtype=np.int32)
    off = np.empty(m, dtype=np.int32)
    r = np.empty(m * nr)
    dx = np.full(m * nr, 1e-12)

    def sweep():
        Ck, Gk = C.copy(), G.copy()
        nscd.gauss_seidel(Ck, ends, Gk, zh, m, True, 2.0, 0.0, *adj, order, off)

    def copies():
        C.copy(), G.copy()

    Gs = G.copy()
    out = {"sweep": max(_cpu(sweep) - _cpu(copies), 1e-9), "gather": _cpu(lambda: delassus.gather(C, ends, G, r)),
           "scatter": _cpu(lambda: delassus.scatter(C, ends, Gs, dx))}  # fmt: skip
    out["w_product"] = out["gather"] + out["scatter"]
    out.update({f"{k}_vs_sweep": out[k] / out["sweep"] for k in ("gather", "scatter", "w_product")})
    return out


def run_state(path, names, cap, zeta):
    C, ends, G, zh = load(path)
    m = len(C)
    dim = 2 if C.shape[1] == 8 else 3
    h = zeta / zh
    nr = 2 if dim == 2 else 4
    adj = nscd.contact_adjacency(ends, G, dim)
    order = np.arange(m, dtype=np.int32)
    entry = {"state": str(Path(path).relative_to(ROOT)) if Path(path).is_absolute() else str(path), "dim": dim,
             "n_grains": int(np.count_nonzero(G[:, 3 if dim == 2 else 6] > 0)), "contacts": m, "zeta": zeta, "h": h,
             "passes": passes(C, ends, G, zh), "solvers": {}}  # fmt: skip
    answers = {}
    for name in names:
        f = SOLVERS[name] if name in SOLVERS else _ssnewton()
        if f is _anderson:
            f = functools.partial(_anderson, h=h)
        f(C.copy(), ends, G.copy(), zh, 1)  # load the compiled kernels
        Ck, Gk = C.copy(), G.copy()
        t = time.process_time()
        solves, ok = f(Ck, ends, Gk, zh, cap * m)
        cpu = time.process_time() - t
        r = np.empty(m * nr)
        delassus.gather(Ck, ends, Gk, r)
        live = Ck[:, dim + 2] != 0.0
        overlap = float(max(0.0, h * r[::nr][live].max()))
        Cv, Gv = Ck.copy(), Gk.copy()
        _, _, n_off = nscd.gauss_seidel(Cv, ends, Gv, zh, m, True, 2.0, 0.0, *adj, order, np.empty(m, dtype=np.int32))
        answers[name] = Gk
        entry["solvers"][name] = {"sweeps": solves / m, "converged": bool(ok), "cpu_s": cpu, "max_overlap": overlap,
                                  "max_overlap_over_zeta": overlap / zeta, "verify_off": int(n_off)}  # fmt: skip
        print(Path(path).name, name, entry["solvers"][name], flush=True)
    if "anderson" in answers:
        ta = entry["solvers"]["anderson"]["cpu_s"]
        for name, e in entry["solvers"].items():
            e["time_vs_anderson"] = e["cpu_s"] / ta
            e["sweeps_vs_anderson"] = e["sweeps"] / entry["solvers"]["anderson"]["sweeps"]
            e["dv_vs_anderson"] = float(np.abs(answers[name][:, :dim] - answers["anderson"][:, :dim]).max())
    return entry


def default_states():
    work = sorted((HERE / "work" / "states3d").glob("state_*.npz"))
    work = [p for p in work if p.name != "state_01000.npz"]  # the first flowing step: not yet dense flow
    return [str(p) for p in work] + [str(ROOT / "tests" / "data" / f) for f in
                                     ("channel3d_flowing.npz", "channel2d_flowing.npz")]  # fmt: skip


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--states", nargs="*", default=None)
    ap.add_argument("--solvers", default="queue,plain_sweeps,anderson,anderson_every,apgd,nscg,mpgp,ssnewton")
    ap.add_argument("--cap", type=int, default=1000, help="work cap, sweeps-equivalent per contact")
    ap.add_argument("--zeta", type=float, default=1e-6, help="the states' zeta [m] (h = zeta / (zeta/h))")
    ap.add_argument("--output", default=str(HERE / "results" / "solvers.json"))
    a = ap.parse_args()
    st = provenance.stamp(ROOT)
    states = a.states or default_states()
    names = a.solvers.split(",")
    cases = [run_state(p, names, a.cap, a.zeta) for p in states]
    out = dict(st, cap_sweeps=a.cap, cases=cases)
    Path(a.output).write_text(json.dumps(out, indent=1))
    print("wrote", a.output)


if __name__ == "__main__":
    main()
