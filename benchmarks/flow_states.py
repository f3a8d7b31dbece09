"""Capture the contact problems of flowing steps of the channel (inputs of the
NSCD kernel: packed contact rows, grain rows, zeta/h), to study solvers on.

    python benchmarks/flow_states.py --dim 3 --out benchmarks/work/states3d

Writes ``settled.pkl`` (the scene at the end of its rest) and
``state_<step>.npz`` files (C, ends, G, zh) for a few steps of the flowing
window.
"""

import argparse
import pickle
import time
from pathlib import Path

import numpy as np

import gransuspension.grains.solver as gsolver
from gransuspension.scenes import channel_scene


def scene_for(dim, **kw):
    if dim == 3:
        base = dict(width=0.1, depth=0.05, fill_height=0.25, cylinder_height=0.08)
    else:
        base = dict()
    base.update(kw)
    return channel_scene(dim, progress_every=0, **base)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--dim", type=int, default=3)
    ap.add_argument("--out", default="benchmarks/work/states")
    ap.add_argument("--t-rest", type=float, default=1.0)
    ap.add_argument("--t-flow", type=float, default=0.3)
    ap.add_argument("--capture-every", type=int, default=50)
    ap.add_argument("--tolerance", type=float, default=1e-6)
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    sc = scene_for(a.dim, t_rest=a.t_rest, t_flow=a.t_flow, tolerance=a.tolerance)
    print(f"{sc.grains.n} grains")
    state = {"calls": 0, "step": 0}

    def spy_on(orig):
        """``orig`` (a contact solver of grains.solver), saving its inputs at every ``capture_every``-th step."""

        def spy(C, ends, G, zh, max_solves, *args, **kw):
            k = state["step"]
            if sc.flowing and k % a.capture_every == 0 and not state.get(k):
                state[k] = True
                np.savez_compressed(
                    out / f"state_{k:05d}.npz",
                    C=C,
                    ends=ends,
                    G=G,
                    zh=zh,
                    max_solves=max_solves,
                    x=sc.grains.x.copy(),
                    args=np.array(args, dtype=float),
                )
            return orig(C, ends, G, zh, max_solves, *args, **kw)

        return spy

    # whichever solver the scene uses (the default is Anderson's)
    gsolver.solve_contacts = spy_on(gsolver.solve_contacts)
    gsolver.solve_contacts_anderson = spy_on(gsolver.solve_contacts_anderson)
    tic = time.perf_counter()

    def cb(scene, info):
        state["step"] += 1
        r = info.grains
        if state["step"] % 50 == 0:
            print(
                f"step {state['step']} t={scene.simulation.time:.3f} flowing={scene.flowing} {r} "
                f"wall {time.perf_counter() - tic:.1f}s",
                flush=True,
            )
        if scene.flowing and not (out / "settled.pkl").exists():
            with open(out / "settled.pkl", "wb") as f:
                pickle.dump(scene, f)

    sc.run(callback=cb)


if __name__ == "__main__":
    main()
