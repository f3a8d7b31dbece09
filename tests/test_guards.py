"""Runtime guards (issue 6): each built to trigger, each stops the run with a
SimulationError saying what (``guard``), when (time, step) and where, and
leaves the last checkpoint and outputs of the last good state; the warnings of
what is suspicious but not fatal."""

from __future__ import annotations

import logging
import re

import numpy as np
import pytest

from gransuspension import Boundaries, Grains, GrainSolver
from gransuspension import checkpoint as ckpt
from gransuspension.guards import Guards, SimulationError
from gransuspension.scenes import fluid_box
from gransuspension.simulation import Simulation

G = (0.0, -9.81)
DT = 1e-3


def box_grains(n=20, r=1e-3, friction=0.3, **solver):
    i, j = np.divmod(np.arange(n), 5)
    x = np.column_stack([3e-3 + 2.5 * r * j, 2e-3 + 2.5 * r * i])
    grains = Grains(2)
    grains.add(x, np.full(n, r), density=2500.0)
    walls = Boundaries(2)
    walls.add_box((0.0, 0.0), (0.02, 0.04), friction=friction)
    return GrainSolver(grains, walls, gravity=G, friction=friction, **solver)


def pvd_times(path):
    return [float(t) for t in re.findall(r'timestep="([^"]+)"', path.read_text())]


def test_nan_force_stops_and_keeps_the_last_good_state(tmp_path):
    def forces(sim):
        f = np.zeros((sim.grains.grains.n, 2))
        if sim.step_count == 4:  # the 5th step
            f[7, 1] = np.nan
        return f

    sim = Simulation(box_grains(), output=tmp_path / "out", output_every=1, checkpoint_dir=tmp_path / "ck",
                     checkpoint_every=2, extra_forces=forces)  # fmt: skip
    with pytest.raises(
        SimulationError, match=r"non-finite force on grain 7 at x=.* during step 5 \(t=0.004 -> 0.005 s\)"
    ) as e:
        sim.run(10 * DT, DT)
    assert (e.value.guard, e.value.step, e.value.where["grain"]) == ("nan", 5, 7)
    # nothing written after the failure: outputs up to step 4, checkpoint of step 4
    assert pvd_times(tmp_path / "out" / "grains.pvd")[-1] == pytest.approx(4 * DT)
    assert ckpt.latest_checkpoint(tmp_path / "ck")[1]["step"] == 4


def test_nan_grain_state(tmp_path):
    grains = Grains(2)
    grains.add([[0.01, 0.01], [0.05, 0.05]], [1e-3, 1e-3], density=2500.0)
    sim = Simulation(GrainSolver(grains, gravity=G))

    def poison(sim, info):
        if info.step == 2:
            sim.grains.grains.u[1, 0] = np.inf

    with pytest.raises(SimulationError, match=r"grain 1 has a non-finite position or velocity \(x=\[0\.05") as e:
        sim.run(5 * DT, DT, callback=poison)
    assert e.value.guard == "nan" and e.value.step == 3


def test_unconverged_contact_solve_warns_then_stops(caplog):
    # one solve per contact, no splitting, a tolerance far below what that reaches
    gs = box_grains(n=30, tolerance=1e-12, max_sweeps=1, max_splits=0)
    sim = Simulation(gs, guards=Guards(max_unconverged=3))
    for _ in range(40):  # fall onto each other first: contacts
        gs.step(DT)
    with caplog.at_level(logging.WARNING, logger="gransuspension"):
        with pytest.raises(SimulationError, match="did not converge after 0 splits for 3 steps in a row") as e:
            sim.run(1.0, DT)
    assert e.value.guard == "contact" and e.value.step >= 3
    assert "the contact solve did not converge" in caplog.text  # the first one was a warning


def test_grain_leaving_a_dry_scene():
    grains = Grains(2)
    grains.add([[0.035, 0.004]], [1e-3], density=2500.0, velocities=[[0.0, -2.0]])
    walls = Boundaries(2)
    walls.add_segments("shelf", [[0.0, 0.0], [0.03, 0.0]], [[0, 1]])  # the grain is beside it
    sim = Simulation(GrainSolver(grains, walls, gravity=G), guards=Guards(escape_margin=0.01))
    with pytest.raises(SimulationError, match=r"left the domain, e.g. grain 0 at x=\[0\.035.* \(after step 7\)") as e:
        sim.run(0.1, DT)
    assert e.value.guard == "outside" and e.value.step == 7  # 0.004 + 2 m/s * 7 ms > 0.01 m below
    # the same as a warning only
    grains.x[0] = (0.035, 0.004)
    grains.u[0] = (0.0, -2.0)
    warned = Simulation(GrainSolver(grains, walls, gravity=G), guards=Guards(escape="warn", escape_margin=0.01))
    warned.run(10 * DT, DT)


def test_grain_leaving_the_fluid_domain():
    fluid = fluid_box([0.02, 0.02], 0.005, density=1000.0, viscosity=1e-3)
    grains = Grains(2)
    grains.add([[0.01, 0.0185]], [5e-4], density=2500.0, velocities=[[0.0, 1.0]])
    sim = Simulation(GrainSolver(grains), fluid)
    with pytest.raises(
        SimulationError, match=r"grain\(s\) (left the domain|outside the fluid domain), e.g. grain 0"
    ) as e:
        sim.run(0.01, DT)
    assert e.value.guard == "outside" and e.value.where["grain"] == 0


def test_diverging_ksp():
    fluid = fluid_box([0.02, 0.02], 0.005, density=1000.0, viscosity=1e-3, gravity=G, solver="iterative",
                      petsc_options={"ksp_max_it": 1, "ksp_rtol": 1e-14})  # fmt: skip
    grains = Grains(2)
    grains.add([[0.01, 0.01]], [5e-4], density=2500.0)
    sim = Simulation(GrainSolver(grains, gravity=G), fluid)
    with pytest.raises(
        SimulationError,
        match=r"linear solver diverged: .*KSP reason DIVERGED_MAX_IT.* during step 1 \(t=0 -> 0.001 s\)",
    ) as e:
        sim.run(0.01, DT)
    assert e.value.guard == "ksp" and e.value.where["reason"]


def test_non_finite_fluid():
    fluid = fluid_box([0.02, 0.02], 0.005, density=1000.0, viscosity=1e-3, gravity=G, solver="direct")
    grains = Grains(2)
    grains.add([[0.01, 0.01]], [5e-4], density=2500.0)
    sim = Simulation(GrainSolver(grains, gravity=G), fluid)
    sim.step(DT)
    fluid.viscosity.value = np.nan  # a parameter gone bad between steps
    with pytest.raises(SimulationError) as e:
        sim.step(DT)
    assert e.value.guard == "nan" and e.value.step == 2
    assert "non-finite fluid values" in str(e.value) and "during step 2 (t=0.001 -> 0.002 s)" in str(e.value)


def test_overlap_guard_opt_in():
    grains = Grains(2)
    grains.add([[0.01, 0.001], [0.01, 0.0025]], [1e-3, 1e-3], density=2500.0)  # overlap 0.5 mm at the start
    walls = Boundaries(2)
    walls.add_box((0.0, 0.0), (0.02, 0.02))
    sim = Simulation(GrainSolver(grains, walls, gravity=G), guards=Guards(max_overlap=0.2))
    with pytest.raises(SimulationError, match="interpenetration .* of the smallest radius") as e:
        sim.step(DT)
    assert e.value.guard == "overlap"


def test_warnings_for_suspicious_steps(caplog):
    # a fast grain: many sub-steps; cells smaller than the grains: with the
    # cell kernel the porosity is clamped (the smooth kernel's is not)
    fluid = fluid_box([0.01, 0.01], 0.001, density=1000.0, viscosity=1e-3, gravity=G)
    grains = Grains(2)
    grains.add([[0.005, 0.005]], [1.2e-3], density=2500.0, velocities=[[3.0, 0.0]])
    walls = Boundaries(2)
    walls.add_box((0.0, 0.0), (0.01, 0.01))
    with caplog.at_level(logging.WARNING, logger="gransuspension"):
        sim = Simulation(GrainSolver(grains, walls, gravity=G), fluid, guards=Guards(substeps_warning=2),
                         kernel="cell")  # fmt: skip
        sim.step(DT)
        sim.step(DT)
    text = caplog.text
    assert "less than two grain diameters" in text  # validation
    assert "porosity clamped" in text
    assert "sub-steps" in text
    assert text.count("porosity clamped to") == 1  # the 2nd time is not repeated (1st, 10th, 100th...)


def test_guards_parameters_are_checked():
    with pytest.raises(ValueError, match="max_unconverged"):
        Guards(max_unconverged=-1)
    with pytest.raises(ValueError, match="escape"):
        Guards(escape="maybe")


def test_a_bad_guard_threshold_is_named_with_its_value_and_what_is_allowed():
    """Each refusal is a ValidationError naming the threshold, its value and the range (with its unit)."""
    from gransuspension.validation import ValidationError

    with pytest.raises(ValidationError, match=r"Guards\.overlap_warning=-0\.1: allowed a finite number > 0 \[fraction"):
        Guards(overlap_warning=-0.1)
    with pytest.raises(
        ValidationError, match=r"Guards\.escape_margin=-1\.0: allowed None or a finite number >= 0 \[m\]"
    ):
        Guards(escape_margin=-1.0)
    with pytest.raises(ValidationError, match=r"Guards\.max_speed_factor='10': allowed None or .*not read from text"):
        Guards(max_speed_factor="10")
    with pytest.raises(ValidationError, match=r"Guards\.escape='maybe': allowed 'stop', 'warn' or 'off'"):
        Guards(escape="maybe")
    g = Guards(max_unconverged=np.int64(3), substeps_warning=8.0)
    assert type(g.max_unconverged) is int and g.max_unconverged == 3 and type(g.substeps_warning) is int


def test_speed_blow_up_is_stopped_while_finite():
    """A force that runs away (here an extra force of 1000 g on one grain) is
    caught as a speed far above the scene's scale before it turns into NaN."""
    grains = Grains(2)
    grains.add([[0.0, 0.0], [0.01, 0.0]], [1e-3, 1e-3], density=2500.0)

    def runaway(sim):
        f = np.zeros((2, 2))
        f[1, 0] = 1e4 * sim.grains.grains.m[1]
        return f

    sim = Simulation(GrainSolver(grains, gravity=G), extra_forces=runaway)
    with pytest.raises(
        SimulationError, match=r"grain 1 at x=.* moves at 10 m/s, more than 10 times the scene's speed scale 0\.44"
    ) as e:
        sim.run(0.1, DT)
    assert e.value.guard == "speed" and e.value.step == 1 and e.value.where["grain"] == 1
    Simulation(GrainSolver(grains, gravity=G), extra_forces=runaway, guards=Guards(max_speed_factor=None)).step(DT)
