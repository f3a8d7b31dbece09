"""The fluid-grain coupling against numbers the physics fixes.

- porosity: the integral of (1 - phi) equals the grains' volume to round-off;
- the drag the fluid receives is exactly minus the grains' drag (momentum);
- a single grain settling in a large fluid domain, 2D and 3D, grain Reynolds
  numbers 0.1, 10 and 100: terminal velocity within 2 % of the force balance
  of Eq. 18-19 (fluid at rest far away);
- a light grain (density ratio 1.05) in a viscous fluid at a time step 20 times
  its relaxation time: stable, and at the same terminal velocity (Patankar);
- a grain moving across cell faces: the pressure does not depend on the time
  step (no 1/dt spike when it crosses a face);
- a homogeneous suspension settles at the velocity of Eq. 19 with phi^-1.8,
  with either mass source of the continuity equation;
- a dense 2D bed in water consolidates, slower than dry and never faster
  than free fall over its gaps, with the solid-flux mass source;
- a cloud in a 10 Pa s fluid at dt = 1 ms creeps, stable (the implicit pressure);
- 2 MPI ranks give the 1-rank trajectories.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from gransuspension import Boundaries, Grains, GrainSolver
from gransuspension.coupling import Coupling, drag_coefficient
from gransuspension.scenes import fluid_box
from gransuspension.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]
G = 9.81


def grain_volume(d, dim):
    return np.pi * d**3 / 6 if dim == 3 else np.pi * d**2 / 4


def terminal_velocity(d, rho_p, rho_f, eta, dim, phi=1.0, gravity=G):
    """Slip velocity U where gamma(U) U = phi (rho_p - rho_f) V g (Eq. 18-19)."""
    weight = phi * (rho_p - rho_f) * grain_volume(d, dim) * gravity

    def balance(u):
        return drag_coefficient(np.array([d]), np.array([u]), np.array([phi]), rho_f, eta, dim)[0] * u - weight

    return brentq(balance, 1e-14, 1e3, xtol=1e-16, rtol=1e-14)


def viscosity_for(re, d, rho_p, rho_f, dim):
    """Viscosity [Pa s] that gives the grain Reynolds number rho_f U d / eta = re."""
    return brentq(lambda eta: rho_f * terminal_velocity(d, rho_p, rho_f, eta, dim) * d / eta - re, 1e-8, 1e3)


def single_grain(dim, d, rho_p, rho_f, eta, cells_per_d, height_cells=12, volume_factor=1.0):
    h = cells_per_d * d
    lengths = [6 * h, height_cells * h] + ([6 * h] if dim == 3 else [])
    gv = np.zeros(dim)
    gv[1] = -G
    fluid = fluid_box(lengths, h, density=rho_f, viscosity=eta, gravity=gv)
    grains = Grains(dim)
    x0 = np.full(dim, 3.123 * h)  # off the mesh's symmetry planes
    x0[1] = lengths[1] - 3 * h
    grains.add(x0[None], np.array([d / 2]), density=rho_p)
    return Simulation(GrainSolver(grains, gravity=gv), fluid, fluid_volume_factor=volume_factor)


# Cells 10 d wide in 3D and 30 d in 2D: the fluid a grain drags along, at its own
# centre, is then below 0.5 % of its velocity (2D flows decay slowly: Stokes paradox).
@pytest.mark.parametrize("dim,cells_per_d", [(2, 30), (3, 10)])
@pytest.mark.parametrize("re", [0.1, 10.0, 100.0])
def test_terminal_velocity(dim, cells_per_d, re):
    d, rho_p, rho_f = 1e-3, 2500.0, 1000.0
    eta = viscosity_for(re, d, rho_p, rho_f, dim)
    ut = terminal_velocity(d, rho_p, rho_f, eta, dim)
    gamma = drag_coefficient(np.array([d]), np.array([ut]), np.array([1.0]), rho_f, eta, dim)[0]
    tau = rho_p * grain_volume(d, dim) / gamma  # relaxation time [s]
    sim = single_grain(dim, d, rho_p, rho_f, eta, cells_per_d)
    for _ in range(40):  # 10 tau: exp(-10) of the start is left
        sim.step(tau / 4)
    u = -sim.grains.grains.u[0, 1]
    assert re == pytest.approx(rho_f * ut * d / eta, rel=1e-6)
    assert u == pytest.approx(ut, rel=0.02)


@pytest.mark.parametrize("dim,cells_per_d", [(2, 30), (3, 10)])
def test_volume_factor_grain_is_a_smaller_denser_grain(dim, cells_per_d):
    """With fluid_volume_factor f the fluid sees a grain of the same mass and
    f times the volume: its terminal velocity is Eq. 18-19's for the diameter
    d f^(1/dim) and the density rho_p / f (2 %, as above; Re ~ 10)."""
    d, rho_p, rho_f, f = 1e-3, 2500.0, 1000.0, 0.7
    eta = viscosity_for(10.0, d, rho_p, rho_f, dim)
    d_f, rho_pf = d * f ** (1 / dim), rho_p / f
    ut = terminal_velocity(d_f, rho_pf, rho_f, eta, dim)
    assert ut > 1.1 * terminal_velocity(d, rho_p, rho_f, eta, dim)  # the factor matters
    gamma = drag_coefficient(np.array([d_f]), np.array([ut]), np.array([1.0]), rho_f, eta, dim)[0]
    tau = rho_p * grain_volume(d, dim) / gamma
    sim = single_grain(dim, d, rho_p, rho_f, eta, cells_per_d, volume_factor=f)
    for _ in range(40):
        sim.step(tau / 4)
    assert -sim.grains.grains.u[0, 1] == pytest.approx(ut, rel=0.02)


def test_light_grain_is_stable_at_the_fluid_step():
    """Density ratio 1.05, dt = 20 tau: the explicit force would amplify the
    velocity by |1 - dt gamma/m| = 19 per step; Patankar relaxes it monotonically."""
    dim, d, rho_f = 3, 1e-3, 1000.0
    rho_p, eta = 1.05 * rho_f, 0.1
    ut = terminal_velocity(d, rho_p, rho_f, eta, dim)
    gamma = drag_coefficient(np.array([d]), np.array([ut]), np.array([1.0]), rho_f, eta, dim)[0]
    tau = rho_p * grain_volume(d, dim) / gamma
    # cells 20 d wide: the buoyancy of a grain this light nearly cancels its
    # weight, so the dynamic pressure of the fluid it pushes weighs 20 times more
    sim = single_grain(dim, d, rho_p, rho_f, eta, 20)
    history = []
    for _ in range(10):
        info = sim.step(20 * tau)
        history.append(-sim.grains.grains.u[0, 1])
    assert info.coupling.max_patankar > 10
    history = np.array(history)
    assert np.all(np.isfinite(history))
    assert history.max() <= ut * 1.02
    assert history[-1] == pytest.approx(ut, rel=0.02)


def random_grains(dim, n, lengths, d, rng, margin):
    x = rng.uniform(margin, 1.0, (n, dim)) * (np.asarray(lengths) - 2 * margin) + margin
    grains = Grains(dim)
    grains.add(x, np.full(n, d / 2), density=2500.0)
    grains.u[:] = rng.normal(0.0, 0.01, (n, dim))
    return grains


@pytest.mark.parametrize("dim,volume_factor", [(2, 1.0), (3, 1.0), (2, 0.7)])
def test_porosity_and_momentum_exchange(dim, volume_factor):
    """The integral of (1 - phi) equals the grains' volume (times the fluid
    volume factor), and the drag the fluid receives is minus the grains' drag,
    both to round-off."""
    rng = np.random.default_rng(4)
    lengths = [0.04, 0.05, 0.03][:dim]
    d, n = 1e-3, 200
    fluid = fluid_box(lengths, 0.008, density=1000.0, viscosity=1e-3, gravity=[0, -G, 0][:dim])
    grains = random_grains(dim, n, lengths, d, rng, d)
    sim = Simulation(GrainSolver(grains, gravity=[0, -G, 0][:dim]), fluid, fluid_volume_factor=volume_factor)
    for _ in range(3):
        sim.step(1e-3)
    cp = sim.coupling
    assert cp.last_info.located == n
    assert cp.solid_volume() == pytest.approx(volume_factor * grains.volume.sum(), rel=1e-12)
    cp.prepare(1e-3)
    fluid.step(1e-3)
    on_grains = cp.drag_forces().sum(axis=0)
    on_fluid = cp.fluid_drag()
    assert np.linalg.norm(on_grains) > 0
    assert np.allclose(on_fluid, -on_grains, rtol=0, atol=1e-12 * np.abs(on_grains).max())


def test_find_cells_and_outside_leave_the_location_cache_alone():
    """The guards' question (which grains left the mesh?) is answered by the
    coupling's own search, without moving its cache; it agrees with locate."""
    rng = np.random.default_rng(5)
    lengths, d = [0.04, 0.05], 1e-3
    fluid = fluid_box(lengths, 0.008, density=1000.0, viscosity=1e-3, gravity=[0, -G])
    grains = random_grains(2, 50, lengths, d, rng, d)
    cp = Coupling(GrainSolver(grains, gravity=[0, -G]), fluid)
    cell, bary = cp.cell.copy(), cp.bary.copy()
    found, lam, searched = cp.find_cells(grains.x)  # no guess: every point searched
    assert searched == grains.n and np.array_equal(found, cell)
    assert np.allclose(np.maximum(lam, 0) / np.maximum(lam, 0).sum(axis=1, keepdims=True), bary, atol=1e-12)
    assert cp.find_cells(grains.x, cell)[2] == 0  # last step's cells still hold them
    x = grains.x.copy()
    x[[3, 7]] = [[-0.01, 0.02], [0.02, 0.06]]  # out of the box
    assert cp.outside(x).tolist() == [3, 7]
    assert np.array_equal(cp.cell, cell) and np.array_equal(cp.bary, bary)


@pytest.mark.parametrize("dim", [2, 3])
def test_the_walk_from_last_steps_cell_finds_the_cell_that_holds_the_point(dim):
    """NodalMesh.find_cells walks from each guessed cell across the face the
    point lies beyond: the face neighbours share the face opposite each
    vertex, every point moved by up to one cell size from its old cell is
    found in a cell whose barycentric coordinates give the point back
    (sum_i lambda_i X_i = x to round-off, all lambda_i >= -1e-12), and the
    walk places nearly all of them (the bounding-box tree only for the few
    that would cross more than WALK_HOPS faces, and for points outside)."""
    from gransuspension.nodal import NodalMesh

    rng = np.random.default_rng(11)
    lengths, h = [0.04, 0.03, 0.02][:dim], 0.006
    fluid = fluid_box(lengths, h, density=1000.0, viscosity=1e-3)
    nm = NodalMesh(fluid.Q, fluid.porosity.function_space)
    nb_, verts = nm._neighbours, fluid.mesh.topology.connectivity(dim, 0).array.reshape(-1, dim + 1)
    c, i = np.nonzero(nb_ >= 0)
    face = [set(verts[a]) - {verts[a, b]} for a, b in zip(c, i)]
    assert all(f <= set(verts[o]) for f, o in zip(face, nb_[c, i])) and c.size > 0
    x = rng.uniform(0.05, 0.95, (400, dim)) * lengths
    cell, _, searched = nm.find_cells(x)
    assert searched == 400 and (cell >= 0).all()
    step = rng.normal(size=(400, dim))
    moved = np.clip(x + h * rng.uniform(0, 1, (400, 1)) * step / np.linalg.norm(step, axis=1, keepdims=True),
                    0.0, lengths)  # fmt: skip
    moved[:3] = -0.01  # outside: no cell, after the tree's search
    found, lam, searched = nm.find_cells(moved, cell)
    X = fluid.mesh.geometry.x[:, :dim][fluid.mesh.geometry.dofmaps[0]]
    inside = found >= 0
    assert not inside[:3].any() and inside[3:].all()
    assert np.allclose(np.einsum("ki,kid->kd", lam[inside], X[found[inside]]), moved[inside], rtol=0, atol=1e-12)
    assert lam[inside].min() >= -1e-12
    assert 3 <= searched <= 3 + 0.05 * 400


def test_bad_fluid_is_refused():
    fluid = fluid_box([0.02, 0.02], 0.01, density=1000.0, viscosity=1e-3, interaction=False)
    grains = Grains(2)
    grains.add([[0.01, 0.01]], [1e-3], density=2500.0)
    with pytest.raises(ValueError, match="interaction=True"):
        Coupling(GrainSolver(grains), fluid)
    with pytest.raises(ValueError, match="min_porosity"):
        Coupling(GrainSolver(grains), fluid, min_porosity=0.0)
    with pytest.raises(ValueError, match=r"volume_factor=1.5: allowed a number in \(0, 1\]"):
        Coupling(GrainSolver(grains), fluid, volume_factor=1.5)


def crossing_pressure(dt, t_end=0.02):
    """A fixed grain pushed at 0.5 m/s through a very viscous fluid (cells
    4 mm, nu = 1 m^2/s: the flow is quasi-steady, h^2/nu = 1.6e-5 s << dt)
    across 2.5 cells; the largest dynamic pressure [Pa] of each step."""
    h, d = 0.004, 1.5e-3
    fluid = fluid_box([0.04, 0.02], h, density=1.0, viscosity=1.0, structured=True)
    grains = Grains(2)
    grains.add([[0.0105, 0.0101]], [d / 2], density=2500.0, fixed=True)
    grains.u[0] = (0.5, 0.0)
    sim = Simulation(GrainSolver(grains), fluid)
    peak = []
    while sim.time < t_end - 1e-12:
        sim.step(dt)
        peak.append(np.abs(fluid.pressure_dynamic).max())
    return np.array(peak)


def test_pressure_smooth_when_a_grain_crosses_faces():
    """In quasi-steady flow the pressure depends on where the grain is, not on
    the time step: dt and dt/4 agree at the same times, and no step changes it
    by more than a few % (a cell-wise porosity jumps at each face crossing and
    gives a pressure spike ~ 1/dt). Measured: 5.5 % apart, largest change
    between dt/4 steps 2.5 % of the peak."""
    coarse, fine = crossing_pressure(1e-3), crossing_pressure(2.5e-4)
    peak = coarse.max()
    assert peak > 0
    assert np.abs(coarse - fine[3::4]).max() < 0.1 * peak
    assert np.abs(np.diff(fine)).max() < 0.05 * peak


@pytest.mark.parametrize("mass_source", ["porosity", "solid_flux"])
def test_homogeneous_suspension_settles_at_eq19(mass_source):
    """A dilute homogeneous suspension in a closed box (2D, solid fraction ~6 %):
    in the middle, the grains' slip relative to the fluid matches Eq. 19 with
    the porosity correction phi^-1.8, the mixture's weight being carried by the
    pressure: gamma(U, phi) U = phi (rho_p - rho_f) V g, U = u - v/phi. With
    either mass source of the continuity equation."""
    rng = np.random.default_rng(7)
    dim, d, rho_p, rho_f, eta = 2, 1e-3, 2500.0, 1000.0, 0.05
    lengths = [0.06, 0.09]
    n = 400
    h = 0.006
    fluid = fluid_box(lengths, h, density=rho_f, viscosity=eta, gravity=[0, -G], mass_source=mass_source)
    # a jittered lattice (no overlaps), filling the box
    nx, ny = 16, 25
    i, j = np.divmod(np.arange(nx * ny), nx)
    x = np.column_stack([(j + 0.5) * lengths[0] / nx, (i + 0.5) * lengths[1] / ny])
    x += rng.uniform(-0.3, 0.3, x.shape) * np.array([lengths[0] / nx, lengths[1] / ny]) * 0.5
    grains = Grains(dim)
    grains.add(x[:n], np.full(n, d / 2), density=rho_p)
    sim = Simulation(GrainSolver(grains, gravity=[0, -G]), fluid)
    ut1 = terminal_velocity(d, rho_p, rho_f, eta, dim)
    gamma = drag_coefficient(np.array([d]), np.array([ut1]), np.array([1.0]), rho_f, eta, dim)[0]
    tau = rho_p * grain_volume(d, dim) / gamma
    for _ in range(30):
        sim.step(tau / 2)
    cp = sim.coupling
    mid = np.flatnonzero(np.abs(grains.x[:, 1] - 0.5 * lengths[1]) < 0.2 * lengths[1])
    mid = mid[np.abs(grains.x[mid, 0] - 0.5 * lengths[0]) < 0.3 * lengths[0]]
    v = cp.sample(fluid.v.x.array.reshape(-1, dim))[mid]
    phi = cp._phi_k[mid]
    slip = -(grains.u[mid, 1] - v[:, 1] / phi)
    phi_mean = float(phi.mean())
    expected = terminal_velocity(d, rho_p, rho_f, eta, dim, phi=phi_mean)
    assert 0.9 < phi_mean < 0.97
    assert slip.mean() == pytest.approx(expected, rel=0.05)


DENSE_ROWS = 13  # rows of dense_bed


def dense_bed(fluid: bool, mass_source: str = "porosity"):
    """A 2D bed of 13 hexagonal rows of disks (r = 0.5 mm, 1 % gaps: porosity
    ~0.1) at the bottom of a closed 20 x 30 mm box, dry or in water."""
    r, width, height, spacing = 5e-4, 0.02, 0.03, 2.02 * 5e-4
    rows = DENSE_ROWS
    i, j = np.divmod(np.arange(19 * rows), 19)
    x = np.column_stack([1.01 * r + spacing * j + 0.5 * spacing * (i % 2), 1.01 * r + np.sqrt(3) / 2 * spacing * i])
    x = x[x[:, 0] < width - 1.01 * r]
    grains = Grains(2)
    grains.add(x, np.full(len(x), r), density=2500.0)
    walls = Boundaries(2)
    walls.add_box((0.0, 0.0), (width, height), friction=0.3)
    gs = GrainSolver(grains, walls, gravity=[0, -G], friction=0.3, tolerance=5e-7)
    fl = None
    if fluid:
        fl = fluid_box([width, height], 0.003, density=1000.0, viscosity=1e-3, gravity=[0, -G], mass_source=mass_source)
    return Simulation(gs, fl), rows * (spacing - 2 * r)


def test_dense_immersed_bed_consolidates_with_the_solid_flux():
    """A dense 2D bed in water (porosity ~0.1) must consolidate slowly towards
    the dry bed's height: no grain faster than the free fall over the bed's
    total gap, sqrt(2 g * 13 gaps) = 0.050 m/s (the fluid only resists), and
    the bed never below the dry bed but for what the overlaps allow (each
    contact may overlap by up to the solver's ``overlap_limit``, 5 zeta =
    2.5 um; row k rests on k of them, sqrt(3)/2 of each vertical: the mean
    height may fall by up to (rows - 1)/2 sqrt(3)/2 of the limit, 13 um).
    Measured with the solid flux: at most 0.018 m/s, mean height 5.753 ->
    5.633 mm in 0.2 s (dry: 5.641 mm in 0.1 s; the largest overlap 2.6 um
    immersed, 1.9 um dry). With the porosity source of Eq. 20 (one step late)
    the same bed jitters at 0.4-3.3 m/s and expands (mean height 7.7 mm): the
    reason 2D immersed scenes use the solid flux."""
    dry, _ = dense_bed(fluid=False)
    dry.run(0.1, 1e-3)
    h_dry = float(dry.grains.grains.x[:, 1].mean())
    sim, gaps = dense_bed(fluid=True, mass_source="solid_flux")
    g = sim.grains.grains
    h0 = float(g.x[:, 1].mean())
    speeds, heights = [], []
    sim.run(0.2, 1e-3, callback=lambda s, i: (speeds.append(np.linalg.norm(g.u, axis=1).max()),
                                              heights.append(g.x[:, 1].mean())))  # fmt: skip
    assert max(speeds) < np.sqrt(2 * G * gaps)
    overlaps = 0.5 * (DENSE_ROWS - 1) * 0.5 * np.sqrt(3) * sim.grains.overlap_limit
    assert h_dry - overlaps <= min(heights) and heights[-1] < h0  # slower than dry, but consolidating


def test_mpi_two_ranks_match_one(tmp_path):
    mpirun = Path(sys.executable).parent / "mpirun"
    script = ROOT / "tests" / "mpi" / "coupled_parallel.py"
    results = []
    for n in (1, 2):
        out = tmp_path / f"r{n}.json"
        proc = subprocess.run(
            [str(mpirun), "-n", str(n), sys.executable, str(script), str(out)],
            capture_output=True, text=True, timeout=600,
        )  # fmt: skip
        assert proc.returncode == 0, proc.stdout + proc.stderr
        results.append(json.loads(out.read_text()))
    a, b = (np.array(r["x"]) for r in results)
    scale = np.abs(np.array(results[0]["displacement"])).max()
    assert scale > 1e-4  # the grains did move
    assert np.abs(a - b).max() < 1e-6 * scale + 1e-12


def test_viscous_cloud_is_stable_at_a_millisecond():
    """Heavy grains (density ratio 2.5) in a very viscous fluid (10 Pa s) at
    dt = 1 ms: the cloud creeps down, a few times one grain's terminal velocity
    (Eq. 18-19: 1e-4 m/s). With the pressure of the last step in the Patankar
    prediction this case ran away (speed doubling every step, 15 m/s after 25
    steps); with the new pressure implicit: at most 5.0 and on average 2.3
    times the single-grain value (the cloud settles collectively)."""
    d, rho_p, rho_f, eta = 1e-3, 2500.0, 1000.0, 10.0
    lengths = [0.02, 0.03]
    fluid = fluid_box(lengths, 0.003, density=rho_f, viscosity=eta, gravity=[0, -G], solver="direct")
    i, j = np.divmod(np.arange(60), 10)
    x = np.column_stack([0.0015 * (1 + j) + 0.002, lengths[1] - 0.0015 * (1 + i)])
    grains = Grains(2)
    grains.add(x, np.full(len(x), d / 2), density=rho_p)
    sim = Simulation(GrainSolver(grains, gravity=[0, -G]), fluid)
    for _ in range(25):
        sim.step(1e-3)
    single = terminal_velocity(d, rho_p, rho_f, eta, 2)
    speed = np.linalg.norm(grains.u, axis=1)
    assert np.all(np.isfinite(speed))
    assert speed.max() < 10 * single
    assert -grains.u[:, 1].mean() > 0.5 * single  # and it does settle


def settling_on_graded_mesh(dim, re, h, kernel_length):
    """One grain (d = 1 mm, 2500 kg/m^3) settling from rest for 10 relaxation
    times (40 steps of tau/4) in a box graded around its path: cells h within
    the kernel's reach of it, up to 8 d away. Returns (velocity, Eq. 18-19's)."""
    d, rho_p, rho_f = 1e-3, 2500.0, 1000.0
    eta = viscosity_for(re, d, rho_p, rho_f, dim)
    ut = terminal_velocity(d, rho_p, rho_f, eta, dim)
    gamma = drag_coefficient(np.array([d]), np.array([ut]), np.array([1.0]), rho_f, eta, dim)[0]
    tau = rho_p * grain_volume(d, dim) / gamma
    width = (6 if dim == 2 else 4) * kernel_length
    travel = 10 * tau * ut
    lengths = [width, width + travel] + ([width] if dim == 3 else [])
    x0 = np.full(dim, 0.5 * width + 0.123 * h)
    x0[1] = lengths[1] - 0.5 * width
    reach, far = kernel_length + h, max(8 * d, h)

    def size(x, y, z):
        across = np.hypot(x - x0[0], z - x0[-1]) if dim == 3 else abs(x - x0[0])
        along = max(0.0, y - x0[1], x0[1] - travel - y)
        return min(far, h + 0.5 * max(np.hypot(across, along) - reach, 0.0))

    gv = np.zeros(dim)
    gv[1] = -G
    fluid = fluid_box(lengths, far, density=rho_f, viscosity=eta, gravity=gv, size=size)
    grains = Grains(dim)
    grains.add(x0[None], np.array([d / 2]), density=rho_p)
    sim = Simulation(GrainSolver(grains, gravity=gv), fluid, kernel="smooth", kernel_length=kernel_length)
    for _ in range(40):
        sim.step(tau / 4)
        assert sim.last.coupling.clamped == 0
    return -grains.u[0, 1], ut


# The smooth kernel at a fixed length: the same terminal velocity on a coarse
# and a fine mesh (the kernel spans 4 and 8 cells). The fluid the grain drags
# along to its own centre is what sets the kernel length for 1 %: it decays
# with the kernel's size, like ln in 2D (measured at Re 10, 2D: +16 % at a
# support radius of 2 d, +9 % at 4 d, +1.6 % at 16 d, +0.3 % at 32 d; 3D:
# +6 % at 2 d, +0.6 % at 8 d; benchmarks/coupling_mesh.py has the default's).
@pytest.mark.parametrize("dim,radius_over_d,cells_over_d", [(2, 32, 8), (2, 32, 4), (3, 8, 4), (3, 8, 2)])
def test_terminal_velocity_is_mesh_independent_with_the_smooth_kernel(dim, radius_over_d, cells_over_d):
    d = 1e-3
    u, ut = settling_on_graded_mesh(dim, 10.0, cells_over_d * d, radius_over_d * d)
    assert u == pytest.approx(ut, rel=0.01)


@pytest.mark.parametrize("kernel", ["cell", "exact", "smooth"])
def test_porosity_is_continuous_as_a_grain_crosses_faces(kernel):
    """A grain moved at constant velocity across cell faces (2D, structured
    1 mm cells; the grain 2 mm wide, 1.5 mm exact, 0.5 mm cell): the nodal
    porosity changes by O(dt) per step (halving the step halves the largest
    change: no jump), and with the smooth and exact kernels by O(dt^2) in its
    rate (differentiable in time: the second differences quarter; the cell
    kernel's rate jumps at the faces: they halve)."""
    fluid = fluid_box([0.012, 0.012], 0.001, density=1000.0, viscosity=1e-3, structured=True)
    d = {"cell": 5e-4, "exact": 1.5e-3, "smooth": 2e-3}[kernel]
    grains = Grains(2)
    grains.add([[0.0043, 0.00537]], [d / 2], density=2500.0)
    cp = Coupling(GrainSolver(grains), fluid, kernel=kernel)

    def history(n):  # the grain crosses 2 cells (x) and 0.7 cell (y) in n steps
        out = []
        for t in np.linspace(0.0, 1.0, n + 1):
            grains.x[0] = (0.0043 + 0.002 * t, 0.00537 + 0.0007 * t)
            cp.locate()
            out.append(cp.porosity()[0].copy())
        return np.array(out)

    coarse, fine = history(100), history(200)
    assert np.allclose(coarse, fine[::2], rtol=0, atol=1e-14)  # the same positions, the same porosity
    step = lambda h: np.abs(np.diff(h, axis=0)).max()  # noqa: E731
    assert step(coarse) > 0
    assert step(fine) < 0.6 * step(coarse)
    second = lambda h: np.abs(np.diff(h, 2, axis=0)).max()  # noqa: E731
    if kernel == "cell":
        assert second(fine) > 0.4 * second(coarse)
    else:
        assert second(fine) < 0.3 * second(coarse)


def test_kernel_identities_on_one_and_two_ranks(tmp_path):
    """Each kernel with grains 2 cells wide (tests/mpi/kernel_identities.py):
    the spread volume equals the grains' volume and the fluid receives minus
    the grains' drag, to round-off, on 1 and 2 ranks, the grains replicated or
    distributed (each rank spreading its own and its ghosts,
    gransuspension.distcoupling); the grains' forces do not depend on the
    partition, and on 2 ranks the distributed grains' are bit for bit the
    replicated ones' (each node's sum adds the same grains in the order of
    their ids; a weight's two ranks' parts add in either order alike). The cell
    kernel's porosity goes below 0 there (clamped); the smooth kernel's is never clamped."""
    mpirun = Path(sys.executable).parent / "mpirun"
    script = ROOT / "tests" / "mpi" / "kernel_identities.py"
    results = []
    for n, how in ((1, []), (2, []), (2, ["distributed"])):
        out = tmp_path / f"k{n}{''.join(how)}.json"
        proc = subprocess.run([str(mpirun), "-n", str(n), sys.executable, str(script), str(out), *how],
                              capture_output=True, text=True, timeout=600)  # fmt: skip
        assert proc.returncode == 0, proc.stdout + proc.stderr
        results.append(json.loads(out.read_text()))
    for kernel in ("cell", "exact", "smooth"):
        for res in results:
            r = res[kernel]
            on_grains, on_fluid = np.array(r["on_grains"]), np.array(r["on_fluid"])
            assert r["spread"] == pytest.approx(r["volume"], rel=1e-12)
            assert np.linalg.norm(on_grains) > 0
            assert np.allclose(on_fluid, -on_grains, rtol=0, atol=1e-12 * np.abs(on_grains).max())
        f1, f2, f2d = (np.array(res[kernel]["forces"]) for res in results)
        assert np.abs(f1 - f2).max() < 1e-9 * np.abs(f1).max()
        assert np.array_equal(f2d, f2), (kernel, np.abs(f2d - f2).max())
        # ghosts: the smooth and exact kernels reach the other rank's nodes; the cell kernel's cell is the owner's
        assert (results[2][kernel]["ghosts"] > 0) == (kernel != "cell")
    assert results[0]["cell"]["clamped"] > 0
    assert all(res["smooth"]["clamped"] == 0 for res in results)


def test_disk_triangle_overlap_is_exact():
    """The exact kernel's overlap: over the cells of a mesh, the disk's pieces
    add up to pi r^2 and their moments to the disk's centre (round-off); a disk
    inside one triangle is whole, a triangle inside the disk is whole."""
    from gransuspension.kernels import disk_triangle

    fluid = fluid_box([0.01, 0.01], 0.0013, density=1000.0, viscosity=1e-3)
    mesh = fluid.mesh
    cells = mesh.geometry.dofmaps[0]
    X = mesh.geometry.x[:, :2][cells]
    centre, r = np.array([0.0047, 0.0052]), 0.0021
    pieces = np.array([disk_triangle(centre[0], centre[1], r, tri) for tri in X])
    area = pieces[:, 0].sum()
    assert area == pytest.approx(np.pi * r**2, rel=1e-12)
    assert np.allclose((pieces[:, :1] * pieces[:, 1:]).sum(axis=0) / area, centre, rtol=0, atol=1e-15)
    tri = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    assert disk_triangle(0.25, 0.25, 0.1, tri)[0] == pytest.approx(np.pi * 0.01, rel=1e-14)
    assert disk_triangle(0.3, 0.3, 5.0, tri)[0] == pytest.approx(0.5, rel=1e-14)


def test_a_bed_flushed_by_fluid_has_the_pressure_gradient_of_the_drag_law():
    """Fluid through a random bed of fixed disks (solid fraction 0.42, cells of
    one diameter, the default coupling): in the steady plug flow Eq. 21 gives
    phi dp/dy = -n gamma(U, phi) U (Eq. 19, U = v/phi). The bed's core meets it
    within 3 % (measured +1.3 %; +3.8 % on cells of 2 d, +0.9 % on d/2: what the
    kernel and the own-part correction leave, which falls with the cells)."""
    from gransuspension.scenes import flushed_bed

    run = flushed_bed(1e-3, steps=20)
    assert run.clamped == 0
    assert abs(run.history[-1] - run.history[-5]) < 1e-5 * abs(run.history[-1])  # steady (the % checks below)
    assert abs(run.gradient / run.gradient_eq19 - 1.0) < 0.03, (run.gradient, run.gradient_eq19)
    # the bed's ends are smoothed over a kernel length, where the convex drag law gives less: the whole drop
    # falls below the balance of the mean porosity, never above it
    assert 0.8 * run.pressure_drop_eq19 < run.pressure_drop < run.pressure_drop_eq19


def test_per_grain_sums_are_float_without_entries():
    """A rank whose nodes no grain's kernel reaches has no entries: its per-grain
    sums are float64 zeros (np.bincount alone gives int64 there, which in a
    sum-allreduce beside float64 buffers made garbage: the 4-rank pile of
    tests/test_immersed_mpi.py), and the sum over the ranks is float64 whatever it is given."""
    from mpi4py import MPI

    from gransuspension.kernels import grain_sums, sum_over_ranks

    none = grain_sums(np.zeros(0, dtype=np.int64), np.zeros(0), 3)
    assert none.dtype == np.float64 and np.array_equal(none, np.zeros(3))
    some = grain_sums(np.array([2, 0, 2]), np.array([0.25, 1.0, 0.5]), 3)
    assert np.array_equal(some, [1.0, 0.0, 0.75])
    total = sum_over_ranks(MPI.COMM_SELF, np.arange(3))
    assert total.dtype == np.float64 and np.array_equal(total, [0.0, 1.0, 2.0])


def test_the_cell_size_behind_the_support_radius_is_averaged_over_cells():
    """NodalMesh.smoothed, the averaging of the local cell size h(x) that the
    smooth kernel's support radius max(3 d, 2 h) follows: a constant field is
    kept (to round-off), and on an unstructured mesh, where the cells'
    diameters span 1.6-2.3 mm here, each pass is a weighted mean, so the
    largest difference across a cell shrinks (measured: 11 % for the
    projection, 6.7 % after one pass, 4.4 % after two) and the field stays
    within the projection's range."""
    from gransuspension.nodal import CELL_SIZE_SMOOTHING, NodalMesh

    fluid = fluid_box([0.05, 0.03], 0.002, density=1000.0, viscosity=1e-3)
    nm = NodalMesh(fluid.Q, fluid.porosity.function_space)
    one = np.full(nm.nodal_volume.size, 0.7)
    assert np.allclose(nm.smoothed(one), 0.7, rtol=1e-13, atol=0)
    raw = nm.node_cell_size.copy()
    projected = nm.cells_to_nodes(fluid.mesh.h(2, np.arange(nm.n_cells, dtype=np.int32)))

    def jump(f):  # the largest relative difference across a cell's vertices
        v = f[nm.nodes]
        return float(((v.max(axis=1) - v.min(axis=1)) / v.mean(axis=1)).max())

    once = nm.smoothed(projected)
    assert jump(once) < jump(projected)
    assert CELL_SIZE_SMOOTHING >= 1 and jump(raw) <= jump(once) + 1e-12
    assert projected.min() - 1e-12 <= raw.min() and raw.max() <= projected.max() + 1e-12
