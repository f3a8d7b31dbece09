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
# with the correction) within 1 % of Eq. 18-19's balance: 2D on a fine mesh (cells
# d/2; without the correction +10.9 %) and 3D on a coarse one (cells 4 d; +0.19 %
# without). 2D on cells of d and more stays 1-6 % fast (the support is then 2
# cells and the discrete response exceeds the model: benchmarks/results/coupling_mesh.json).
@pytest.mark.parametrize("dim,cells_over_d", [(2, 0.5), (3, 4.0)])
def test_benchmark_terminal_velocity_within_one_percent(dim, cells_over_d):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import coupling_mesh

    row = coupling_mesh.run_case(dim, 10.0, cells_over_d, "smooth")
    assert row["self_induced"]
    assert abs(row["terminal_velocity_rel_error"]) < 0.01
    assert row["clamped_nodes"] == 0
