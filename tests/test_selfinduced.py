"""The self-induced velocity model (gransuspension.selfinduced) against its analytic limits.

- early time (one short step): the impulse spread over the kernel, the
  solenoidal part of it, ``(dim-1)/dim * F dt / rho * int K^2`` (int K^2 from the
  kernel's closed form);
- steady Stokes, 3D: the regularised Stokeslet at its centre,
  ``F <1/r>_KK / (6 pi eta)``, <1/r> over two independent points of the kernel
  (from the kernel's transform, on a fine grid);
- steady Oseen (slip speed 30 nu/R): the wake carries the disturbance away,
  the centre keeps less than 0.3 of the Stokes value;
- the hard-sphere structure factor is 1 for an isolated grain and small in a bed.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gransuspension.selfinduced import SelfInduced, kernel_self_overlap, radius_of_overlap, structure_factor


def _steady(model, force, R, nu, rho, slip=0.0, steps=60):
    """The model's velocity after long steps (geometric dt: every mode settles)."""
    n = 1
    f = np.array([force])
    args = dict(radius=np.array([R]), slip=np.array([slip]), beta=np.zeros(n), rho=rho, nu=nu)
    last = None
    for k in range(steps):
        dt = 1e-6 * R**2 / nu * 1.5**k
        u, _ = model.velocity(f, dt, last=last, **args)
        last = (f, dt, args["radius"], args["slip"], args["beta"])
    return u[0]


@pytest.mark.parametrize("dim", [2, 3])
def test_early_time_is_the_spread_impulse(dim):
    model = SelfInduced(dim)
    model.resize(1)
    R, nu, rho, dt = 3e-3, 1e-6, 1000.0, 1e-9
    F = np.zeros(dim)
    F[1] = 2e-4
    u, slope = model.velocity(F[None], dt, np.array([R]), np.zeros(1), np.zeros(1), rho, nu)
    assert u[0, 1] == pytest.approx(slope[0] * F[1], rel=1e-12)  # no past: the new step's part only
    u = u[0]
    expected = (dim - 1) / dim * F[1] * dt / rho * kernel_self_overlap(dim, R)
    assert u[1] == pytest.approx(expected, rel=0.015)
    assert u[0] == 0.0


def test_steady_stokes_3d_is_the_regularised_stokeslet():
    R, nu, rho, F = 3e-3, 1e-4, 1000.0, 1e-5
    model = SelfInduced(3)
    model.resize(1)
    u = _steady(model, [0.0, F, 0.0], R, nu, rho)
    # <1/r> of r = |x - y|, x and y independent with the density K: radial quadrature of
    # the transform, <1/r> = (2/pi) int_0^inf |K^(k)|^2 dk (3D)
    from gransuspension.selfinduced import _transform

    q = np.linspace(1e-6, 60.0, 600001)
    inv_r = 2 / math.pi * np.trapezoid(_transform(3, q) ** 2, q) / R
    assert u[1] == pytest.approx(F * inv_r / (6 * math.pi * rho * nu), rel=0.005)


def test_oseen_wake_lowers_the_steady_velocity():
    R, nu, rho, F = 3e-3, 1e-6, 1000.0, 1e-6
    model = SelfInduced(3)
    model.resize(1)
    stokes = _steady(model, [0.0, F, 0.0], R, nu, rho)[1]
    model.resize(0)
    model.resize(1)
    oseen = _steady(model, [0.0, F, 0.0], R, nu, rho, slip=30 * nu / R)[1]
    assert 0 < oseen < 0.3 * stokes


def test_radius_of_overlap_inverts_the_overlap_and_structure_factor_limits():
    for dim in (2, 3):
        assert radius_of_overlap(dim, kernel_self_overlap(dim, 2.5e-3)) == pytest.approx(2.5e-3, rel=1e-12)
        assert structure_factor(dim, 0.0) == 1.0
        assert structure_factor(dim, 0.55) < 0.08


# The benchmark's terminal cases (benchmarks/coupling_mesh.py: one grain settling
# for 10 relaxation times on a mesh graded around its path, default smooth kernel
# with the correction and its grid mode, gransuspension/ownresponse.py) within 1 %
# of Eq. 18-19's balance. 2D on a coarse mesh (cells 2 d: +6.3 % at Re 0.1 with
# the continuum model alone, the discrete fluid answering the grain's force with
# 1.2-1.55 times its flow) and a fine one (cells d/2), 3D on a coarse one (cells
# 4 d: +0.02 %). 2D Re 10 was -1.03 to -1.14 % on every mesh from 2 d to d/4 with
# the 3D support (max(3 d, 2 h)); with the 2D one, max(4 d, 2.5 h), every 2D case
# is within 0.48 % (gransuspension/kernels.py).
@pytest.mark.parametrize(
    "dim,re,cells_over_d",
    [(2, 0.1, 2.0), (2, 100.0, 2.0), (2, 0.1, 0.5), (3, 10.0, 4.0), (2, 10.0, 0.5), (2, 10.0, 2.0)],
)  # fmt: skip
def test_benchmark_terminal_velocity_within_one_percent(dim, re, cells_over_d):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import coupling_mesh

    row = coupling_mesh.run_case(dim, re, cells_over_d, "smooth")
    assert row["self_induced"]
    assert abs(row["terminal_velocity_rel_error"]) < 0.01
    assert row["clamped_nodes"] == 0


def test_grid_mode_probe_restores_the_fluid_and_is_kept_per_key():
    """The probe of the discrete fluid's answer (gransuspension/ownresponse.py)
    on a coarse 2D mesh (cells 2 d, support 2.5 cells, the 2D default): none at the first step
    (the others' drag, the screening, is not known yet), one at the second for
    the two grains of one key; the fluid's every field and its clock are put
    back bit for bit; the fluid answers with more flow than the continuum
    model (C > 0: measured 1.2-1.55 times at 2 cells, 1.18 at 3); the key is not probed again;
    the table survives the coupling's state. A grain within 3 supports of a
    wall is not probed (the probe would measure the wall): no grid mode."""
    from gransuspension import Grains, GrainSolver
    from gransuspension.ownresponse import WALL
    from gransuspension.scenes import fluid_box
    from gransuspension.simulation import Simulation

    d, h = 1e-3, 2e-3

    def build(x):
        fluid = fluid_box([60 * d, 60 * d], h, density=1000.0, viscosity=1e-3, gravity=[0.0, -9.81])
        grains = Grains(2)
        grains.add(np.array(x), np.full(len(x), d / 2), density=2500.0)
        return Simulation(GrainSolver(grains, gravity=np.array([0.0, -9.81])), fluid, validate=False), fluid, grains

    sim, fluid, grains = build([[25.1e-3, 30.3e-3], [35.2e-3, 30.1e-3]])
    sim.step(1e-3)
    cp = sim.coupling
    assert cp.own_response.probes == 0
    sim.step(1e-3)
    assert cp.own_response.probes == 1 and cp.own_response.keys.shape == (1, 2)
    before = {name: getattr(fluid, name).x.array.copy() for name in fluid.STATE_FIELDS if getattr(fluid, name, None)}
    clock = (fluid.t, fluid.steps, float(fluid.dt.value), fluid.time_coefficients)
    C, lam = cp.own_response.probe(grains.x[0], d, h, 1e-3)
    for name, arr in before.items():
        assert np.array_equal(getattr(fluid, name).x.array, arr), name
    assert (fluid.t, fluid.steps, float(fluid.dt.value), fluid.time_coefficients) == clock
    assert C > 0 and lam >= 0
    assert cp.own_response.probes == 2
    sim.step(1e-3)
    assert cp.own_response.probes == 2  # the key is kept
    table = cp.state_dict()["own_response"]
    assert np.array_equal(table["keys"], cp.own_response.keys)

    sim, fluid, grains = build([[3e-3, 30.3e-3]])
    for _ in range(3):
        sim.step(1e-3)
    R = sim.coupling.own_response
    assert R.boundary_distance(grains.x)[0] < WALL * 2 * h
    assert R.probes == 0 and not np.any(sim.coupling.self_induced.grid)


def test_steady_response_is_the_long_time_limit_of_the_modes():
    """OwnPart's negligibility test uses SelfInduced.steady: the velocity per
    unit force of a constant force after many steps of the mode model (no
    slip), 2D and 3D, two screenings."""
    from gransuspension.selfinduced import SelfInduced

    for dim in (2, 3):
        m = SelfInduced(dim)
        m.resize(2)
        R, beta, rho, nu = np.array([2e-3, 3e-3]), np.array([50.0, 5.0]), 1000.0, 1e-3
        dt, f = 2e-3, np.zeros((2, dim))
        f[:, 0] = 1.0
        last = None
        for _ in range(4000):
            u, _ = m.velocity(f, dt, R, np.zeros(2), beta, rho, nu, last=last)
            last = (f, dt, R, np.zeros(2), beta)
        np.testing.assert_allclose(u[:, 0], m.steady(R, beta, rho, nu), rtol=1e-6)


def test_grid_mode_probe_does_not_depend_on_the_linear_solver():
    """The probe's flow is 1e-6 of the grid's viscous speed, so it needs the
    linear solve to stop on the probe's own change. A closed box's mean-pressure
    shift once went into the solution too: the pinned pressure then held it,
    the next step's change |b - A w^n| (the iterative solver's stopping scale)
    was the pin's residual, about the hydrostatic pressure, and the iterative
    probe measured the solver's error (C = 777 against -0.0027 with LU, one 2D
    grain on cells of d/4; here, cells of 2 d: 77 against 0.121). The
    iterative and the direct solver's probes of the same grain agree to the
    iterative tolerance's consequence (its rtol 1e-7 of the step's change;
    measured 7e-9 relative), bound 1e-5 relative."""
    from gransuspension import Grains, GrainSolver
    from gransuspension.scenes import fluid_box
    from gransuspension.simulation import Simulation

    d, h = 1e-3, 2e-3
    out = {}
    for solver in ("direct", "iterative"):
        fluid = fluid_box([60 * d, 60 * d], h, density=1000.0, viscosity=1e-3, gravity=[0.0, -9.81], solver=solver)
        grains = Grains(2)
        grains.add(np.array([[30.1e-3, 30.3e-3]]), np.array([d / 2]), density=2500.0)
        sim = Simulation(GrainSolver(grains, gravity=np.array([0.0, -9.81])), fluid, validate=False)
        for _ in range(3):
            sim.step(1e-3)
        out[solver] = sim.coupling.own_response.probe(grains.x[0], d, h, 1e-3)
    assert out["iterative"][0] == pytest.approx(out["direct"][0], rel=1e-5)


@pytest.mark.parametrize("dim", [2, 3])
def test_amplitudes_of_the_complex_layout_load_and_give_the_same_velocities(dim):
    """A checkpoint of before the mode-major layout holds the amplitudes as a
    complex (N, modes, dim) array: loaded, the modes go on as if never saved
    (the same velocities to round-off), and an array of any other shape is
    refused with its shape and the two allowed ones named."""
    rng = np.random.default_rng(3)
    n, nu, rho, dt = 5, 1e-6, 1000.0, 1e-3
    args = dict(radius=rng.uniform(2e-3, 3e-3, n), slip=rng.uniform(0, 1e-2, n), beta=rng.uniform(0, 5, n))
    run, resumed = SelfInduced(dim), SelfInduced(dim)
    run.resize(n)
    last = None
    for _ in range(4):
        f = rng.normal(size=(n, dim))
        run.velocity(f, dt, rho=rho, nu=nu, last=last, **args)
        last = (f, dt, args["radius"], args["slip"], args["beta"])
    pairs = run.amplitudes
    resumed.amplitudes = (pairs[:, :, 0] + 1j * pairs[:, :, 1]).transpose(0, 2, 1)  # (N, modes, dim) complex
    f = rng.normal(size=(n, dim))
    u, slope = run.velocity(f, dt, rho=rho, nu=nu, last=last, **args)
    u2, slope2 = resumed.velocity(f, dt, rho=rho, nu=nu, last=last, **args)
    assert np.abs(u2 - u).max() <= 1e-14 * np.abs(u).max() and np.abs(slope2 - slope).max() <= 1e-14 * slope.max()
    with pytest.raises(ValueError, match=r"amplitudes.*\(5, 3\).*allowed"):
        resumed.amplitudes = np.zeros((5, 3))
