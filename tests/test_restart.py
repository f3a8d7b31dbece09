"""Exact restarts (issue 17): ``run(T)`` + checkpoint + restart + ``run(2 T)``
takes exactly the steps of ``run(2 T)`` (whole steps of dt, none shortened),
bit for bit dry and immersed with the direct and the reused-LU fluid solvers; the checkpoint
layout is versioned and owned by the classes (``state_dict``), a restart on
another geometry is refused, and a scene restarted in each of its phases
writes the summary of the uninterrupted run."""

from __future__ import annotations

import numpy as np
import pytest

from gransuspension import checkpoint as ckpt

from gransuspension.simulation import Simulation

from test_checkpoint import DT, assert_identical, dry_solver, immersed_parts, record, state

# T is not a whole number of steps: the runs stop at the last whole step before it
T = 6.5 * DT


def build(immersed, solver="direct", **kw):
    if immersed:
        gs, fluid = immersed_parts(solver=solver)
        assert fluid.solver_kind == solver
        return Simulation(gs, fluid, seed=3, **kw)
    return Simulation(dry_solver(), seed=3, **kw)


@pytest.mark.parametrize(
    "immersed, solver", [(False, None), (True, "direct"), (True, "lu")], ids=["dry", "immersed-direct", "immersed-lu"]
)
def test_run_then_restart_then_run_is_bit_for_bit_the_long_run(tmp_path, immersed, solver):
    """run(2 T) against run(T) + checkpoint + restart + run(2 T), the reused LU
    factorisation kept across the restart: bit for bit."""
    kw = {} if solver is None else {"solver": solver}
    full = build(immersed, **kw)
    full.run(2 * T, DT, callback=record)
    assert full.step_count == 13 and full.time == pytest.approx(13 * DT)  # floor(2 T / dt): no shortened step

    first = build(immersed, checkpoint_dir=tmp_path / "ck", **kw)
    first.run(T, DT, callback=record)
    assert first.step_count == 6  # stopped at the last whole step before T
    again = build(immersed, checkpoint_dir=tmp_path / "ck", **kw)
    info = again.restart()
    assert (info.step, info.changed) == (6, [])
    again.run(2 * T, DT, callback=record)
    assert again.step_count == 13
    assert again.time == full.time
    assert_identical(state(again), state(full), 0.0)


def test_a_run_shorter_than_one_step_is_refused():
    sim = Simulation(dry_solver())
    with pytest.raises(ValueError, match=r"t_end=0\.0005: allowed a time at least one whole step dt=0\.001 s after"):
        sim.run(0.5 * DT, DT)
    assert sim.step_count == 0


def test_a_restart_on_other_geometry_with_the_same_counts_is_refused(tmp_path):
    Simulation(dry_solver(), checkpoint_dir=tmp_path / "dry").run(3 * DT, DT)
    moved = dry_solver()
    moved.boundaries.plane_point[1, 0] += 1e-3  # wall_xmax 1 mm further: the same groups and counts
    sim = Simulation(moved)
    with pytest.raises(ckpt.CheckpointError, match=r"the boundaries' geometry .* differs from the checkpoint's"):
        sim.restart(tmp_path / "dry", on_change="ignore")
    assert sim.step_count == 0 and moved.time == 0.0  # nothing half restored

    gs, fluid = immersed_parts(solver="direct")
    Simulation(gs, fluid, checkpoint_dir=tmp_path / "wet").run(2 * DT, DT)
    gs2, fluid2 = immersed_parts(solver="direct")
    fluid2.mesh.geometry.x[:, 0] *= 1.001  # the same vertices and cells, stretched by 0.1 %
    sim = Simulation(gs2, fluid2)
    with pytest.raises(ckpt.CheckpointError, match=r"the fluid mesh has the checkpoint's counts but another geometry"):
        sim.restart(tmp_path / "wet", on_change="ignore")
    assert sim.step_count == 0 and gs2.time == 0.0 and fluid2.t == 0.0


def kinds(folder):
    """{rank file: [(path, kind)]}: each group's ``__kind__`` and each member's type tag."""
    import json

    import h5py

    out = {}
    for f in sorted(folder.glob("rank*.h5")):
        with h5py.File(f, "r") as h:
            groups = []
            h.visititems(lambda name, obj, acc=groups: acc.append((name, obj)) if isinstance(obj, h5py.Group) else None)
            found = []
            for name, g in groups:
                found.append((name, g.attrs.get("__kind__")))
                found += [(f"{name}/{m}", t[0]) for m, t in json.loads(g.attrs.get("__members__", "{}")).items()]
            out[f.name] = found
    return out


def rewrite_manifest(folder, **changes):
    import hashlib
    import json

    m = json.loads((folder / "manifest.json").read_text())
    m.update(changes)
    for e in m["files"]:  # the files' sizes and hashes as they are now
        data = (folder / e["name"]).read_bytes()
        e["bytes"], e["sha256"] = len(data), hashlib.sha256(data).hexdigest()
    (folder / "manifest.json").write_text(json.dumps(m))


def test_the_layout_is_versioned_and_holds_no_class_of_the_package(tmp_path):
    import shutil

    import h5py

    gs, fluid = immersed_parts(solver="lu")
    sim = Simulation(gs, fluid, checkpoint_dir=tmp_path / "ck")
    sim.run(3 * DT, DT, callback=record)
    path, state = ckpt.latest_checkpoint(tmp_path / "ck")
    assert state["format"] == ckpt.FORMAT == 3 and state["step"] == 3
    assert set(state["state"]) == {"grain_solver", "fluid", "coupling", "driver", "attached", "fingerprint"}
    assert sorted(p.name for p in path.iterdir()) == ["manifest.json", "rank0.h5"]
    # plain data only: groups, datasets and attributes; no pickle at all (so no class of the package)
    found = kinds(path)["rank0.h5"]
    assert "pickle" not in {k for _, k in found}, [n for n, k in found if k == "pickle"]
    assert {k for _, k in found} >= {"dict", "array", "keyed"}
    assert isinstance(state["state"]["fluid"]["fields"]["w"], ckpt.Keyed)

    def copy(name):
        shutil.copytree(path, tmp_path / name / path.name)
        return tmp_path / name / path.name

    # another layout version in the manifest: refused, saying which and what is read
    rewrite_manifest(copy("new"), format=99)
    with pytest.raises(ckpt.CheckpointError, match=r"layout version 99, this version reads 3 only$"):
        ckpt.read_checkpoint(tmp_path / "new" / path.name)
    with pytest.raises(ckpt.CheckpointError, match=r"no whole checkpoint .* layout version 99, this version reads 3"):
        Simulation(*immersed_parts(solver="lu")).restart(tmp_path / "new")
    rewrite_manifest(copy("old"), format=2)
    with pytest.raises(ckpt.CheckpointError, match=r"layout version 2, this version reads 3 only \(an older layout"):
        ckpt.read_checkpoint(tmp_path / "old" / path.name)
    # a rank file of another version (its checksum right): refused too
    other = copy("file")
    with h5py.File(other / "rank0.h5", "r+") as h:
        h.attrs["format"] = 7
    rewrite_manifest(other)
    with pytest.raises(ckpt.CheckpointError, match=r"rank0\.h5 of layout version 7 .*this version reads 3 only"):
        ckpt.read_checkpoint(other)
    # a one-file checkpoint of layout 2 (a pickle): refused, not read
    (tmp_path / "v2").mkdir()
    (tmp_path / "v2" / ckpt.checkpoint_name(3)).write_bytes(ckpt.MAGIC + b"\0" * 64)
    with pytest.raises(ckpt.CheckpointError, match=r"layout version 2 \(one pickle file\), this version reads 3 only"):
        Simulation(*immersed_parts(solver="lu")).restart(tmp_path / "v2" / ckpt.checkpoint_name(3))
    # a folder whose manifest is gone (its write did not end): skipped
    (copy("nomanifest") / "manifest.json").unlink()
    with pytest.raises(ckpt.CheckpointError, match=r"no whole checkpoint .*\(no manifest\.json: its write did not end"):
        Simulation(*immersed_parts(solver="lu")).restart(tmp_path / "nomanifest")
    # a checkpoint is not written over a folder that is not one
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "notes.txt").write_text("mine")
    with pytest.raises(ckpt.CheckpointError, match=r"busy' is in the way: allowed a new path or a checkpoint folder"):
        sim.checkpoint(tmp_path / "busy")
    assert (tmp_path / "busy" / "notes.txt").read_text() == "mine"


# a dry channel at a tiny size: rest 30 steps, flow 50 steps fast enough that
# bed grains leave and rows are reloaded (the scene's generator matters)
CHANNEL = dict(width=0.06, fill_height=0.2, cylinder_height=0.06, tolerance=1e-5, t_rest=0.03, t_flow=0.05, V=0.5,
               ramp=0.0, seed=1)  # fmt: skip


def same_run(a, b):
    """Two DragRuns: the same summary (but the wall time), samples and snapshots."""
    sa = {k: v for k, v in a.summary.items() if k != "wall_seconds"}
    sb = {k: v for k, v in b.summary.items() if k != "wall_seconds"}
    assert sa.keys() == sb.keys()
    for k in sa:
        assert sa[k] == sb[k] or (isinstance(sa[k], float) and np.isnan(sa[k]) and np.isnan(sb[k])), k
    for name in ("t", "drag", "n_grains", "converged"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    for which in ("static", "flowing"):
        x, y = getattr(a, which), getattr(b, which)
        assert (x is None) == (y is None), which
        if x is not None:
            assert x.time == y.time, which
            np.testing.assert_array_equal(x.sigma, y.sigma, err_msg=which)


@pytest.mark.parametrize("stop", [0.015, 0.03, 0.05], ids=["rest", "end of rest", "flow"])
def test_a_scene_restarted_in_each_phase_writes_the_uninterrupted_summary(tmp_path, stop):
    from gransuspension.scenes import channel_scene

    scene = channel_scene(**CHANNEL)
    reference = scene.run()
    assert scene.removed > 0 and scene.reloaded > 0 and reference.static is not None
    first = channel_scene(**CHANNEL, checkpoint_dir=tmp_path / "ck")
    first.run(t_end=stop)
    again = channel_scene(**CHANNEL, checkpoint_dir=tmp_path / "ck")
    info = again.restart()
    assert info.step == round(stop / DT) and info.changed == []
    assert again.flowing == first.flowing and (again.static is None) == (first.static is None)
    run = again.run()
    same_run(run, reference)
    run.write_tables(tmp_path / "restarted")
    reference.write_tables(tmp_path / "reference")
    import json

    a, b = (json.loads((tmp_path / d / "summary.json").read_text()) for d in ("restarted", "reference"))
    a.pop("wall_seconds"), b.pop("wall_seconds")
    # where each ran from (its date, its checkpoint folder) apart, the same file
    for k in ("date", "machine", "python"):
        a.pop(k), b.pop(k)
    pa, pb = a.pop("parameters"), b.pop("parameters")
    assert pa.pop("checkpoint_dir") is not None and pb.pop("checkpoint_dir") is None and pa == pb
    assert a == b


@pytest.mark.parametrize("kind", ["hopper", "immersed channel"])
def test_hopper_and_immersed_channel_restarted_in_their_flow_write_the_same_summary(tmp_path, kind):
    from gransuspension.scenes import channel_scene, hopper_scene

    if kind == "hopper":
        args = dict(width=0.08, fill_height=0.15, cylinder_height=0.06, tolerance=1e-5, t_rest=0.02, t_flow=0.06,
                    gate_speed=2.0)  # fmt: skip

        def make(**kw):
            return hopper_scene(**args, **kw)

        stop = 0.05
    else:
        args = dict(CHANNEL, fill_height=0.15, cylinder_height=0.05, t_rest=0.01, t_flow=0.02, fluid_density=1000.0,
                    fluid_viscosity=1e-3, fluid_solver="direct")  # fmt: skip

        def make(**kw):
            return channel_scene(**args, **kw)

        stop = 0.02
    reference = make().run()
    first = make(checkpoint_dir=tmp_path / "ck")
    first.run(t_end=stop)
    assert first.flowing
    again = make(checkpoint_dir=tmp_path / "ck")
    again.restart()
    same_run(again.run(), reference)
