"""Measurements of Sect. 3-4 (Eq. 24-37) against answers fixed by hand."""

import math

import numpy as np
import pytest

from gransuspension import Boundaries, GrainSolver, Grains
from gransuspension import analysis as an
from gransuspension.validation import ValidationError

G = 9.81


# ------------------------------------------------------------ time series
def test_moving_average_of_constant_and_linear_signals():
    """Past-only window [t - 0.5, t]: a constant stays itself; a line a t + b
    sampled every 1 ms gives a (t - span/2) + b once the window is full and
    a (t0 + t)/2 + b before (the truncated window [0, t])."""
    t = np.arange(2001) * 1e-3
    np.testing.assert_allclose(an.moving_average(t, np.full(t.size, 4.2)), 4.2, rtol=1e-14)
    f = 3.0 * t + 1.0
    m = an.moving_average(t, f, span=0.5)
    full = t >= 0.5 - 1e-12
    np.testing.assert_allclose(m[full], 3.0 * (t[full] - 0.25) + 1.0, rtol=1e-12)
    np.testing.assert_allclose(m[~full], 3.0 * t[~full] / 2 + 1.0, rtol=1e-12)
    # vectors, irregular sampling: window mean of the samples in [t-span, t]
    tt = np.array([0.0, 0.1, 0.35, 0.6, 1.2])
    ff = np.column_stack([tt, 2 * tt])
    mm = an.moving_average(tt, ff, span=0.5)
    np.testing.assert_allclose(mm[3], [(0.1 + 0.35 + 0.6) / 3, 2 * (0.1 + 0.35 + 0.6) / 3])
    np.testing.assert_allclose(mm[4], [1.2, 2.4])


def test_window_stats():
    t = np.arange(10.0)
    f = np.where(t % 2 == 0, 1.0, 3.0)
    mean, std = an.window_stats(t, f, 2.0, 7.0)  # samples 2..7: 1,3,1,3,1,3
    assert mean == 2.0 and std == 1.0
    with pytest.raises(ValueError, match=r"t1=1\.0: allowed a time >= t0=5\.0 \[s\]"):
        an.window_stats(t, f, 5.0, 1.0)
    with pytest.raises(ValueError, match="strictly increasing"):
        an.moving_average([0.0, 0.0], [1.0, 2.0])
    with pytest.raises(ValueError, match="span"):
        an.moving_average(t, f, span=-1.0)
    # a window with no sample is what the data give, not a bad argument: a FitError (still a ValueError)
    with pytest.raises(an.FitError, match=r"holds 0 samples"):
        an.window_stats(t, f, 20.0, 30.0)


def test_bad_series_input_names_the_parameter():
    with pytest.raises(
        ValidationError, match=r"t=\[0\.0, 2\.0, 1\.0\]: allowed strictly increasing times \[s\]; t\[1\]=2\.0"
    ):
        an.moving_average([0.0, 2.0, 1.0], [1.0, 2.0, 3.0])
    with pytest.raises(ValidationError, match=r"f=.*: allowed an array of len\(t\)=3 rows; got shape \(2,\)"):
        an.window_stats([0.0, 1.0, 2.0], [1.0, 2.0], 0.0, 1.0)


# ------------------------------------------------------------------ stress
def _lattice(n, d, F):
    """n x n square lattice of disks of diameter d, pressed between a floor
    and a lid with the load F [N/m] per column: every vertical contact and
    both wall contacts of a column carry F."""
    ii, jj = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    x = np.column_stack([ii.ravel() * d + d / 2, jj.ravel() * d + d / 2])
    idx = ii * n + jj
    a, b = idx[:, :-1].ravel(), idx[:, 1:].ravel()  # b above a
    f = np.tile([0.0, F], (a.size, 1))  # force on the upper grain: up
    aw = np.concatenate([idx[:, 0], idx[:, -1]])
    pw = np.concatenate([x[idx[:, 0]] - [0, d / 2], x[idx[:, -1]] + [0, d / 2]])
    fw = np.concatenate([np.tile([0.0, -F], (n, 1)), np.tile([0.0, F], (n, 1))])  # on floor, on lid
    return x, a, b, f, (aw, pw, fw)


def test_stress_of_a_loaded_square_lattice_is_load_over_area():
    """Whole-sample average of Eq. 25 over the box n d x n d: sigma_yy =
    F / d [Pa] (the load per column over its width), all else zero."""
    n, d, F = 6, 0.01, 2.0
    x, a, b, f, bnd = _lattice(n, d, F)
    centre = np.array([[n * d / 2, n * d / 2]])
    sig = an.stress_grid(centre, x, a, b, f, d, radius=10 * n * d, volume=(n * d) ** 2, boundary=bnd)
    np.testing.assert_allclose(sig[0], [[0.0, 0.0], [0.0, F / d]], rtol=1e-13, atol=1e-12)


def test_stress_with_the_paper_volume_counts_contacts_inside_d_over_2():
    """Default V = pi d^2/4 (2D), radius d/2: a grid point at a contact
    location, the next contacts lying at d/sqrt(2) > d/2, sees one contact:
    sigma_yy = F d / (pi d^2 / 4)."""
    n, d, F = 4, 0.01, 2.0
    x, a, b, f, bnd = _lattice(n, d, F)
    p = np.array([[1.5 * d, 2.0 * d]])  # the contact between grains (1,1) and (1,2)
    sig, cnt = an.stress_grid(p, x, a, b, f, d, boundary=bnd, return_count=True)
    assert cnt[0] == 1
    assert sig[0, 1, 1] == pytest.approx(F * d / (math.pi * d**2 / 4), rel=1e-13)
    assert sig[0, 0, 0] == sig[0, 0, 1] == sig[0, 1, 0] == 0.0


@pytest.mark.parametrize("dim", [2, 3])
def test_isotropic_pressure_from_a_hand_built_contact_set(dim):
    """One grain of radius r pushed by 2 dim neighbours along +-e_k with the
    normal force fn: sigma = 2 fn r / V I (compression positive), with
    V = pi d^2/4 (2D) or pi d^3/6 (3D), d = 2 r. The neighbours' contact
    points lie at distance r = d/2 of the centre: inside (inclusive)."""
    r, fn = 1e-3, 5.0
    d = 2 * r
    x = [np.zeros(dim)]
    for k in range(dim):
        for s in (1.0, -1.0):
            e = np.zeros(dim)
            e[k] = s * 2 * r
            x.append(e)
    x = np.array(x)
    a = np.zeros(2 * dim, dtype=np.int64)
    b = np.arange(1, 2 * dim + 1)
    f = fn * (x[b] - x[a]) / (2 * r)  # on the neighbour, away from the centre
    V = math.pi * d**2 / 4 if dim == 2 else math.pi * d**3 / 6
    sig = an.stress_grid(np.zeros((1, dim)), x, a, b, f, d)
    # each pair +-e_k contributes fn * 2r; the centre only sees 2 contacts per axis
    np.testing.assert_allclose(sig[0], (2 * fn * 2 * r) / V * np.eye(dim), rtol=1e-13)
    w, v = an.principal_stresses(sig[0])
    np.testing.assert_allclose(w, 4 * fn * r / V, rtol=1e-13)


def test_principal_stresses_of_a_known_tensor():
    """sigma = R diag(3, 1) R^T with R the rotation by 30 degrees."""
    c, s = math.cos(math.pi / 6), math.sin(math.pi / 6)
    R = np.array([[c, -s], [s, c]])
    sig = R @ np.diag([3.0, 1.0]) @ R.T
    w, v = an.principal_stresses(np.stack([sig, -sig]))
    np.testing.assert_allclose(w[0], [3.0, 1.0], rtol=1e-14)
    np.testing.assert_allclose(w[1], [-1.0, -3.0], rtol=1e-14)
    assert abs(abs(v[0, :, 0] @ R[:, 0]) - 1.0) < 1e-14
    # an antisymmetric part does not change them
    w2, _ = an.principal_stresses(sig + np.array([[0.0, 0.7], [-0.7, 0.0]]))
    np.testing.assert_allclose(w2, [3.0, 1.0], rtol=1e-14)
    w3, _ = an.principal_stresses(np.diag([1.0, 5.0, 2.0]))
    np.testing.assert_allclose(w3, [5.0, 2.0, 1.0])
    with pytest.raises(
        ValidationError, match=r"(?s)sigma=.*: allowed an array of shape \(dim, dim\) .*; got shape \(2, 3\)"
    ):
        an.principal_stresses(np.zeros((2, 3)))


@pytest.mark.parametrize("dim", [2, 3])
def test_stress_from_solver_column_on_a_floor(dim):
    """Three grains stacked on the floor at rest: the contact between the
    first and second carries 2 m g, branch 2 r: sigma_yy = 4 m g r / V at a
    point on that contact; at the floor contact, m_total g r / V."""
    r = 1e-3
    g = Grains(dim)
    x = np.full((3, dim), 0.005)
    x[:, 1] = [r, 3 * r, 5 * r]
    g.add(x, r, 2500.0)
    w = Boundaries(dim)
    w.add_box(lo=(0.0,) * dim, hi=(0.01,) * dim)
    grav = np.zeros(dim)
    grav[1] = -G
    s = GrainSolver(g, w, gravity=grav, tolerance=1e-12)
    for _ in range(3):
        s.step(1e-3)
    p = np.full((2, dim), 0.005)
    p[:, 1] = [2 * r, 0.0]
    V = 1.0
    sig = an.stress_from_solver(s, p, radius=0.5 * r, volume=V)
    m = g.m[0]
    # rel 1e-6: the solver also closes the ~1e-12 m residual overlaps (gap / dt vs g dt)
    assert sig[0, 1, 1] == pytest.approx(4 * m * G * r / V, rel=1e-6)
    assert sig[1, 1, 1] == pytest.approx(3 * m * G * r / V, rel=1e-6)
    off = sig.copy()
    off[:, 1, 1] = 0
    assert np.abs(off).max() < 1e-9 * sig[0, 1, 1]
    # the same contacts through contact_forces() and the flat interface
    a, b, f = s.contact_forces()
    flat = an.stress_grid(p[:1], g.x, a, b, f, 2 * r, radius=0.5 * r, volume=V)
    assert flat[0, 1, 1] == pytest.approx(sig[0, 1, 1], rel=1e-6)


def test_regular_grid_and_width_average():
    d = 0.004
    grid = an.regular_grid((0.0, 0.0), (0.05, 0.1), d)
    s = math.sqrt(2) * d
    assert grid.spacing == pytest.approx(s)
    assert grid.shape == (int(0.05 // s) + 1, int(0.1 // s) + 1)
    np.testing.assert_allclose(np.diff(grid.axes[1]), s)
    assert grid.axes[0][0] == pytest.approx(0.05 - grid.axes[0][-1])  # centred
    y = grid.points[:, 1]
    vals = 2.0 * y + (grid.points[:, 0] - 0.025)  # the x term averages out on the centred grid
    coord, mean, cnt = an.width_averaged_profile(grid.points, vals)
    np.testing.assert_allclose(coord, grid.axes[1])
    np.testing.assert_allclose(mean, 2.0 * grid.axes[1], atol=1e-15)
    assert np.all(cnt == grid.shape[0])
    vals[0] = np.nan  # excluded point
    _, mean2, cnt2 = an.width_averaged_profile(grid.points, vals, bins=np.array([0.0, 0.05, 0.1]))
    assert cnt2.sum() == grid.points.shape[0] - 1
    with pytest.raises(ValidationError, match=r"axis=2: allowed an integer in \[0, 2\)"):
        an.width_averaged_profile(grid.points, vals, axis=2)


def test_bad_stress_input_names_the_parameter():
    x = np.zeros((2, 2))
    with pytest.raises(ValueError, match=r"b=\[5\]: allowed grain indices in \[0, 2\); got range \[5, 5\]"):
        an.stress_grid(np.zeros((1, 2)), x, [0], [5], [[1.0, 0.0]], 0.01)
    with pytest.raises(ValueError, match=r"d=-1\.0: allowed a finite number > 0"):
        an.stress_grid(np.zeros((1, 2)), x, [0], [1], [[1.0, 0.0]], -1.0)
    with pytest.raises(ValueError, match=r"f=.*: allowed an array of shape"):
        an.stress_grid(np.zeros((1, 2)), x, [0], [1], [[1.0, 0.0, 0.0]], 0.01)


# ----------------------------------------------------------------- Janssen
def test_janssen_K_and_y0():
    assert an.janssen_K(0.15) == pytest.approx(0.7416437737576, rel=1e-12)  # "0.74" in the paper
    assert an.janssen_K(0.0) == 1.0
    K, mu_w, W, L, r = 0.74, 0.3, 0.1, 0.2, 0.003
    y0 = an.janssen_y0(K, mu_w, W, r, L)
    assert y0 == pytest.approx((L - 2 * r) * (W - 2 * r) / (2 * K * mu_w * (L + W - 4 * r)), rel=1e-15)
    assert an.janssen_y0(K, mu_w, W, r) == pytest.approx((W - 2 * r) / (2 * K * mu_w), rel=1e-15)  # 2D
    assert an.janssen_wall_friction(y0, K, W, r, L) == pytest.approx(mu_w, rel=1e-14)
    assert an.janssen_K_from_y0(y0, mu_w, W, r, L) == pytest.approx(K, rel=1e-14)
    assert an.janssen_sigma0(0.1, 0.64, 2500.0, rho_f=1000.0) == pytest.approx(0.64 * 1500 * G * 0.1, rel=1e-15)
    with pytest.raises(ValidationError, match=r"W=.*0\.005.*: allowed a length > 2 r \[m\].*; r=.*0\.003"):
        an.janssen_y0(K, mu_w, 0.005, r)


def test_janssen_profile_limits():
    y = np.array([1.0, 0.5, -50.0])
    s = an.janssen_profile(y, 1.0, 0.1, 300.0, Q0=40.0)
    assert s[0] == pytest.approx(40.0)  # the top load at y = H
    assert s[1] == pytest.approx(300 * (1 - math.exp(-5)) + 40 * math.exp(-5), rel=1e-15)
    assert s[2] == pytest.approx(300.0, rel=1e-14)  # saturation


def test_fit_janssen_recovers_synthetic_parameters():
    H, y0, sig0, Q0 = 0.6, 0.045, 700.0, 150.0
    y = np.linspace(0.05, 0.6, 40)
    s = an.janssen_profile(y, H, y0, sig0, Q0=Q0)
    fit = an.fit_janssen(y, s, H)
    assert fit.y0 == pytest.approx(y0, rel=1e-6)
    assert fit.sigma0 == pytest.approx(sig0, rel=1e-6)
    assert fit.Q0 == pytest.approx(Q0, rel=1e-6)
    # tied sigma0 = phi rho g y0 (Eq. 26) and the wall friction of Eq. 27
    phi, rho, W, r = 0.64, 2500.0, 0.1, 0.003
    K = an.janssen_K(0.15)
    y0b = an.janssen_y0(K, 0.12, W, r)  # 2D channel
    sb = an.janssen_profile(y, H, y0b, Q0=Q0, phi_p=phi, rho_p=rho)
    fb = an.fit_janssen(y, sb, H, phi_p=phi, rho_p=rho, K=K, W=W, r=r)
    assert fb.y0 == pytest.approx(y0b, rel=1e-6)
    assert fb.Q0 == pytest.approx(Q0, rel=1e-6)
    assert fb.mu_w == pytest.approx(0.12, rel=1e-6)
    # seeded noise of 1 % of sigma0: y0 within 5 %, sigma0 within 2 %
    rng = np.random.default_rng(1)
    noisy = s + rng.normal(0.0, 0.01 * sig0, s.size)
    fn = an.fit_janssen(y, noisy, H)
    assert abs(fn.y0 / y0 - 1) < 0.05
    assert abs(fn.sigma0 / sig0 - 1) < 0.02
    assert fn.rms == pytest.approx(0.01 * sig0, rel=0.3)


# -------------------------------------------------------- drag number
def test_drag_number_hand_values():
    # 3D: F = 1.2 N, P = 400 Pa, D = 38.1 mm, W = 0.1 m
    assert an.drag_number(1.2, 400.0, 0.0381, 0.1) == pytest.approx(1.2 / (400 * 0.0381 * 0.1), rel=1e-15)
    # 2D per unit depth: F [N/m] / (P D)
    assert an.drag_number(30.0, 400.0, 0.0381) == pytest.approx(30 / (400 * 0.0381), rel=1e-15)
    # P from Eq. 26 at the cylinder, apparent weight when immersed
    P = an.static_pressure(0.3, 0.6, 0.05, 0.64, 2500.0, rho_f=1000.0)
    assert P == pytest.approx(0.64 * 1500 * G * 0.05 * (1 - math.exp(-6)), rel=1e-14)
    fs = an.drag_number_janssen(1.0, 0.0381, 0.3, 0.6, 0.05, 0.64, 2500.0, W=0.1, rho_f=1000.0)
    assert fs == pytest.approx(1.0 / (P * 0.0381 * 0.1), rel=1e-14)
    with pytest.raises(ValueError, match="P=0.0: allowed real numbers > 0 everywhere"):
        an.drag_number(1.0, 0.0, 0.03)


def test_friction_sweep_fits_recover_eq_31_to_33():
    mu_p = np.repeat([0.15, 0.3, 0.45, 0.6], 13)
    mu_w = np.tile(np.round(np.arange(13) * 0.05, 2), 4)
    A = an.A_of_mu_p(mu_p)  # Eq. 32, 2.6 / (0.074 + mu_p)
    assert an.A_of_mu_p(0.15) == pytest.approx(2.6 / 0.224, rel=1e-15)
    B = 1.0 + mu_p
    fs = an.fstar_linear(mu_w, A, B)
    out = an.fit_friction_sweep(mu_p, mu_w, fs)
    np.testing.assert_allclose(out["A"], an.A_of_mu_p(out["mu_p"]), rtol=1e-10)
    np.testing.assert_allclose(out["B"], 1.0 + out["mu_p"], rtol=1e-10)
    assert out["a"] == pytest.approx(2.6, rel=1e-10) and out["b"] == pytest.approx(0.074, rel=1e-9)
    assert an.fit_fstar_linear(mu_w[:13], fs[:13]) == pytest.approx((A[0], B[0]), rel=1e-10)
    # Eq. 33: A mu_w + B exp(-C (mu_w - D)^2)
    m = np.linspace(0.0, 0.6, 25)
    p = (8.0, 3.0, 20.0, 0.12)
    est = an.fit_fstar_gauss(m, an.fstar_gauss(m, *p), p0=(7.0, 2.5, 15.0, 0.1))
    np.testing.assert_allclose(est, p, rtol=1e-6)
    est_fixed = an.fit_fstar_gauss(m, an.fstar_gauss(m, *p), A=8.0)
    np.testing.assert_allclose(est_fixed, p, rtol=1e-6)


def test_bad_drag_input_names_the_parameter_and_data_failures_are_fit_errors():
    with pytest.raises(
        ValidationError, match=r"Fstar=\[1\.0, 2\.0\]: allowed an array of the shape of mu_w \(3,\); got shape \(2,\)"
    ):
        an.fit_fstar_linear([0.3, 0.4, 0.5], [1.0, 2.0])
    with pytest.raises(
        ValidationError, match=r"mu_w=.*: allowed >= 4 points \(the 4 free parameters of Eq\. 33\); got 3"
    ):
        an.fit_fstar_gauss([0.1, 0.2, 0.3], [1.0, 2.0, 3.0])
    with pytest.raises(ValidationError, match=r"p0=\[1\.0\]: allowed 4 initial values \(A, B, C, D\); got 1"):
        an.fit_fstar_gauss([0.1, 0.2, 0.3, 0.4], [1.0, 2.0, 3.0, 4.0], p0=[1.0])
    # A = a / (b + mu_p) needs 1/A increasing in mu_p: A increasing is the data's verdict, not a bad argument
    with pytest.raises(an.FitError, match=r"1/A does not increase with mu_p") as err:
        an.fit_A_of_mu_p([0.1, 0.2, 0.4], [1.0, 2.0, 4.0])
    assert isinstance(err.value, ValueError) and not isinstance(err.value, ValidationError)


# ------------------------------------------------ dimensionless numbers
def test_dimensionless_numbers_hand_values():
    V, D, d, rho_p = 0.064, 0.0381, 0.006, 2500.0
    assert an.froude(V, D) == pytest.approx(0.064 / math.sqrt(9.81 * 0.0381), rel=1e-15)
    assert an.froude(V, D, rho_p=2500.0, rho_f=1000.0) == pytest.approx(0.064 / math.sqrt(0.6 * 9.81 * 0.0381))
    assert an.reynolds(V, D, 1000.0, 1e-3) == pytest.approx(1000 * 0.064 * 0.0381 / 1e-3, rel=1e-15)
    gd = an.nominal_shear_rate(V, D)
    assert gd == pytest.approx(0.064 / 0.0381)
    P, eta = 300.0, 0.01
    Im = an.modified_inertial_number(P, gd, d, rho_p, eta)
    assert Im == pytest.approx(math.sqrt((2500 * (0.006 * gd) ** 2 + 39.9 * 0.01 * gd) / 300), rel=1e-15)
    # Eq. 35-36, n = 0.7, H = 0.01 Pa s^1.7
    assert an.shear_thickening_viscosity(4.0, 0.01) == pytest.approx(0.01 * 4.0**0.7, rel=1e-15)
    Is = an.shear_thickening_number(P, gd, d, rho_p, 0.01, n=0.7)
    eta_s = 0.01 * gd**0.7
    assert Is == pytest.approx(math.sqrt((2500 * (0.006 * gd) ** 2 + 39.9 * eta_s * gd) / 300), rel=1e-15)
    # dry: beta eta term vanishes, I = d gamma_dot sqrt(rho_p / P)
    assert an.modified_inertial_number(P, 2.0, d, rho_p, 0.0) == pytest.approx(d * 2 * math.sqrt(2500 / 300))
    with pytest.raises(ValidationError, match=r"rho_f=1000\.0: allowed a density < rho_p=1000\.0 \[kg/m\^3\]"):
        an.froude(V, D, rho_p=1000.0, rho_f=1000.0)
    with pytest.raises(ValueError, match="eta=0.0: allowed real numbers > 0 everywhere"):
        an.reynolds(V, D, 1000.0, 0.0)


def test_power_law_and_beta_collapse():
    c, e = an.fit_power_law([1.0, 2.0, 4.0], [3.0, 3.0 * 2**0.5, 6.0])
    assert (c, e) == (pytest.approx(3.0, rel=1e-12), pytest.approx(0.5, rel=1e-12))
    # synthetic sweep: three viscosities, F* = 0.8 I_m^0.6 with beta = 39.9
    V = np.tile(np.geomspace(0.01, 0.5, 8), 3)
    eta = np.repeat([1e-3, 1e-2, 5e-2], 8)
    gd = V / 0.0381
    P = 200.0
    Im = an.modified_inertial_number(P, gd, 0.006, 2500.0, eta, beta=39.9)
    out = an.fit_collapse(0.8 * Im**0.6, P, gd, 0.006, 2500.0, eta)
    assert out["beta"] == pytest.approx(39.9, rel=1e-4)
    assert out["e"] == pytest.approx(0.6, rel=1e-6) and out["c"] == pytest.approx(0.8, rel=1e-5)


@pytest.mark.parametrize("fit_n, resamples", [(False, 100), (True, 40)])
def test_collapse_constants_are_recovered_within_their_bootstrap_uncertainty(fit_n, resamples):
    """A synthetic sweep with the paper's constants (beta = 39.9, n = 0.7 for
    I_s) and 5 % log-normal scatter on F*, as seed-to-seed scatter: the
    bootstrap's 95 % range of each constant holds the true value, and its
    one-sigma range is narrower than +-25 % (the data pin the constants)."""
    rng = np.random.default_rng(3)
    V = np.tile(np.geomspace(0.01, 0.5, 6), 4)
    eta = np.repeat([1e-3, 1e-2, 5e-2, 2e-1], 6)
    gd = V / 0.0381
    P = np.repeat([600.0, 300.0], 12)
    n = 0.7 if fit_n else None
    exact = an.shear_thickening_number(P, gd, 0.006, 2500.0, eta, n=0.7, beta=39.9) if fit_n else \
        an.modified_inertial_number(P, gd, 0.006, 2500.0, eta, beta=39.9)  # fmt: skip
    Fstar = 0.8 * exact**0.6 * np.exp(0.05 * rng.standard_normal(V.size))
    out = an.fit_collapse_spread(Fstar, P, gd, 0.006, 2500.0, eta, fit_n=fit_n, resamples=resamples, seed=0)
    assert out["resamples"] == resamples
    for key, true in (("beta", 39.9), ("n", n), ("e", 0.6)):
        if true is None:
            assert out[key] is None
            continue
        lo, hi = out[key + "_95"]
        assert lo <= true <= hi, (key, out[key + "_95"])
        lo, hi = out[key]
        assert hi - lo < 0.5 * true, (key, out[key])


# ---------------------------------------------------------- kinematics
def test_shear_zone_aspect_of_circular_and_elongated_fields():
    """An isotropic shear-rate field about the obstacle gives 1 (whatever the
    grid's box); a Gaussian of widths s_y = 2 s_x gives the ratio of its
    second moments within the circle, computed here by quadrature of the
    same weights; NaN points are left out."""
    grid = an.regular_grid((0.0, 0.0), (0.1, 0.12), 0.002)
    c = np.array([0.05, 0.06])
    r = np.hypot(*(grid.points - c).T)
    iso = np.exp(-r / 0.02)
    assert an.shear_zone_aspect(grid.points, iso, c, 0.019) == pytest.approx(1.0, abs=0.02)
    dx, dy = (grid.points - c).T
    ell = np.exp(-0.5 * ((dx / 0.01) ** 2 + (dy / 0.02) ** 2))
    ring = (r > 0.019) & (r <= 0.045)
    expected = np.sqrt(np.sum(ell[ring] * dy[ring] ** 2) / np.sum(ell[ring] * dx[ring] ** 2))
    assert expected > 1.3
    g = np.where(grid.points[:, 0] > 0.099, np.nan, ell)  # a column with no grains
    ring &= np.isfinite(g)
    expected = np.sqrt(np.sum(ell[ring] * dy[ring] ** 2) / np.sum(ell[ring] * dx[ring] ** 2))
    assert an.shear_zone_aspect(grid.points, g, c, 0.019, reach=0.045) == pytest.approx(expected, rel=1e-12)


def test_shear_rate_of_a_linear_velocity_field():
    """u = (k y, 0): E_xy = E_yx = k/2, gamma_dot = sqrt(2) k/2 = k/sqrt(2)
    everywhere (Eq. 37); a rigid rotation u = (-w y, w x) gives 0."""
    grid = an.regular_grid((0.0, 0.0), (0.05, 0.08), 0.004)
    k = 3.0
    v = np.column_stack([k * grid.points[:, 1], np.zeros(len(grid.points))])
    np.testing.assert_allclose(an.shear_rate_grid(v, grid.shape, grid.spacing), k / math.sqrt(2), rtol=1e-12)
    rot = np.column_stack([-2.0 * grid.points[:, 1], 2.0 * grid.points[:, 0]])
    assert np.abs(an.shear_rate_grid(rot, grid.shape, grid.spacing)).max() < 1e-12
    # pure 3D extension u = (a x, -a y, 0): sqrt(2) a
    g3 = an.regular_grid((0, 0, 0), (0.02, 0.02, 0.02), 0.004)
    v3 = np.column_stack([g3.points[:, 0], -g3.points[:, 1], 0 * g3.points[:, 2]])
    np.testing.assert_allclose(an.shear_rate_grid(v3, g3.shape, g3.spacing), math.sqrt(2), rtol=1e-12)


def test_grain_velocity_grid_and_profile():
    x = np.array([[0.0, 0.0], [0.001, 0.0], [0.01, 0.0], [0.03, 0.002]])
    u = np.array([[1.0, 0.0], [3.0, 0.0], [0.0, -4.0], [0.0, 9.0]])
    pts = np.array([[0.0, 0.0], [0.01, 0.0], [0.5, 0.5]])
    v, cnt = an.grain_velocity_grid(pts, x, u, radius=0.002)
    np.testing.assert_allclose(v[:2], [[2.0, 0.0], [0.0, -4.0]])
    assert np.all(np.isnan(v[2])) and cnt.tolist() == [2, 1, 0]
    prof = an.velocity_profile(x, u, bins=np.array([-0.005, 0.005, 0.015, 0.025]), band=(-0.001, 0.001), V=2.0)
    np.testing.assert_allclose(prof.speed, [1.0, 2.0, np.nan])  # (1 + 3)/2/2, 4/2
    np.testing.assert_allclose(prof.velocity[0], [2.0, 0.0])
    assert prof.count.tolist() == [2, 1, 0]


def test_bad_profile_input_names_the_parameter():
    x = np.array([[0.0, 0.0], [1.0, 0.0]])
    u = np.zeros((2, 2))
    with pytest.raises(ValidationError, match=r"band_axis=2: allowed an integer in \[0, 2\)"):
        an.velocity_profile(x, u, 4, band_axis=2)
    with pytest.raises(ValidationError, match=r"band=\(1\.0, 0\.0\): allowed \(lo, hi\) with lo <= hi \[m\]"):
        an.velocity_profile(x, u, 4, band=(1.0, 0.0))
    with pytest.raises(an.FitError, match=r"no grain in the band"):
        an.velocity_profile(x, u, 4, band=(5.0, 6.0))
    with pytest.raises(ValidationError, match=r"bins=0: allowed an integer >= 1"):
        an.velocity_profile(x, u, 0)
    with pytest.raises(ValidationError, match=r"shape=\(4, 1\): allowed 2 or 3 grid sizes, each >= 2"):
        an.shear_rate_grid(np.zeros((4, 2)), (4, 1), 0.1)


# ------------------------------------------------------------------- plots
def test_every_plot_writes_png_and_pdf(tmp_path):
    from gransuspension import plots

    rng = np.random.default_rng(0)
    t = np.arange(0, 3, 0.01)
    out = [plots.plot_drag_time(t, 1 + 0.2 * rng.standard_normal(t.size), tmp_path / "fig3", window=(1.0, 2.5))]
    y = np.linspace(0.05, 0.6, 20)
    s = an.janssen_profile(y, 0.6, 0.05, 500.0, Q0=100.0)
    out.append(plots.plot_janssen({"channel": (y, s)}, tmp_path / "fig5",
                                  fits={"Eq. 26": {"H": 0.6, "y0": 0.05, "sigma0": 500.0, "Q0": 100.0}},
                                  cylinder=(0.28, 0.32)))  # fmt: skip
    V = np.array([0.01, 0.03, 0.064])
    out.append(plots.plot_drag_velocity({"hopper": (V, [1.0, 1.1, 1.05], [0.1, 0.1, 0.1]),
                                         "experiment": (V, [1.0, 1.0, 1.0], None)}, tmp_path / "fig6"))  # fmt: skip
    grid = an.regular_grid((0, 0), (0.06, 0.08), 0.006)
    sig = np.zeros((len(grid.points), 2, 2))
    sig[:, 0, 0], sig[:, 1, 1], sig[:, 0, 1] = 100.0, 300.0, 50.0
    sig[:, 1, 0] = 50.0
    out.append(plots.plot_stress_field(grid.points, sig, tmp_path / "fig7", cylinder=(0.03, 0.04, 0.02)))
    out.append(plots.plot_stress_field(grid.points, -sig, tmp_path / "fig7c", style="cross"))
    mp = np.repeat([0.15, 0.45], 5)
    mw = np.tile(np.linspace(0, 0.6, 5), 2)
    F = np.exp(-mw) * (1 + mp)
    out.append(plots.plot_drag_friction(mp, mw, F, tmp_path / "fig8"))
    out.append(plots.plot_fstar_friction(mp, mw, F, tmp_path / "fig9", fits={0.15: (1.0, 0.5, 10.0, 0.1)}))
    series = {
        "rho_f=1000": {"Fstar": [1.0, 1.2, 2.0], "V": V, "Re": [1, 10, 100], "I_m": [0.1, 0.3, 1], "I_s": [0.2, 0.5, 2]}
    }
    out.append(plots.plot_fstar_dimensionless(series, tmp_path / "fig10", power_laws={"I_m": (2.0, 0.5)}))
    gam = an.shear_rate_grid(np.column_stack([grid.points[:, 1] ** 2, 0 * grid.points[:, 0]]), grid.shape, grid.spacing)
    out.append(plots.plot_shear_velocity(grid.axes, gam, tmp_path / "fig11", cylinder=(0.03, 0.04, 0.02),
                                         profiles={"quasi-static": (grid.axes[0], 1 + grid.axes[0])}))  # fmt: skip
    for png, pdf in out:
        assert png.suffix == ".png" and pdf.suffix == ".pdf"
        assert png.stat().st_size > 1000 and pdf.stat().st_size > 1000
    # the same data, the same bytes: no creation date or version in the files, so a rebuilt figure is no change
    again = plots.plot_drag_friction(mp, mw, F, tmp_path / "again" / "fig8")
    assert [f.read_bytes() for f in again] == [f.read_bytes() for f in out[5]]
    assert all(b"CreationDate" not in pdf.read_bytes() and b"Software" not in png.read_bytes() for png, pdf in out)


def test_a_bad_plot_argument_is_named_with_its_value(tmp_path):
    """A plot asked for an unknown quantity, arrays of mismatched shapes, text for numbers or an unknown style:
    a ValidationError naming the argument, its value (or shape) and what is allowed; no file written."""
    from gransuspension import plots
    from gransuspension.validation import ValidationError

    good = {"Fstar": [1.0, 2.0], "V": [0.01, 0.02]}
    with pytest.raises(ValidationError, match=r"series\['water'\] quantity='I_x': allowed 'Fstar' or one of "
                                              r"\('V', 'Re', 'I_m', 'I_s'\)"):  # fmt: skip
        plots.plot_fstar_dimensionless({"water": {**good, "I_x": [1, 2]}}, tmp_path / "f10")
    with pytest.raises(ValidationError, match=r"power_laws quantity='Fstar': allowed one of \('V', 'Re'"):
        plots.plot_fstar_dimensionless({"water": good}, tmp_path / "f10", power_laws={"Fstar": (1.0, 1.0)})
    with pytest.raises(ValidationError, match=r"series\['water'\]\['Fstar'\]=\[1\.0\]: allowed an array of the "
                                              r"shape of series\['water'\]\['V'\] \(2,\); got shape \(1,\)"):  # fmt: skip
        plots.plot_fstar_dimensionless({"water": {"Fstar": [1.0], "V": [0.01, 0.02]}}, tmp_path / "f10")
    with pytest.raises(ValidationError, match=r"F=\[1\.0, 2\.0\]: allowed an array of the shape of mu_p \(3,\) \[N\]; "
                                              r"got shape \(2,\)"):  # fmt: skip
        plots.plot_drag_friction([0.1, 0.2, 0.3], [0.1, 0.2, 0.3], [1.0, 2.0], tmp_path / "f8")
    with pytest.raises(
        ValidationError, match=r"t=\['0', '1'\]: allowed real numbers of shape .* \[s\]; .*not read from"
    ):
        plots.plot_drag_time(["0", "1"], [1.0, 2.0], tmp_path / "f3")
    with pytest.raises(
        ValidationError, match=r"(?s)F=.*: allowed an array of len\(t\)=3 entries or rows \[N\]; got shape \(2,\)"
    ):
        plots.plot_drag_time([0.0, 1.0, 2.0], [1.0, 2.0], tmp_path / "f3")
    pts, sig = np.zeros((2, 2)), np.zeros((2, 2, 2))
    with pytest.raises(ValidationError, match=r"style='dots': allowed 'ellipse' or 'cross'"):
        plots.plot_stress_field(pts, sig, tmp_path / "f7", style="dots")
    with pytest.raises(
        ValidationError, match=r"(?s)sigma=.*: allowed real numbers of shape \(2, 2, 2\) \[Pa\]; got shape"
    ):
        plots.plot_stress_field(pts, sig[:1], tmp_path / "f7")
    with pytest.raises(ValidationError, match=r"(?s)shear_rate=.*: allowed nx\*ny=2\*3=6 entries.*; got shape \(5,\)"):
        plots.plot_shear_velocity(([0.0, 1.0], [0.0, 1.0, 2.0]), np.zeros(5), tmp_path / "f11")
    with pytest.raises(ValidationError, match=r"series=\{\}: allowed a non-empty dict label -> arrays"):
        plots.plot_drag_velocity({}, tmp_path / "f6")
    assert list(tmp_path.iterdir()) == []


PLOT_KEEPS_BACKEND = """
import sys, matplotlib
import numpy as np
from gransuspension import plots
t = np.linspace(0.0, 1.0, 50)
plots.plot_drag_time(t, 1.0 + t, sys.argv[1])
print(matplotlib.get_backend(), "matplotlib.pyplot" in sys.modules)
"""


def test_plots_leave_the_backend_and_pyplot_alone(tmp_path):
    """A notebook's inline backend survives a plot: plots.py draws on
    ``Figure`` objects and never calls ``matplotlib.use`` nor pyplot."""
    import os
    import subprocess
    import sys

    env = {**os.environ, "MPLBACKEND": "svg"}  # any backend but Agg
    proc = subprocess.run([sys.executable, "-c", PLOT_KEEPS_BACKEND, str(tmp_path / "fig3")], env=env,
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["svg", "False"]
    assert (tmp_path / "fig3.png").stat().st_size > 1000
