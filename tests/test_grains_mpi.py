"""Grains distributed over MPI ranks (gransuspension.grains.distributed).

Each test runs tests/mpi/grains_parallel.py under ``mpirun -n 1, 2, 3`` (and 4)
and compares what rank 0 writes:

- a static pile (settled once, then at rest on each number of ranks): the
  walls' vertical loads sum to the weight (static equilibrium; Eq. 24 summed
  over the ranks), and each wall's load agrees between 1, 2, 3 and 4 ranks to
  the tolerance's consequence (each wall contact's impulse is converged to
  ``m zeta / h``, so a wall's force to ``n_contacts m_max zeta / h^2``);
- a short flowing run (the pile slumping under tilted gravity) agrees
  between 1, 2 and 3 ranks to the contact tolerance accumulated over its steps;
- a grain sliding across the cut between two ranks keeps its id, its
  velocity and spin (the analytic sliding of a disk: u = u0 - mu g t,
  omega = -mu g t / (a r)) and the warm-start impulse of its floor contact
  (m g h of the last part) on its new rank;
- a rank that owns no grain (a slab above the pile) neither deadlocks nor
  changes the result (bit for bit the 2-slab run);
- a checkpoint written on 2 ranks (each rank its own grains by id and its
  warm-start impulses, nothing gathered to rank 0) restarts on 1 and on 3.

The 3- and 4-rank runs oversubscribe a 2-core machine (correctness only; the
4-rank pile takes 10 s here); the flowing one runs where there are 3 cores.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "tests" / "mpi" / "grains_parallel.py"
MPIRUN = Path(sys.executable).parent / "mpirun"


def run(n, *args, timeout=600):
    cmd = [str(MPIRUN), "-n", str(n), sys.executable, str(SCRIPT), *map(str, args)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return json.loads(Path(args[1]).read_text())


@pytest.fixture(scope="module")
def piles(tmp_path_factory):
    d = tmp_path_factory.mktemp("pile")
    return {n: run(n, "pile", d / f"pile{n}.json") for n in (1, 2, 3, 4)}


def eq15_load_bound(p):
    """What Eq. 15 allows a resting pile's wall load to differ from its weight
    [N/m]: the load minus the weight is the momentum the grains gained in the
    step over dt (the impulse balance, checked exactly below), and a step that
    meets Eq. 15 leaves the pile's mean velocity within zeta/h of the exact
    one: at most M zeta / dt^2 (M the pile's mass, bounded by n m_max)."""
    return p["n_grains"] * p["mass_max"] * p["zeta"] / p["dt"] ** 2


def test_static_pile_wall_loads_agree_on_1_2_3_4_ranks(piles):
    one = piles[1]
    tol = eq15_load_bound(one)
    for n, p in piles.items():
        assert p["converged"] and p["kinetic_energy"] < 1e-7, (n, p["kinetic_energy"])
        assert p["grains_max_rank"] <= 1.1 * 200 / n, n  # the bisection shares the grains evenly
        vertical = -sum(f[1] for f in p["loads"].values())
        # the impulse balance of the last step, to round-off: walls - weight = momentum gained / dt
        gained = p["momentum_gained"][1] / p["dt"]
        assert vertical - p["weight"] == pytest.approx(gained, abs=1e-12 * p["weight"]), n
        assert abs(gained) <= tol, (n, gained, tol)
        for wall, f in p["loads"].items():  # each run within the bound of the balance: two of them within twice
            assert np.allclose(f, one["loads"][wall], atol=2 * tol, rtol=0), (n, wall, f, one["loads"][wall], tol)


def test_a_rank_with_no_grains_changes_nothing(tmp_path, piles):
    two = run(2, "pile-slabs", tmp_path / "slabs.json")
    three = run(3, "pile-empty", tmp_path / "empty.json")  # the third slab is above the box: empty
    assert three["ids"] == two["ids"]
    assert np.array_equal(three["x"], two["x"])
    assert three["loads"] == two["loads"]
    one = piles[1]
    tol = eq15_load_bound(one)
    for wall, f in two["loads"].items():
        assert np.allclose(f, one["loads"][wall], atol=2 * tol, rtol=0), (wall, f, one["loads"][wall], tol)


def test_short_flow_agrees_on_1_2_3_ranks(tmp_path):
    """The domain decomposition itself, with plain sweeps: the same slump on
    1, 2 (and 3) ranks, to a few zeta per step. Gravity tilted by 45 degrees:
    the pile slumps by 200 zeta (median) in the 10 steps, whatever packing the
    settling left (at 30 degrees, about its angle of repose, it crept by 5 to
    47 zeta depending on the packing). Two converged answers of a step may
    differ by zeta, and a slump carries the differences on: measured, 11 zeta
    at the median and 72 at most between 1 and 2 ranks; bounds of 2 zeta per
    step at the median and 100 zeta for any grain."""
    # 3 ranks where the machine has 3 cores: oversubscribed, the per-sweep exchanges of a flowing
    # pile wait on descheduled ranks (90 s here on 2 shared cores, against 15 s for 1 and 2 ranks)
    counts = (1, 2, 3) if (os.cpu_count() or 1) >= 3 else (1, 2)
    runs = {n: run(n, "flow", tmp_path / f"flow{n}.json", "queue") for n in counts}
    x0 = np.array(runs[1]["x0"])
    moved = np.linalg.norm(np.array(runs[1]["x"]) - x0, axis=1)
    assert np.median(moved) > 20 * 1e-7  # it flows: 10 steps of more than the tolerance
    for n in counts[1:]:
        assert runs[n]["converged"]
        assert np.array_equal(runs[n]["x0"], runs[1]["x0"])
        diff = np.linalg.norm(np.array(runs[n]["x"]) - np.array(runs[1]["x"]), axis=1)
        # each step converged to zeta = 1e-7 m: 10 steps, a few zeta each
        assert np.median(diff) < 20 * 1e-7 and diff.max() < 100 * 1e-7, (n, np.median(diff), diff.max())


def test_anderson_across_two_ranks_meets_eq15_in_fewer_sweeps(tmp_path):
    """The default across ranks: sweeps combined by Anderson's method with the
    products summed over the ranks. On the slumping pile every step meets
    Eq. 15 on both ranks, in fewer sweeps than plain sweeps (a count), and
    the grains move as with plain sweeps: the two converged answers of each
    step differ by a few zeta (here they stay within 20 zeta at the median
    after 10 steps)."""
    plain = run(2, "flow", tmp_path / "plain.json", "queue")
    anderson = run(2, "flow", tmp_path / "anderson.json", "anderson")
    assert plain["converged"] and anderson["converged"]
    assert sum(anderson["sweeps"]) < 0.8 * sum(plain["sweeps"]), (anderson["sweeps"], plain["sweeps"])
    diff = np.linalg.norm(np.array(anderson["x"]) - np.array(plain["x"]), axis=1)
    assert np.median(diff) < 20 * 1e-7, np.median(diff)


def test_a_grain_crossing_ranks_keeps_id_velocity_spin_and_warm_start(tmp_path):
    one = run(1, "cross", tmp_path / "c1.json")
    two = run(2, "cross", tmp_path / "c2.json")
    owners = [s[0][0] for s in two["steps"]]
    assert owners[0] == 0 and owners[-1] == 1  # it crossed from rank 0 to rank 1
    g, mu, a, r = 9.81, 0.3, 0.4, 1e-3
    for k, (s1, s2) in enumerate(zip(one["steps"], two["steps"])):
        (_, id1, u1, w1, pn1, p1), (_, id2, u2, w2, pn2, p2) = s1[0], s2[0]
        assert id1 == id2 == 0
        assert np.allclose(u2, u1, atol=1e-12) and w2 == pytest.approx(w1, abs=1e-9)
        t = (k + 1) * 1e-3
        if u1[0] > r * abs(w1) + 1e-3:  # sliding: Coulomb friction decelerates and spins it
            assert u2[0] == pytest.approx(0.5 - mu * g * t, rel=1e-6)
            assert w2 == pytest.approx(-mu * g * t / (a * r), rel=1e-6)
        assert p2 == p1 == 2**31  # its floor contact is kept on its owner, whichever that is
        assert pn2 == pytest.approx(pn1, rel=1e-9)  # the warm start went with it
    h = 1e-3 / 2  # two parts per step while it slides at 0.5 m/s (a quarter radius per part)
    assert two["steps"][-1][0][4] == pytest.approx(two["mass"] * g * h, rel=1e-6)


def test_checkpoint_on_2_ranks_restarts_on_1_and_3(tmp_path):
    ck = tmp_path / "ck"
    full = run(2, "checkpoint", tmp_path / "full.json", ck)
    ckfile = ck / "checkpoint_000000020.gsck"
    assert ckfile.exists()
    # each rank's file holds its own grains (by id) and warm start; their union is every grain once
    sys.path.insert(0, str(ROOT / "tests"))
    from test_checkpoint import assert_partitioned, keyed_tables

    tables, other = keyed_tables(ckfile)
    assert set(tables) == {"state/grain_solver/grains/rows", "state/grain_solver/prev/warm"}
    assert other["rank1.h5"] == []
    assert_partitioned(tables)
    assert sorted(np.concatenate(tables["state/grain_solver/grains/rows"]).tolist()) == full["at_checkpoint"]["ids"]
    pts = full["output_points"]
    assert len(pts) >= 2 and set(pts) == {200}  # each output gathers every grain
    x = np.array(full["x"])
    for n in (1, 2, 3):
        r = run(n, "resume", tmp_path / f"r{n}.json", ckfile)
        assert r["step"] == 40
        # the state comes back exactly, by grain id, whatever the number of ranks
        assert r["restored"] == full["at_checkpoint"], n
        # then 20 steps at rest: each contact of a column of 20 grains converged to zeta = 1e-7 m
        # per step (measured 2e-6 m on 3 ranks)
        diff = np.abs(np.array(r["x"]) - x).max()
        assert diff < 20 * 20 * 1e-7, (n, diff)
        for wall, f in r["loads"].items():
            assert np.allclose(f, full["loads"][wall], atol=0.05, rtol=0), (n, wall)


def test_a_guard_failing_on_one_rank_stops_every_rank(tmp_path):
    """NaN in one rank's grains: every rank raises the "nan" guard at the same
    step (the guards agree), instead of the others waiting in the next exchange."""
    r = run(2, "nan", tmp_path / "nan.json", timeout=300)
    assert [s["guard"] for s in r["stopped"]] == ["nan", "nan"]
    assert r["stopped"][0]["step"] == r["stopped"][1]["step"] == 4
    assert "rank 1 stopped the run" in r["stopped"][0]["message"]


# ------------------------------------------------------ one rank, no mpirun


def test_partition_owner_and_bad_slabs():
    from gransuspension.grains.partition import Partition

    p = Partition.slabs(2, 0, [0.01, 0.02])
    assert p.size == 3
    assert p.owner(np.array([[-5.0, 0.0], [0.015, 1.0], [0.02, 0.0], [7.0, 0.0]])).tolist() == [0, 1, 2, 2]
    with pytest.raises(ValueError, match=r"cuts=\[0\.02, 0\.01\]: allowed increasing positions \[m\]"):
        Partition.slabs(2, 0, [0.02, 0.01])
    with pytest.raises(ValueError, match=r"axis=2: allowed a finite integer >= 0 and < 2"):
        Partition.slabs(2, 2, [0.01])
    from mpi4py import MPI

    one = Partition.rcb(MPI.COMM_SELF, np.random.default_rng(0).uniform(size=(50, 3)))
    assert one.size == 1 and np.all(one.owner(np.zeros((4, 3))) == 0)


def test_grain_ids_survive_removal_and_extension():
    from gransuspension.grains import Grains

    g = Grains(2)
    g.add(np.arange(10.0)[:, None] * [1.0, 0.0], 0.1, density=1.0)
    g.remove(np.arange(10) % 3 == 0)
    assert g.ids.tolist() == [1, 2, 4, 5, 7, 8]
    rows = g.rows(g.ids > 4)
    g.remove(g.ids > 4)
    g.extend(rows)
    assert g.ids.tolist() == [1, 2, 4, 5, 7, 8] and np.array_equal(g.x[-3:], rows["x"])
    assert g.add([[20.0, 0.0]], 0.1, density=1.0).tolist() == [6] and g.ids[-1] == 10  # ids are never reused


def test_a_distributed_solver_refuses_a_partition_of_other_ranks_and_a_bad_rebalance():
    from gransuspension.grains import Boundaries, DistributedGrainSolver, Grains
    from gransuspension.grains.partition import Partition
    from mpi4py import MPI

    g = Grains(2)
    g.add([[0.0, 0.0], [1.0, 0.0]], 0.1, density=1.0)
    with pytest.raises(ValueError, match=r"partition='2 boxes in 2D': allowed 1 boxes \(one per rank\) in 2D"):
        DistributedGrainSolver(g, Boundaries(2), comm=MPI.COMM_SELF, partition=Partition.slabs(2, 0, [0.5]))
    with pytest.raises(ValueError, match=r"rebalance=0\.5: allowed a number >= 1 \[-\] \(inf: never\)"):
        DistributedGrainSolver(g, Boundaries(2), comm=MPI.COMM_SELF, rebalance=0.5)
