"""The fluid (VANS) solver: numbers the physics fixes.

- manufactured solution, porosity varying in space and time: L2 rates in 2D and 3D;
- Poiseuille (phi = 1) and Brinkman (constant phi, drag) channels vs analytic profiles;
- free-slip walls: the Taylor-Green cell's decay rate, plug flow in an inclined channel;
- global mass balance every step, direct and iterative solvers;
- 1 vs 2 MPI ranks;
- bad input.
"""

from __future__ import annotations

import json
import runpy
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import fluid_mms  # tests/ is on the path of pytest's test modules
import gmsh
import gransuspension.fluid as fluid
import numpy as np
import pytest
from gransuspension import meshes
from mpi4py import MPI

ROOT = Path(__file__).resolve().parents[1]
#: the MPI script's functions (a script, not a module: loaded by path)
fluid_parallel = SimpleNamespace(**runpy.run_path(str(ROOT / "tests" / "mpi" / "fluid_parallel.py")))

# ------------------------------------------------------------------ helpers


def channel(h, length=0.4, width=0.1):
    """Rectangle channel [0, length] x [0, width] from gmsh (left/right/bottom/top)."""
    meshes.box(h, 2, (length, width))
    md = fluid.read_mesh(gmsh, MPI.COMM_WORLD, gdim=2)
    gmsh.model.remove()
    return md


def channel_solver(md, profile, **kw):
    bcs = {"left": fluid.VelocityInlet(profile), "right": fluid.Outlet(), "bottom": fluid.Wall(), "top": fluid.Wall()}
    return fluid.FluidSolver(md, boundaries=bcs, **kw)


def fit_gradient(x, y):
    """Slope of the least-squares line through (x, y)."""
    return np.polyfit(x, y, 1)[0]


# --------------------------------------------------------- manufactured


@pytest.mark.parametrize("dim", [2, 3])
def test_mms_convergence_rates(dim):
    """L2 rates over three refinements: velocity ~2, pressure >= 1.5.

    Measured (this machine): 2D velocity 1.77, 1.92 and pressure 1.59, 1.66;
    3D velocity 2.00, 1.81 and pressure 2.46, 1.85 (see tests/fluid_mms.py for the
    parameters and for the viscous-dominated regime where rates drop).
    """
    res = [fluid_mms.run_mms(dim, h) for h in fluid_mms.MESH_SIZES[dim]]
    rv = fluid_mms.rates(res, "velocity_l2_error")
    rp = fluid_mms.rates(res, "pressure_l2_error")
    print(f"MMS {dim}D velocity rates {rv}, pressure rates {rp}")
    assert rv[-1] > 1.75, rv
    assert min(rp) >= 1.5, rp
    # errors decrease monotonically and are small on the finest mesh
    assert res[-1]["velocity_l2_error"] < res[0]["velocity_l2_error"] / 9


# ----------------------------------------------------- analytic channels

H, L = 0.1, 0.4


def steady(solver, steps=6, dt=1e3):
    """Large implicit steps: the fixed point is the steady state."""
    for _ in range(steps):
        solver.step(dt)
    return solver


def test_poiseuille():
    """Plane Poiseuille flow, phi = 1, with gravity: parabolic profile and
    dp_dyn/dx = -8 eta U / H^2. P1 errors are O(h^2): measured 3.2 %, 0.84 %,
    0.20 % for h = H/10, H/20, H/40; h = H/20 here, tolerance 1.2 %."""
    umax, eta, rho = 0.01, 1.0, 1000.0
    prof = lambda x, t: np.vstack([4 * umax * x[1] * (H - x[1]) / H**2, 0 * x[0]])  # noqa: E731
    s = steady(channel_solver(channel(H / 20), prof, density=rho, viscosity=eta, gravity=(0.0, -9.81)))
    x = s.V.tabulate_dof_coordinates()
    v = s.v.x.array.reshape(-1, 2)
    mid = (x[:, 0] > L / 4) & (x[:, 0] < L / 2)  # away from inlet and outlet
    exact = 4 * umax * x[mid, 1] * (H - x[mid, 1]) / H**2
    assert np.abs(v[mid, 0] - exact).max() / umax < 0.012
    assert np.abs(v[mid, 1]).max() / umax < 0.012
    dpdx = fit_gradient(x[mid, 0], s.pressure_dynamic[mid])
    assert dpdx == pytest.approx(-8 * eta * umax / H**2, rel=0.012)
    # the total pressure carries the hydrostatic part exactly
    assert np.allclose(s.p.x.array - s.pressure_dynamic, rho * -9.81 * x[:, 1])


def brinkman_errors(n):
    """Porous channel with h = H/n, constant phi = 0.6, drag G = 100 eta / H^2:
    (max relative velocity error, relative dp/dx error) in the middle third."""
    vc, eta, rho, phi = 0.01, 1.0, 1000.0, 0.6
    G = 100 * eta / H**2
    k = np.sqrt(G / eta)
    prof1 = lambda y: vc * (1 - np.cosh(k * (y - H / 2)) / np.cosh(k * H / 2))  # noqa: E731
    prof = lambda x, t: np.vstack([prof1(x[1]), 0 * x[0]])  # noqa: E731
    s = channel_solver(channel(H / n), prof, density=rho, viscosity=eta, interaction=True)
    s.porosity.x.array[:] = phi
    s.drag_coefficient.x.array[:] = G
    steady(s)
    x = s.V.tabulate_dof_coordinates()
    v = s.v.x.array.reshape(-1, 2)
    mid = (x[:, 0] > L / 4) & (x[:, 0] < L / 2)
    ev = np.abs(v[mid, 0] - prof1(x[mid, 1])).max() / vc
    dpdx = fit_gradient(x[mid, 0], s.pressure_dynamic[mid])
    return ev, abs(dpdx / (-G * vc / phi) - 1)


def test_brinkman():
    """eta v'' - G v = phi dp/dx: v = v_c (1 - cosh(k (y - H/2)) / cosh(k H / 2)),
    k = sqrt(G / eta), dp/dx = -G v_c / phi. The boundary layers (1/k = H/10) are
    resolved by few cells, so the O(h^2) error is checked on two meshes: measured
    1.94 % -> 0.46 % (velocity) and 1.93 % -> 0.48 % (dp/dx) for h = H/20 -> H/40."""
    coarse, fine = brinkman_errors(20), brinkman_errors(40)
    for c, f in zip(coarse, fine):
        assert np.log2(c / f) > 1.8  # second order
        assert f < 0.006


def taylor_green_decay(h, boundary, dt=0.05, t_end=1.0, angle=None):
    """Taylor-Green cell in the unit box, v = (sin(pi x) cos(pi y),
    -cos(pi x) sin(pi y)) A(t), nu = 0.01 m^2/s: the kinetic energy's decay rate
    [1/s] fitted over t_end with the given wall condition. ``angle`` [degrees]:
    the box (and the cell) rotated about the origin, its walls normal to no axis."""
    if angle is None:
        meshes.box(h, 2, (1.0, 1.0), structured=True)
        md = fluid.read_mesh(gmsh, MPI.COMM_WORLD, gdim=2)
        gmsh.model.remove()
        R = np.eye(2)
    else:
        md, R = inclined_box(angle, h, 1.0, 1.0)
    bcs = {name: boundary for name in ("left", "right", "bottom", "top")}
    s = fluid.FluidSolver(md, density=1.0, viscosity=0.01, boundaries=bcs, solver="direct")

    def initial(x):
        xi, eta = R.T @ x[:2]  # the box's own coordinates
        local = np.vstack([np.sin(np.pi * xi) * np.cos(np.pi * eta), -np.cos(np.pi * xi) * np.sin(np.pi * eta)])
        return np.vstack([R @ local, 0 * x[0]])

    s.w.interpolate(initial)
    energy = lambda: float(np.sum(s.w.x.array.reshape(-1, 3)[:, :2] ** 2))  # noqa: E731  (nodal: a fixed weighting)
    t, e = [0.0], [energy()]
    for _ in range(int(round(t_end / dt))):
        s.step(dt)
        t.append(s.t)
        e.append(energy())
    return -fit_gradient(np.array(t), np.log(e))


def inclined_box(angle_deg, h, length, width):
    """The box [0, length] x [0, width] rotated by ``angle_deg`` about the origin,
    groups "left", "right", "bottom", "top" as the box's own; (mesh data,
    rotation matrix)."""
    c, s = np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))
    R = np.array([[c, -s], [s, c]])
    corners = [R @ p for p in ((0, 0), (length, 0), (length, width), (0, width))]
    meshes._gmsh.start("inclined")
    occ = gmsh.model.occ
    pts = [occ.addPoint(x, y, 0) for x, y in corners]
    lines = [occ.addLine(pts[k], pts[(k + 1) % 4]) for k in range(4)]
    surface = occ.addPlaneSurface([occ.addCurveLoop(lines)])
    occ.synchronize()
    gmsh.model.addPhysicalGroup(2, [surface], name="fluid")
    for name, line in zip(("bottom", "right", "top", "left"), lines):
        gmsh.model.addPhysicalGroup(1, [line], name=name)
    gmsh.option.setNumber("Mesh.MeshSizeMax", h)
    gmsh.model.mesh.generate(2)
    md = fluid.read_mesh(gmsh, MPI.COMM_WORLD, gdim=2)
    gmsh.model.remove()
    return md, R


def test_slip_walls_taylor_green():
    """Slip(): the Taylor-Green cell has no flow through the box's walls and no
    shear stress on them, so with free slip it is an exact solution that decays
    as exp(-2 pi^2 nu t) (energy: rate 4 pi^2 nu = 0.3948 1/s). Implicit Euler
    at dt = 0.05 s alone gives 0.3928 (-0.5 %); measured with P1 on h = 1/10,
    1/20, 1/40: 0.4198, 0.3986, 0.3941, second order towards it, so h = 1/20
    is within 1 % (+0.96 %); tolerance 2 %. No-slip walls add boundary layers
    that damp it 3.4 times faster (measured 1.33): the condition is what the
    test sees."""
    exact = 4 * np.pi**2 * 0.01
    slip = taylor_green_decay(1 / 20, fluid.Slip())
    print(f"Taylor-Green energy decay rate: slip {slip:.4f}, exact {exact:.4f}")
    assert slip == pytest.approx(exact, rel=0.02)
    assert taylor_green_decay(1 / 20, fluid.Wall()) > 1.2 * exact


def test_slip_on_inclined_walls():
    """Slip() on walls normal to no axis (the weak, penalty condition):

    - the Taylor-Green cell in the unit box rotated by 30 degrees decays at
      4 pi^2 nu as above: measured 0.3953 (+0.13 %; the axis-aligned box with
      its strong condition: 0.3986 on its structured mesh); tolerance 2 %;
    - a channel inclined at 30 degrees fed with a uniform velocity U along it
      keeps that plug flow (measured: to 1e-13 U, no flux through the walls);
      with Wall() the profile develops towards Poiseuille's (centre 36 % above U).
    """
    inclined = taylor_green_decay(1 / 20, fluid.Slip(), angle=30.0)
    print(f"Taylor-Green energy decay rate, inclined slip walls: {inclined:.4f}")
    assert inclined == pytest.approx(4 * np.pi**2 * 0.01, rel=0.02)
    U = 0.01
    for wall, plug in ((fluid.Slip(), True), (fluid.Wall(), False)):
        md, R = inclined_box(30.0, H / 10, L, H)
        e = R[:, 0]
        inlet = lambda x, t, e=e: np.tile((U * e)[:, None], (1, x.shape[1]))  # noqa: E731
        bcs = {"left": fluid.VelocityInlet(inlet), "right": fluid.Outlet(), "bottom": wall, "top": wall}
        s = steady(fluid.FluidSolver(md, density=1000.0, viscosity=1.0, boundaries=bcs, solver="direct"))
        deviation = np.abs(s.v.x.array.reshape(-1, 2) - U * e).max()
        assert (deviation < 1e-6 * U) if plug else (deviation > 0.1 * U)


# ------------------------------------------------------------ mass balance


@pytest.mark.parametrize("solver,tol", [("direct", 1e-12), ("iterative", 1e-8)])
def test_mass_balance(solver, tol):
    """int (phi^n - phi^{n-1})/dt + oint v.n = 0 each step (a growing porosity blob
    in a channel with a cylinder and gravity), relative to the inflow: round-off
    with MUMPS (measured 3e-14), the Krylov tolerance (rtol 1e-10: measured 5e-11)."""
    res = fluid_parallel.run(MPI.COMM_WORLD, solver=solver)
    for st in res["steps"]:
        assert abs(st["source"]) > 0.1 * st["inflow"]  # the porosity term matters
        assert abs(st["source"] + st["flux"]) / st["inflow"] < tol


# --------------------------------------------------------------------- MPI


@pytest.mark.parametrize("closed", [False, True])
def test_mpi_two_ranks_match_one(tmp_path, closed):
    """mpirun -n 2 gives the 1-rank solution to solver tolerance (rtol 1e-10),
    open and closed (the pressure pinned on one rank: the iterative solver's
    Schur approximation zeroed the pin's row on that rank only, a collective
    call, and 2 ranks hung at the first step)."""
    one = fluid_parallel.run(MPI.COMM_WORLD, solver="iterative", closed=closed)
    out = tmp_path / "two.json"
    mpirun = Path(sys.executable).parent / "mpirun"
    script = ROOT / "tests" / "mpi" / "fluid_parallel.py"
    proc = subprocess.run(
        [str(mpirun), "-n", "2", sys.executable, str(script), str(out), "iterative"] + (["closed"] if closed else []),
        capture_output=True, text=True, timeout=300, cwd=ROOT,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    two = json.loads(out.read_text())
    assert two["ranks"] == 2 and two["vertices"] == one["vertices"]
    v1, v2 = np.array(one["velocity"]), np.array(two["velocity"])
    p1, p2 = np.array(one["pressure"]), np.array(two["pressure"])
    assert not np.isnan(v2).any()
    dv = np.abs(v1 - v2).max() / np.abs(v1).max()
    dp = np.abs(p1 - p2).max() / np.abs(p1).max()
    print(f"1 vs 2 ranks: velocity {dv:.2e}, pressure {dp:.2e}")
    assert dv < 1e-8 and dp < 1e-8  # measured 1.1e-10, 1.8e-10 (open)
    for st in two["steps"] if not closed else []:
        assert abs(st["source"] + st["flux"]) / st["inflow"] < 1e-8


# --------------------------------------------------------------- bad input


@pytest.fixture(scope="module")
def small():
    return channel(H / 5)


def make(md, **kw):
    args = dict(density=1000.0, viscosity=1e-3, boundaries={"left": fluid.Wall(), "right": fluid.Outlet(),
                "bottom": fluid.Wall(), "top": fluid.Wall()})  # fmt: skip
    args.update(kw)
    return fluid.FluidSolver(md, **args)


@pytest.mark.parametrize(
    "kw,match",
    [
        (dict(density=0.0), "density"),
        (dict(density=-1.0), "density"),
        (dict(viscosity=0.0), "viscosity"),
        (dict(viscosity=float("nan")), "viscosity"),
        (
            dict(boundaries={"inlet": fluid.Wall()}),
            r"boundaries key='inlet': allowed a physical name of the mesh's facet groups, \['bottom', 'left', 'right', "
            r"'top'\]; unknown physical name",
        ),
        (
            dict(boundaries={"left": fluid.Wall()}),
            r"boundaries=\['left'\]: allowed conditions on every exterior facet; \d+ exterior facets have none",
        ),
        (dict(boundaries="walls"), r"boundaries='walls': allowed a non-empty dict \{physical name: Wall\(\)"),
        (
            dict(boundaries={"left": "wall", "right": fluid.Outlet(), "bottom": fluid.Wall(), "top": fluid.Wall()}),
            r"boundaries\['left'\]='wall': allowed Wall\(\), Slip\(\), VelocityInlet\(\.\.\.\) or Outlet\(\.\.\.\); "
            r"got a str",
        ),
        (
            dict(
                boundaries={
                    "left": fluid.VelocityInlet((0.1, 0.0, 0.0)),
                    "right": fluid.Outlet(),
                    "bottom": fluid.Wall(),
                    "top": fluid.Wall(),
                }
            ),
            r"boundaries\['left'\]\.velocity=\(0\.1, 0\.0, 0\.0\): allowed real numbers of shape \(2,\) \[m/s\]",
        ),
        (dict(gravity=(0.0, 0.0, -9.81)), "gravity"),
    ],
)
def test_bad_construction(small, kw, match):
    with pytest.raises(ValueError, match=match):
        make(small, **kw)


@pytest.mark.parametrize("value", [0.0, -0.1, 1.2])
def test_bad_porosity(small, value):
    s = make(small, varying_porosity=True)
    s.porosity.x.array[3] = value
    with pytest.raises(ValueError, match=r"porosity: values in .*allowed \(0, 1\]"):
        s.step(1e-3)
    assert s.t == 0.0  # nothing was done


def test_bad_drag(small):
    s = make(small, interaction=True)
    s.drag_coefficient.x.array[0] = -1.0
    with pytest.raises(ValueError, match="drag_coefficient"):
        s.step(1e-3)


@pytest.mark.parametrize("dt", [0.0, -1e-3, float("inf")])
def test_bad_dt(small, dt):
    with pytest.raises(ValueError, match="dt"):
        make(small).step(dt)


def test_solver_failure_is_reported(small):
    """A Krylov solve that cannot converge stops the step with a clear error."""
    s = make(small, solver="iterative", petsc_options={"ksp_max_it": 1},
             boundaries={"left": fluid.VelocityInlet((0.01, 0.0)), "right": fluid.Outlet(),
                         "bottom": fluid.Wall(), "top": fluid.Wall()})  # fmt: skip
    with pytest.raises(RuntimeError, match="fluid linear solve failed .* DIVERGED_MAX_IT after 1 iterations"):
        s.step(1e-3)


def test_missing_file():
    with pytest.raises(ValueError, match="does not exist"):
        fluid.read_mesh("/nonexistent/mesh.msh")


# ------------------------------------------------------------------ output


def test_output_vtx(small, tmp_path):
    s = make(small, boundaries={"left": fluid.VelocityInlet((0.01, 0.0)), "right": fluid.Outlet(),
             "bottom": fluid.Wall(), "top": fluid.Wall()})  # fmt: skip
    out = s.output(tmp_path / "run")
    s.step(1e-2)
    out.write(s.t)
    out.close()
    assert (tmp_path / "run" / "fluid.bp").is_dir() and (tmp_path / "run" / "porosity.bp").is_dir()
    # closed-domain check: a wall-only box has the requested mean pressure
    closed = make(small, boundaries={n: fluid.Wall() for n in ("left", "right", "bottom", "top")},
                  gravity=(0.0, -9.81), mean_pressure=101325.0)  # fmt: skip
    closed.step(1e-2)
    mean = closed.comm.allreduce(__import__("dolfinx").fem.assemble_scalar(closed._mean_form), op=MPI.SUM)
    assert mean / closed._volume == pytest.approx(101325.0, rel=1e-12)
    # at rest in a closed box: hydrostatic pressure, no flow
    assert np.abs(closed.v.x.array).max() < 1e-10


# ------------------------------------------------------------ public state


def test_public_state_steps_inlet_speed_options(small):
    """What other modules read of a solver: its step count, the inlets' top
    speed, and its PETSc options cleared after the first solve."""
    from petsc4py import PETSc

    ramp = lambda x, t: np.vstack([0.02 * t * np.ones(x.shape[1]), 0 * x[0]])  # noqa: E731
    s = make(small, boundaries={"left": fluid.VelocityInlet(ramp), "right": fluid.Outlet(),
             "bottom": fluid.Wall(), "top": fluid.Wall()})  # fmt: skip
    assert s.steps == 0 and s.max_inlet_speed(0.5) == pytest.approx(0.01)
    keys = [k for k in PETSc.Options().getAll() if k.startswith(s.linear.prefix)]
    assert keys and all(PETSc.Options().hasName(k) for k in keys)
    s.step(1e-2)
    s.step(1e-2)
    assert s.steps == 2
    assert not any(PETSc.Options().hasName(k) for k in keys)  # read by the first solve, then removed
    assert make(small).max_inlet_speed(1.0) == 0.0  # no inlet
    s.clear_options()  # again: nothing left, no error
    s.destroy()


def test_linear_solvers_by_name(small):
    """The strategies are objects chosen by name ("auto": the reused LU on a
    small mesh, one process); each solves the same step to its tolerance."""
    sols = {}
    for name, cls in fluid.LINEAR_SOLVERS.items():
        s = make(small, solver=name, boundaries={"left": fluid.VelocityInlet((0.01, 0.0)), "right": fluid.Outlet(),
                 "bottom": fluid.Wall(), "top": fluid.Wall()})  # fmt: skip
        assert isinstance(s.linear, cls) and s.solver_kind == name
        s.step(1e-2)
        sols[name] = s.w.x.array.copy()
        s.destroy()
    for name in ("lu", "iterative"):  # rtol 1e-7 against the direct solve
        assert np.abs(sols[name] - sols["direct"]).max() < 1e-5 * np.abs(sols["direct"]).max()
    assert make(small).solver_kind == "lu"
    with pytest.raises(ValueError, match="solver='nope': allowed 'auto', 'lu', 'direct' or 'iterative'"):
        make(small, solver="nope")


def test_a_with_block_frees_the_petsc_objects():
    """``with FluidSolver(...)``: a step inside conserves the mass flux (what
    enters leaves, to the solver's tolerance), and the PETSc objects are freed
    on leaving (handles 0; a second destroy is harmless)."""
    umax = 0.01
    prof = lambda x, t: np.vstack([4 * umax * x[1] * (H - x[1]) / H**2, 0 * x[0]])  # noqa: E731
    with channel_solver(channel(H / 8), prof, density=1000.0, viscosity=1.0) as s:
        s.step(1.0)
        assert abs(sum(s.mass_balance())) < 1e-8 * umax * H
        b = s.b
    assert b.handle == 0
    s.destroy()
