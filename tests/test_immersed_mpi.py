"""Immersed scenes with the grains distributed over MPI ranks (gransuspension.distcoupling).

tests/mpi/immersed_distributed.py runs an immersed pile (80 grains in contact on
the floor of a closed 2D box of fluid, slumping under gravity tilted sideways)
twice on 2 ranks, and on 3 and 4 (oversubscribed here: correctness only; the
fluid's partition then leaves one rank (3) or two (4) without grains, on 4 also
without any kernel entry): grains replicated and distributed. On 4 ranks the
replicated run is the 1-rank one to round-off. The identities of
the coupling hold across the ranks to round-off, a grain migrates between the
ranks with its state, and the two runs agree to the contact tolerance: the
fluid fields the grains see are bit for bit the same (the coupling's sums add
the grains in the order of their ids on either), but the distributed contact
solve (sweeps of each rank's contacts, glued at the interface) is another
iteration than the serial one, converged to the same Eq. 15: each step's
answers differ by up to a few zeta, as between 1 and 2 ranks of a dry flow
(tests/test_grains_mpi.py). The kernel identities and the bit-for-bit forces
are tests/test_coupling.py's, the checkpoints tests/test_checkpoint.py's.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def pile(tmp_path_factory):
    """``pile(ranks)``: tests/mpi/immersed_distributed.py's results on ``ranks``
    ranks (through mpirun; 1: the script alone), each run once per module."""
    runs = {}

    def run(ranks: int) -> dict:
        if ranks not in runs:
            out = tmp_path_factory.mktemp(f"pile{ranks}") / "pile.json"
            mpirun = [] if ranks == 1 else [str(Path(sys.executable).parent / "mpirun"), "-n", str(ranks)]
            cmd = [*mpirun, sys.executable, str(ROOT / "tests" / "mpi" / "immersed_distributed.py"), str(out)]
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
            assert proc.returncode == 0, proc.stdout + proc.stderr
            runs[ranks] = json.loads(out.read_text())
        return runs[ranks]

    return run


def assert_identities(run: dict) -> None:
    """The coupling's identities over the ranks, to round-off: every grain's kernel
    weights sum to 1 (its volume spread exactly; a sum of ~20 weights, < 50 ulp),
    the spread volume is the grains', the fluid gets minus the grains' drag."""
    on_grains, on_fluid = np.array(run["on_grains"]), np.array(run["on_fluid"])
    assert run["grains_summed"] == 80 and run["unity_error"] < 50 * np.finfo(float).eps, run["unity_error"]
    assert run["spread"] == pytest.approx(run["volume"], rel=1e-12)
    assert np.linalg.norm(on_grains) > 0
    assert np.allclose(on_fluid, -on_grains, rtol=0, atol=1e-12 * np.abs(on_grains).max())


@pytest.mark.parametrize("ranks", [2, 3, 4])
def test_immersed_pile_distributed_agrees_with_replicated(pile, ranks):
    r = pile(ranks)
    rep, dist = r["replicated"], r["distributed"]
    zeta = r["zeta"]
    assert rep["converged"] and dist["converged"]
    assert rep["ids"] == dist["ids"] == list(range(80))
    x0, xr, xd = (np.array(v) for v in (rep["x0"], rep["x"], dist["x"]))
    assert np.array_equal(x0, np.array(dist["x0"]))
    assert np.median(np.linalg.norm(xr - x0, axis=1)) > 1000 * zeta  # it flows
    assert max(rep["sweeps"]) > 1  # in contact
    assert dist["migrated"] >= 1  # a grain crossed to another rank's cells (its state went with it)
    assert sum(dist["grains_per_rank"]) == 80 and len(dist["grains_per_rank"]) == ranks
    # the coupling's ghosts: those sent (their kernel reaches one of another rank's node boxes) against
    # those that got weights there (2 ranks: measured 55 and 52 of the 80 grains; the rank's whole box: 80)
    for sent, weighed, _ in dist["ghosts"]:
        assert 0 < weighed <= sent <= 1.25 * weighed, (sent, weighed)
    # each step converged to zeta: 12 steps, a few zeta each (measured on 2 ranks: median 0.07 zeta, largest
    # 1.4 zeta; on 3: 0.14 and 1.3; on 4: 0.07 and 1.35)
    diff = np.linalg.norm(xd - xr, axis=1)
    assert np.median(diff) < 10 * zeta and diff.max() < 100 * zeta, (np.median(diff), diff.max())
    for run in (rep, dist):
        assert_identities(run)


def test_four_ranks_replicated_pile_is_the_one_rank_pile(pile):
    """The replicated grains on 4 ranks, two of which hold no kernel entry at
    all (their nodes out of every grain's reach: once summed as int64 beside
    the others' float64, which made a grain's weights ~1e-304 and its drag
    NaN at step 1), against 1 rank: every rank solves the same contacts with
    the same forces and the fluid's LU does not depend on the partition, so
    the runs differ by round-off only (measured: positions 1e-9 zeta apart,
    drag 1e-14 relative). Bounds: positions within zeta, the contact tolerance
    (a sweep count tipped by round-off moves a grain by up to it), and the
    drag within zeta / h (its change over such a move, h the 3 mm cells)."""
    one, four = pile(1), pile(4)
    zeta, h = one["zeta"], 3e-3
    a, b = one["replicated"], four["replicated"]
    assert a["converged"] and b["converged"] and a["ids"] == b["ids"]
    assert np.abs(np.array(a["x"]) - np.array(b["x"])).max() < zeta
    assert np.allclose(b["on_grains"], a["on_grains"], rtol=zeta / h, atol=0)
    for run in (a, b):
        assert_identities(run)


def test_one_rank_distributed_grains_in_a_fluid_are_the_replicated_ones():
    """On one rank (no mpirun): a DistributedGrainSolver in a fluid gets the
    distributed coupling, whose fields and forces are bit for bit the
    replicated coupling's (no ghosts; its rows in id order), so separated grains
    settling without contacts follow the same trajectory exactly."""
    from gransuspension import Grains, GrainSolver
    from gransuspension.distcoupling import DistributedCoupling
    from gransuspension.grains import DistributedGrainSolver
    from gransuspension.scenes import fluid_box
    from gransuspension.simulation import Simulation

    runs = []
    for kind in (GrainSolver, DistributedGrainSolver):
        fluid = fluid_box([0.02, 0.02], 0.003, density=1000.0, viscosity=5e-3, gravity=[0, -9.81], solver="lu")
        i, j = np.divmod(np.arange(12), 4)
        grains = Grains(2)
        grains.add(np.column_stack([0.004 + 0.004 * j, 0.008 + 0.003 * i]), 5e-4, density=2500.0)
        sim = Simulation(kind(grains, gravity=[0, -9.81], tolerance=1e-8), fluid)
        assert isinstance(sim.coupling, DistributedCoupling) == (kind is DistributedGrainSolver)
        for _ in range(5):
            sim.step(2e-3)
        runs.append((sim.grains.grains.ids.copy(), sim.grains.grains.x.copy(), sim.coupling.grain_forces()))
    (ia, xa, fa), (ib, xb, fb) = runs
    assert np.array_equal(ia, ib) and np.array_equal(xa, xb) and np.array_equal(fa, fb)
    assert np.abs(fa).max() > 0
