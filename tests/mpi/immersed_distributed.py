"""An immersed pile with replicated and with distributed grains:
``mpirun -n N python tests/mpi/immersed_distributed.py out.json``.

80 grains in contact on the floor of a closed 2D box of fluid (the fluid's
redundant LU: its solution does not depend on the number of ranks beyond
round-off), slumping under gravity tilted sideways, so that grains cross from
one rank's cells to another's. The same scene runs twice on the same ranks:
grains replicated (:class:`~gransuspension.grains.GrainSolver`, one NSCD solve
on every rank) and distributed (:class:`~gransuspension.grains.DistributedGrainSolver`,
the coupling of :mod:`gransuspension.distcoupling`). Rank 0 writes both runs'
positions by grain id, the distributed run's owner changes (grains that
migrated), its coupling ghosts (sent, and those with weights on their rank)
and contact ghosts, and the coupling's identities at
the end (the grains' volume against the spread one, the fluid's drag against
minus the grains', summed over the ranks; each grain's kernel weights summed
over the ranks, which must be 1 for every grain: the volume is spread exactly).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from mpi4py import MPI

from gransuspension import Boundaries, Grains, GrainSolver
from gransuspension.grains import DistributedGrainSolver
from gransuspension.kernels import grain_sums
from gransuspension.scenes import fluid_box
from gransuspension.simulation import Simulation

STEPS, DT, ZETA = 12, 2e-3, 1e-8
GRAVITY = [-4.0, -9.81]


def build(distributed: bool) -> Simulation:
    rng = np.random.default_rng(5)
    n = 80
    i, j = np.divmod(np.arange(n), 16)
    x = np.column_stack([0.0062 + 0.00105 * j, 0.0006 + 0.00105 * i]) + rng.uniform(-2e-5, 2e-5, (n, 2))
    grains = Grains(2)
    grains.add(x, np.full(n, 5e-4), density=2500.0)
    walls = Boundaries(2)
    walls.add_box((0.0, 0.0), (0.03, 0.03), friction=0.3)
    fluid = fluid_box([0.03, 0.03], 0.003, density=1000.0, viscosity=5e-3, gravity=GRAVITY, solver="lu")
    kind = DistributedGrainSolver if distributed else GrainSolver
    return Simulation(kind(grains, walls, gravity=GRAVITY, friction=0.3, tolerance=ZETA), fluid)


def by_id(sim):
    """(ids, x, owner rank) of every grain, sorted by id, on every rank."""
    g = sim.grains.grains
    if getattr(sim.grains, "partition", None) is None:  # replicated: every rank holds every grain
        return g.ids.copy(), g.x.copy(), np.zeros(g.n, dtype=np.int64)
    parts = MPI.COMM_WORLD.allgather((g.ids, g.x, np.full(g.n, MPI.COMM_WORLD.rank)))
    ids, x, rank = (np.concatenate(p) for p in zip(*parts))
    order = np.argsort(ids)
    return ids[order], x[order], rank[order]


def identities(sim) -> dict:
    """After one more prepare and fluid step: the spread volume and the drag both ways, over the ranks."""
    comm, cp, fluid = MPI.COMM_WORLD, sim.coupling, sim.fluid
    cp.prepare(DT)
    fluid.step(DT)
    n_own = fluid.Q.dofmap.index_map.size_local
    solid = cp.spread(cp.fluid_volume())
    w = cp.node_weights
    unity = cp._row_sums(grain_sums(w.grain, w.weight, cp._n_rows()))  # each grain's (own, distributed) sum
    return {
        "unity_error": comm.allreduce(float(np.abs(unity - 1.0).max(initial=0.0)), op=MPI.MAX),
        "grains_summed": int(sim.grains._reduce(unity.size, "sum")),  # replicated: every grain on every rank
        "volume": sim.grains._reduce(float(sim.grains.grains.volume.sum()), "sum"),  # distributed: over the ranks
        "spread": comm.allreduce(float((cp.nodal_volume[:n_own] * solid[:n_own]).sum())),
        "on_fluid": comm.allreduce(cp.fluid_drag()).tolist(),
        "on_grains": comm.allreduce(cp.drag_forces().sum(axis=0)).tolist(),
    }


def main(out):
    comm = MPI.COMM_WORLD
    result = {"ranks": comm.size, "zeta": ZETA, "steps": STEPS}
    for kind in ("replicated", "distributed"):
        sim = build(kind == "distributed")
        ids, x0, owner0 = by_id(sim)
        sweeps, ghosts = [], []
        for _ in range(STEPS):
            info = sim.step(DT)
            sweeps.append(float(info.grains.sweeps))
            if kind == "distributed":
                cp, n = sim.coupling, sim.grains.grains.n
                weighed = np.unique(cp.node_weights.grain[cp.node_weights.grain >= n]).size  # ghosts with weights
                counts = [cp._halo.n_ghosts, weighed, sim.grains.exchange["ghosts"]]
                ghosts.append([comm.allreduce(c) for c in counts])
        ids, x, owner = by_id(sim)
        result[kind] = {"ids": ids.tolist(), "x0": x0.tolist(), "x": x.tolist(), "sweeps": sweeps,
                        "converged": bool(info.grains.converged), **identities(sim)}  # fmt: skip
        if kind == "distributed":
            result[kind].update(migrated=int(np.count_nonzero(owner != owner0)), ghosts=ghosts,
                                grains_per_rank=np.bincount(owner, minlength=comm.size).tolist())  # fmt: skip
    if comm.rank == 0:
        Path(out).write_text(json.dumps(result))


if __name__ == "__main__":
    main(sys.argv[1])
