"""Grains distributed over MPI ranks: ``mpirun -n N python tests/mpi/grains_parallel.py MODE out.json [...]``.

Modes (rank 0 writes ``out.json``; tests/test_grains_mpi.py compares ranks):

* ``pile``: 2D polydisperse disks settling in a box (friction 0.3), then at
  rest; the walls' loads (Eq. 24, summed over ranks), the weight, the
  positions by grain id. ``pile-empty``: the same over slabs of which one
  holds no grain (the last rank's, above the box), ``pile-slabs``: the same
  slabs without the empty one.
* ``flow``: the settled pile's box tilted (gravity at 45 deg): a short
  flowing run from the same state.
* ``cross``: one disk sliding on a frictional floor across the cut between
  two slabs: per step its owner, id, velocity, spin and the warm-start
  normal impulse of its floor contact on its owner.
* ``checkpoint ckdir``: the pile through :class:`Simulation`, a checkpoint
  after N steps, N more; ``resume ckfile``: restart it on this number of ranks.
* ``nan``: the pile through :class:`Simulation`; after step 3 the last rank
  makes one of its grains' velocity NaN: every rank must stop with the
  ``"nan"`` guard at the next step (none left waiting in a collective call).
"""

from __future__ import annotations

import json
import math
import re
import sys
from pathlib import Path

import numpy as np
from mpi4py import MPI

from gransuspension.grains import Boundaries, DistributedGrainSolver, Grains, GrainSolver
from gransuspension.grains.partition import Partition
from gransuspension.simulation import Simulation

COMM = MPI.COMM_WORLD
DT = 1e-3
ZETA = 1e-7
R = 1e-3
G = 9.81


def pile_parts(n=200, cols=10):
    rng = np.random.default_rng(3)
    i, j = np.divmod(np.arange(n), cols)
    x = np.column_stack([1.2 * R + 2.3 * R * j, 1.2 * R + 2.3 * R * i]) + rng.uniform(-1e-4, 1e-4, (n, 2))
    grains = Grains(2)
    grains.add(x, rng.uniform(0.95 * R, 1.05 * R, n), density=2500.0)
    walls = Boundaries(2)
    walls.add_box((0, 0), (2.3 * R * cols + 0.2 * R, 0.1), friction=0.3)
    return grains, walls


def solver(grains, walls, partition=None, gravity=(0.0, -G), contact_solver="anderson"):
    """The distributed solver (over the given slabs, kept: no rebalancing; default: bisected)."""
    return DistributedGrainSolver(grains, walls, comm=COMM, partition=partition, gravity=list(gravity), friction=0.3,
                                  tolerance=ZETA, rebalance=1.5 if partition is None else float("inf"),
                                  solver=contact_solver)  # fmt: skip


def by_id(gs, name):
    rows = gs.gather_grains()
    return None if rows is None else rows[name]


def loads(walls):
    return {nm: walls.force(nm).tolist() for nm in walls.names}


def settled_state(steps=400):
    """The pile settled by the one-rank solver (on every rank alike): the start
    of the distributed runs, the same whatever the number of ranks."""
    grains, walls = pile_parts()
    gs = GrainSolver(grains, walls, gravity=[0.0, -G], friction=0.3, tolerance=ZETA)
    for _ in range(steps):
        gs.step(DT)
    return gs.state_dict()


def from_state(state, partition=None, gravity=(0.0, -G), contact_solver="anderson"):
    grains, walls = pile_parts()
    gs = solver(grains, walls, partition, gravity, contact_solver)
    gs.load_state_dict(state, partition)
    gs.solver = contact_solver  # the state's own (the settling solver's) replaced
    return gs, grains, walls


def pile(out, partition=None, steps=40):
    """The settled pile at rest for ``steps`` more steps on this number of ranks."""
    gs, grains, walls = from_state(settled_state(), partition)
    n_max = COMM.allreduce(grains.n, op=MPI.MAX)
    for _ in range(steps - 1):
        gs.step(DT)
    # the momentum the grains gained in the last step (its impulse balance: walls + weight)
    before = COMM.allreduce(grains.momentum(), op=MPI.SUM)
    rep = gs.step(DT)
    gained = COMM.allreduce(grains.momentum(), op=MPI.SUM) - before
    rows = gs.gather_grains()
    ke = COMM.allreduce(grains.kinetic_energy(), op=MPI.SUM)
    wall_contacts = COMM.allreduce(int(np.count_nonzero((gs.contacts.kind != 0) & (gs.contacts.pn > 0))), op=MPI.SUM)
    if COMM.rank == 0:
        Path(out).write_text(json.dumps({
            "ranks": COMM.size, "loads": loads(walls), "weight": float(rows["m"].sum() * G),
            "mass_max": float(rows["m"].max()), "wall_contacts": wall_contacts, "dt": DT, "zeta": ZETA,
            "x": rows["x"].tolist(), "ids": rows["ids"].tolist(), "kinetic_energy": ke, "converged": rep.converged,
            "max_overlap": rep.max_overlap, "sweeps_last": rep.sweeps, "grains_max_rank": n_max,
            "momentum_gained": gained.tolist(), "n_grains": int(len(rows["m"])),
        }))  # fmt: skip


def flow(out, contact_solver, steps=10):
    """From the settled pile, gravity tilted by 45 degrees: the pile slumps (at 30 degrees, about its angle
    of repose, whether it creeps or slumps depends on the packing the settling left: 5e-7 to 5e-6 m in 10 steps).
    ``contact_solver``: "anderson" (sweeps combined across the ranks) or
    "queue" (plain sweeps); the sweeps of every step are recorded.
    """
    tilt = np.deg2rad(45.0)
    gs, grains, walls = from_state(settled_state(), gravity=(G * np.sin(tilt), -G * np.cos(tilt)),
                                   contact_solver=contact_solver)  # fmt: skip
    x0 = by_id(gs, "x")
    sweeps, converged = [], []
    for _ in range(steps):
        rep = gs.step(DT)
        sweeps.append(rep.sweeps)
        converged.append(rep.converged)
    x = by_id(gs, "x")
    if COMM.rank == 0:
        Path(out).write_text(json.dumps({"ranks": COMM.size, "x0": x0.tolist(), "x": x.tolist(),
                                         "loads": loads(walls), "converged": all(converged),
                                         "sweeps": sweeps}))  # fmt: skip


def cross(out, steps=40):
    grains = Grains(2)
    grains.add([[0.006, R]], R, density=2500.0, velocities=[[0.5, 0.0]])
    floor = Boundaries(2)
    floor.add_plane("floor", (0.0, 0.0), (0.0, 1.0), friction=0.3)
    cuts = [0.01] if COMM.size == 2 else [0.01 + 1.0 * k for k in range(COMM.size - 1)]
    part = Partition.slabs(2, 0, cuts) if COMM.size > 1 else None
    gs = DistributedGrainSolver(grains, floor, comm=COMM, partition=part, rebalance=float("inf"), gravity=[0, -G],
                                friction=0.3, tolerance=1e-9)  # fmt: skip
    rec = []
    for _ in range(steps):
        gs.step(DT)
        mine = grains.n == 1
        ids, partner, pn, _ = gs.warm_start_impulses()
        row = [COMM.rank, int(grains.ids[0]), grains.u[0].tolist(), float(grains.omega[0]),
               float(pn[0]) if len(pn) else None, int(partner[0]) if len(pn) else None] if mine else None  # fmt: skip
        got = [r for r in COMM.allgather(row) if r is not None]
        rec.append(got)
    if COMM.rank == 0:
        Path(out).write_text(json.dumps({"ranks": COMM.size, "steps": rec, "mass": float(grains_mass())}))


def grains_mass():
    return 2500.0 * np.pi * R**2


def restored(gs):
    """What a restart must put back exactly, by grain id: positions,
    velocities, spins and the warm-start impulses (their sum, correctly
    rounded: the same whatever the order the ranks hold them in, and count)."""
    rows = gs.gather_grains()
    _, _, pn, _ = gs.warm_start_impulses()
    pn_all = COMM.gather(pn, root=0)
    if COMM.rank != 0:
        return None
    pn_all = np.concatenate(pn_all)
    return {
        "x": rows["x"].tolist(),
        "u": rows["u"].tolist(),
        "omega": rows["omega"].tolist(),
        "ids": rows["ids"].tolist(),
        "pn_count": int(np.count_nonzero(pn_all)),
        "pn_sum": math.fsum(pn_all),
    }


def checkpoint(out, ckdir, n=20):
    """The settled pile through Simulation: a checkpoint at step n, n more steps."""
    gs, grains, walls = from_state(settled_state())
    sim = Simulation(gs, checkpoint_dir=ckdir, checkpoint_every=n, output=Path(ckdir) / "vtk", output_every=n)
    seen = {}

    def at_checkpoint(sim, info):
        if sim.step_count == n:
            seen.update(restored(sim.grains) or {})

    sim.run(gs.time + 2 * n * DT, DT, callback=at_checkpoint)
    x = by_id(sim.grains, "x")
    if COMM.rank == 0:
        vtu = sorted((Path(ckdir) / "vtk").glob("grains_*.vtu"))
        points = [int(re.search(rb'NumberOfPoints="(\d+)"', p.read_bytes()).group(1)) for p in vtu]
        Path(out).write_text(json.dumps({"ranks": COMM.size, "x": x.tolist(), "loads": loads(walls),
                                         "at_checkpoint": seen, "output_points": points}))  # fmt: skip


def resume(out, ckfile, n=20):
    gs, grains, walls = from_state(settled_state(steps=1))  # another state: the restart replaces it
    sim = Simulation(gs)
    sim.restart(ckfile)
    back = restored(sim.grains)
    sim.run(gs.time + n * DT, DT)
    x = by_id(sim.grains, "x")
    if COMM.rank == 0:
        Path(out).write_text(json.dumps({"ranks": COMM.size, "x": x.tolist(), "loads": loads(walls),
                                         "step": sim.step_count, "restored": back}))  # fmt: skip


def nan(out):
    from gransuspension.guards import SimulationError

    gs, grains, walls = from_state(settled_state())
    sim = Simulation(gs)

    def poison(sim, info):
        if info.step == 3 and COMM.rank == COMM.size - 1 and sim.grains.grains.n:
            sim.grains.grains.u[0, 0] = np.nan

    stopped = None
    try:
        sim.run(gs.time + 10 * DT, DT, callback=poison)
    except SimulationError as e:
        stopped = {"guard": e.guard, "step": e.step, "message": str(e)}
    every = COMM.gather(stopped, root=0)
    if COMM.rank == 0:
        Path(out).write_text(json.dumps({"ranks": COMM.size, "stopped": every, "steps": sim.step_count}))


if __name__ == "__main__":
    mode, out = sys.argv[1], sys.argv[2]
    if mode == "pile":
        pile(out)
    elif mode == "pile-slabs":
        pile(out, Partition.slabs(2, 1, [0.01]))
    elif mode == "pile-empty":
        pile(out, Partition.slabs(2, 1, [0.01, 0.2]))
    elif mode == "flow":
        flow(out, sys.argv[3] if len(sys.argv) > 3 else "anderson")
    elif mode == "cross":
        cross(out)
    elif mode == "checkpoint":
        checkpoint(out, sys.argv[3])
    elif mode == "resume":
        resume(out, sys.argv[3])
    elif mode == "nan":
        nan(out)
    else:
        raise SystemExit(f"mode {mode!r}: allowed pile, pile-slabs, pile-empty, flow, cross, checkpoint, resume, nan")
