"""Manufactured solution of the VANS step with porosity varying in space and time.

Fields on the unit square/cube (SI units, rho = 1 kg/m^3, eta and dt given):

- porosity ``phi = phi0(x) + t phi1(x)`` (linear in t, so the backward difference
  of Eq. 20 is exact), 0.55 <= phi <= 0.95 on t in [0, 0.4];
- velocity ``v = v_s + (1 + t) v_t`` with ``v_s = grad(chi)``, ``lap(chi) = -phi1`` and
  ``div v_t = 0``: Eq. 20 holds exactly, with no source;
- pressure ``p = P cos(pi x) cos(pi y) (1 + t)`` (zero mean).

The momentum source is the discrete-time residual of Eq. 21 at the exact fields
(phi at t_n, v at t_n and t_{n+1}, and for BDF2 at t_{n-1}: the advecting velocity
extrapolated from t_n and t_{n-1}, exactly v at t_{n+1} since v is linear in t, as
is every backward difference; with BDF2 the convection linearised about it as the
solver does), so the only error left is the spatial one.
Used by tests/test_fluid.py and benchmarks/fluid.py.

Measured here (unstructured gmsh meshes, h = 1/16, 1/32, 1/64 in 2D and 1/4, 1/8,
1/16 in 3D): the L2 rates are close to 2 (velocity) and >= 1.6 (pressure) when the
discretisation error dominates (2D: eta = 0.05, dt = 0.1; 3D: eta = 0.005, dt = 0.1).
In 3D at eta = 0.05 (2 nu dt / h^2 ~ 1), where the residual's viscous term matters,
velocity 1.98/1.91 and pressure 1.64/1.64 (BDF2: 2.05/2.05 and 1.88/2.02) with
the recovered viscous stress (forms/vans.py), 1.54/1.15 and 0.64/0.86 without it.
"""

from __future__ import annotations

import sys
import time

import numpy as np

import gransuspension.fluid as fluid
from gransuspension.forms import vans
import ufl
from mpi4py import MPI

import dolfinx

RHO, P0, STEPS = 1.0, 1.0, 3
PARAMETERS = {2: dict(eta=0.05, dt=0.1), 3: dict(eta=0.005, dt=0.1)}
SIDES = {2: ("left", "right", "bottom", "top"), 3: ("left", "right", "bottom", "top", "front", "back")}


MESH_SIZES = {2: [1 / 16, 1 / 32, 1 / 64], 3: [1 / 4, 1 / 8, 1 / 16]}


class Exact:
    """Exact fields written once for numpy (x: (3, N) array) and UFL (x: SpatialCoordinate)."""

    def __init__(self, dim: int, m):
        self.dim, self.m = dim, m

    def _prod_cos(self, x):
        out = 1.0
        for i in range(self.dim):
            out = out * self.m.cos(np.pi * x[i])
        return out

    def phi(self, x, t):
        s = 1.0
        for i in range(self.dim):
            s = s * self.m.sin(np.pi * x[i])
        return 0.75 + 0.1 * s + t * self.phi1(x)

    def phi1(self, x):
        return 0.1 * self._prod_cos(x)

    def velocity(self, x, t):
        m, d = self.m, self.dim
        # v_s = grad(chi), chi = phi1 / (d pi^2)
        grad_chi = []
        for i in range(d):
            g = -0.1 * np.pi * m.sin(np.pi * x[i]) / (d * np.pi**2)
            for j in range(d):
                if j != i:
                    g = g * m.cos(np.pi * x[j])
            grad_chi.append(g)
        if d == 2:
            vt = [m.sin(np.pi * x[1]), 0.5 * m.sin(np.pi * x[0])]
        else:
            vt = [
                m.sin(np.pi * x[1]) * m.cos(np.pi * x[2]),
                0.5 * m.sin(np.pi * x[2]) * m.cos(np.pi * x[0]),
                0.5 * m.sin(np.pi * x[0]) * m.cos(np.pi * x[1]),
            ]
        return [grad_chi[i] + (1.0 + t) * vt[i] for i in range(d)]

    def pressure(self, x, t):
        return P0 * self.m.cos(np.pi * x[0]) * self.m.cos(np.pi * x[1]) * (1.0 + t)


def _body_force(ex: Exact, eta: float, extrapolation, newton: bool):
    """The discrete-time residual of Eq. 21 at the exact fields (UFL) [N/m^3],
    the advecting velocity v* extrapolated by the Constant ``extrapolation``
    (the step's e of gransuspension.forms.vans.bdf2_coefficients); ``newton``:
    the convection linearised about v* by Newton's method (BDF2's), else Picard's."""

    def force(x, t, dt):
        t0 = t - dt
        phi = ex.phi(x, t0)
        v1, v0 = ufl.as_vector(ex.velocity(x, t)), ufl.as_vector(ex.velocity(x, t0))
        adv = (1.0 + extrapolation) * v0 - extrapolation * ufl.as_vector(ex.velocity(x, t0 - dt))
        p1 = ex.pressure(x, t)
        visc = ufl.div(2 * eta * phi * ufl.sym(ufl.grad(v1 / phi)))
        convection = ufl.div(ufl.outer(v1, adv / phi))
        if newton:
            convection = convection + ufl.div(ufl.outer(adv, v1 / phi)) - ufl.div(ufl.outer(adv, adv / phi))
        return RHO * (v1 - v0) / dt + RHO * convection - visc + phi * ufl.grad(p1)

    return force


def run_mms(
    dim: int, h: float, comm=MPI.COMM_WORLD, solver: str = "direct", eta=None, dt=None, time_scheme: str = "bdf2"
):
    """Run STEPS steps of ``dt`` [s] on the unit square/cube meshed with size ``h``,
    viscosity ``eta`` [Pa s] (defaults: PARAMETERS[dim]), with the fluid's
    ``time_scheme``.

    Returns ``dict(h, vertices, seconds (median per step), velocity_l2_error,
    pressure_l2_error, velocity_l2_norm, pressure_l2_norm (of the exact fields at
    the end), mass_residual (max over steps, relative to the inflow scale))``.
    """
    import gmsh

    from gransuspension import meshes

    if comm.rank == 0:
        meshes.box(h, dim, (1.0, 1.0, 1.0))
    md = fluid.read_mesh(gmsh, comm, gdim=dim)
    if comm.rank == 0:
        gmsh.model.remove()
    eta = PARAMETERS[dim]["eta"] if eta is None else eta
    dt = PARAMETERS[dim]["dt"] if dt is None else dt
    exn, exu = Exact(dim, np), Exact(dim, ufl)
    vel = lambda x, t: np.array(exn.velocity(x, t))  # noqa: E731
    bcs = {name: fluid.VelocityInlet(vel) for name in SIDES[dim]}
    extrapolation = dolfinx.fem.Constant(md.mesh, 0.0)
    s = fluid.FluidSolver(
        md, density=RHO, viscosity=eta, boundaries=bcs, varying_porosity=True,
        body_force=_body_force(exu, eta, extrapolation, time_scheme == "bdf2"), field_degree=1, solver=solver, mean_pressure=0.0,
        time_scheme=time_scheme,
    )  # fmt: skip
    s.w.interpolate(lambda x: np.vstack(exn.velocity(x, 0.0) + [exn.pressure(x, 0.0)]))
    seconds, mass = [], 0.0
    for n in range(STEPS):
        t = n * dt
        s.porosity_old.interpolate(lambda x, t=t: exn.phi(x, t - dt))
        s.porosity.interpolate(lambda x, t=t: exn.phi(x, t))
        if time_scheme == "bdf2":  # the first step implicit Euler, then constant-step BDF2
            extrapolation.value = vans.bdf2_coefficients(dt, None if n == 0 else dt)[3]
        info = s.step(dt)
        seconds.append(info.assemble_seconds + info.solve_seconds)
        src, flux = s.mass_balance()
        mass = max(mass, abs(src + flux))
    x = ufl.SpatialCoordinate(s.mesh)
    dx = ufl.dx(metadata={"quadrature_degree": 4})
    ve = ufl.as_vector(exu.velocity(x, s.t))
    pe = exu.pressure(x, s.t)

    def l2(expr):
        return np.sqrt(comm.allreduce(dolfinx.fem.assemble_scalar(dolfinx.fem.form(expr * dx)), op=MPI.SUM))

    ev = l2(ufl.dot(s.v - ve, s.v - ve))
    ep = l2((s.p - pe) ** 2)
    nv, np_ = l2(ufl.dot(ve, ve)), l2(pe**2)
    out = dict(
        h=h,
        vertices=s.mesh.geometry.index_map().size_global,
        seconds=float(np.median(seconds)),
        velocity_l2_error=float(ev),
        pressure_l2_error=float(ep),
        velocity_l2_norm=float(nv),
        pressure_l2_norm=float(np_),
        mass_residual=float(mass),
    )
    s.destroy()
    return out


def rates(results, key):
    """Observed convergence rates log(e_i/e_{i+1}) / log(h_i/h_{i+1})."""
    return [float(np.log(a[key] / b[key]) / np.log(a["h"] / b["h"])) for a, b in zip(results, results[1:])]


if __name__ == "__main__":  # quick look: python tests/fluid_mms.py 2
    d = int(sys.argv[1]) if len(sys.argv) > 1 else 2
    hs = MESH_SIZES[d]
    res = []
    for h in hs:
        tic = time.perf_counter()
        res.append(run_mms(d, h))
        print(res[-1], f"{time.perf_counter() - tic:.1f} s", flush=True)
    print("velocity rates", rates(res, "velocity_l2_error"))
    print("pressure rates", rates(res, "pressure_l2_error"))
