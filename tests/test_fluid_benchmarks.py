"""The fluid on published benchmarks (numbers the physics fixes).

- DFG 2D-1 (Schaefer & Turek 1996, Re = 20; reference values of John & Matthies
  2001, benchmarks/dfg_case.py): the steady state does not depend on the time
  step that reached it, and C_D, C_L, Delta p converge to the reference;
- the 3D manufactured solution at viscosity 0.05 Pa s, where the stabilisation
  residual's viscous term matters: velocity and pressure L2 rates;
- DFG 2D-2 (Re = 100, periodic shedding) on a coarse mesh: the Strouhal number
  with BDF2 (implicit Euler's numerical damping lowers it by 7-13 %);
- DFG 3D-1Z (Re = 20, steady) on a coarse mesh: C_D;
- DFG 2D-3 (time-dependent inflow; John 2004): the inflow, the coefficients'
  velocity scale, the peak refinement of the sampled maxima, and C_D,max on a
  coarse mesh;
- the porous block (benchmarks/porous_case.py, a fixed lattice of grains across
  a free-slip channel): the pressure gradient in the bed is Eq. 19's, and the
  force on the bed is the channel's pressure drop times its height.

The forces come from the nodal fields by the volume integral of
benchmarks/p1_forces.py (the post-processing benchmarks/accuracy.py uses for
both codes).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import fluid_mms  # tests/ is on the path of pytest's test modules
import gmsh
import numpy as np
import pytest
from gransuspension import meshes

ROOT = Path(__file__).resolve().parents[1]
DT_3D = 1.0  # s: the 3D steady case's step (its steady state does not depend on it)
sys.path.insert(0, str(ROOT / "benchmarks"))
import dfg_case  # noqa: E402
import dfg_ours  # noqa: E402
import porous_case  # noqa: E402
import porous_ours  # noqa: E402


@pytest.fixture(scope="module")
def dfg_meshes(tmp_path_factory):
    """The DFG 2D meshes of benchmarks/accuracy.py's ladder (1.2k, 4.5k, 18k vertices)
    and a 2.1k-vertex one (h = 0.03 m)."""
    d = tmp_path_factory.mktemp("dfg")
    out = {}
    for h in (0.04, 0.03, 0.02, 0.01):
        out[h] = d / f"dfg_2d_h{h:g}.msh"
        meshes.dfg_2d(h, path=out[h])
        gmsh.model.remove()
    return out


def _errors(run):
    ref = dfg_case.CASES["DFG 2D-1"]["reference"]
    return {k: abs(run["values"][k] - ref[k]) / ref[k] for k in ref}


def test_steady_state_does_not_depend_on_dt(dfg_meshes):
    """DFG 2D-1 reached with dt = 0.05 s (650 steps) and dt = 5 s: the same
    C_D, C_L and Delta p to 1e-6 (dynamic subscales; the Krylov test relative to
    the step's change, so that the reused LU reaches the steady state).
    Measured: 2e-13 (C_D), 7e-8 (C_L) on the 4.5k mesh; before, with tau
    depending on dt: C_D 0.17 % and C_L 2.7 % apart, and the reused LU stalled
    at a velocity change of 1e-5 per step."""
    runs = [dfg_ours.run("DFG 2D-1", str(dfg_meshes[0.04]), dt, 1000 * dt, "lu") for dt in (0.05, 5.0)]
    for r in runs:
        assert r["last_change"] < dfg_ours.STEADY_TOL, r
    for k in ("C_D", "C_L", "Delta p"):
        a, b = runs[0]["values"][k], runs[1]["values"][k]
        assert abs(a - b) <= 1e-6 * abs(b), (k, a, b)


def test_dfg_2d1_forces_converge_to_the_reference(dfg_meshes):
    """C_D, C_L and Delta p on the 4.5k and 18k meshes: each converges at an
    observed order >= 1 (h = vertices^-1/2), and on the 18k mesh C_D is within
    0.1 %, C_L within 2 % and Delta p within 1 % of the reference. Measured
    (tau from the element metric): 4.5k +0.11 %, +5.6 %, -1.4 %; 18k +0.021 %,
    +0.79 %, -0.42 % (orders 2.5, 2.9, 1.8; with the cell diameter for tau
    Delta p was -0.56 %); MigFlow on the same 18k mesh: +0.08 %, -3.2 %,
    -0.91 % (benchmarks/results/accuracy.json)."""
    runs = [dfg_ours.run("DFG 2D-1", str(dfg_meshes[h]), 1.0, 200.0, "lu") for h in (0.02, 0.01)]
    coarse, fine = (_errors(r) for r in runs)
    ratio_h = (runs[1]["vertices"] / runs[0]["vertices"]) ** 0.5
    orders = {k: math.log(coarse[k] / fine[k]) / math.log(ratio_h) for k in coarse}
    print("DFG 2D-1 relative errors", coarse, fine, "orders", orders)
    for k, o in orders.items():
        assert o >= 1.0, (k, orders)
    assert fine["C_D"] < 1e-3 and fine["C_L"] < 2e-2 and fine["Delta p"] < 1e-2, fine


def test_mms_3d_viscous_rates():
    """3D manufactured solution at eta = 0.05 Pa s (2 nu dt / h^2 ~ 1 on the
    finest mesh): velocity L2 rate >= 1.9 and pressure >= 1.5 with the
    residual's viscous term (recovered nodal stress). Measured with BDF2:
    velocity 2.14, 2.04 and pressure 1.98, 1.94 (with tau from the cell
    diameter 2.05, 2.05 and 1.88, 2.02); with implicit Euler (cell diameter) 1.98, 1.91
    and 1.64, 1.64, and without the viscous term 1.54, 1.15 and 0.64, 0.86."""
    res = [fluid_mms.run_mms(3, h, eta=0.05) for h in fluid_mms.MESH_SIZES[3]]
    rv = fluid_mms.rates(res, "velocity_l2_error")
    rp = fluid_mms.rates(res, "pressure_l2_error")
    print(f"MMS 3D eta=0.05 velocity rates {rv}, pressure rates {rp}")
    assert min(rv) >= 1.9, rv
    assert min(rp) >= 1.5, rp


def test_dfg_2d2_strouhal_on_a_coarse_mesh(dfg_meshes):
    """DFG 2D-2 (Re = 100) on the 2.1k-vertex mesh, dt = 10 ms, 6 s from rest
    with BDF2 (the first step implicit Euler): the vortices shed at a Strouhal
    number within 3 % of Schaefer & Turek's range [0.295, 0.305], and C_D,max
    (last two periods) within 3 % of [3.22, 3.24]. Measured: St 0.291, C_D,max
    3.177 (C_L,max 0.83: the coarse mesh; with tau from the cell diameter
    3.194 and 0.84); with implicit Euler on the same run
    St is 0.26 (its numerical viscosity U^2 dt / 2 = 5e-3 m^2/s is 5 nu); on the
    4.5k mesh at dt = 10 / 5 ms BDF2 gives St 0.296 / 0.299, Euler 0.262 / 0.279
    (benchmarks/results/accuracy.json)."""
    r = dfg_ours.run("DFG 2D-2", str(dfg_meshes[0.03]), 0.01, 6.0, "lu", time_scheme="bdf2")
    v = r["values"]
    print("DFG 2D-2", v, f"{r['cpu_seconds']:.1f} CPU s")
    ranges = dfg_case.CASES["DFG 2D-2"]["ranges"]
    for k in ("St", "C_D,max"):
        lo, hi = ranges[k]
        assert v[k] is not None and 0.97 * lo <= v[k] <= 1.03 * hi, (k, v)


def test_dfg_3d1z_drag_on_a_coarse_mesh(tmp_path):
    """DFG 3D-1Z (Re = 20, steady) on a 5.6k-vertex mesh, the cross-section graded
    from 8 mm at the cylinder and 40 mm at the inlet and extruded in 8 layers
    (meshes.dfg_3d_extruded), run to the steady state: C_D within 2 % of
    Schaefer & Turek's range [6.05, 6.25]. Measured: C_D 6.353, Delta p 0.1678
    (range [0.165, 0.175]); with tau from the longest edge (before the element
    metric) Delta p was 7-28 % low on such meshes (forms/vans.py)."""
    path = tmp_path / "dfg_3d.msh"
    meshes.dfg_3d_extruded(0.008, 0.1, 8, path=path, growth=0.2, h_inlet=0.04)
    gmsh.model.remove()
    r = dfg_ours.run("DFG 3D-1Z", str(path), DT_3D, 60 * DT_3D, "lu")
    v = r["values"]
    print("DFG 3D-1Z", v, f"{r['cpu_seconds']:.1f} CPU s, {r['steps']} steps")
    assert r["last_change"] < dfg_ours.STEADY_TOL, r
    lo, hi = dfg_case.CASES["DFG 3D-1Z"]["ranges"]["C_D"]
    assert 0.98 * lo <= v["C_D"] <= 1.02 * hi, v


def test_dfg_2d3_inflow_and_scale():
    """DFG 2D-3's inflow U(0, y, t) = 4 U_m sin(pi t / 8) y (H - y) / H^2 with
    U_m = 1.5 m/s: the centre-line value 1.5 sin(pi t / 8) m/s, zero at t = 0 and
    8 s, and its mean over the inlet at t = 4 s equal to the velocity the
    coefficients use, 1 m/s (John 2004: "the maximal mean inflow velocity")."""
    u = dfg_case.inflow("DFG 2D-3")
    H = dfg_case.H
    centre = np.array([[0.0], [H / 2], [0.0]])
    for t in (0.0, 1.0, 4.0, 6.5, 8.0):
        assert u(centre, t)[0] == pytest.approx(1.5 * math.sin(math.pi * t / 8), abs=1e-14), t
    y = (np.arange(100000) + 0.5) * H / 100000  # midpoint rule on [0, H]
    mean = u(np.vstack([np.zeros_like(y), y, np.zeros_like(y)]), 4.0).mean()
    assert mean == pytest.approx(dfg_case.mean_velocity("DFG 2D-3"), rel=1e-9)
    assert dfg_case.mean_velocity("DFG 2D-3") == 1.0
    # the steady cases' inflow does not depend on time
    assert u(centre, 4.0)[0] == pytest.approx(dfg_case.inflow("DFG 2D-2")(centre, 123.0)[0])


def test_peak_refines_a_sampled_maximum():
    """:func:`dfg_case.peak` is exact on a parabola sampled off its vertex
    (the C_D and C_L maxima between samples dt apart), and on a sine of period
    0.33 s (DFG 2D-3's lift near its maximum) sampled at 10 ms it is within
    1e-4 relative of the maximum (John's uncertainty on C_L,max), where the
    samples' largest value is 2.0e-3 (0.4 %) below it. Measured: 1.4e-5 below."""
    t = np.arange(0.0, 1.0, 0.01)
    f = 2.0 - 3.0 * (t - 0.4237) ** 2
    assert dfg_case.peak(t, f) == pytest.approx(2.0, abs=1e-12)
    g = 0.478 * np.sin(2 * np.pi * (t - 0.0123) / 0.33)
    assert 0.478 - g.max() > 1e-3
    assert dfg_case.peak(t, g) == pytest.approx(0.478, abs=1e-4 * 0.478)


def test_dfg_2d3_drag_peak_on_a_coarse_mesh(dfg_meshes):
    """DFG 2D-3 (U_m(t) = 1.5 sin(pi t / 8) m/s, 8 s from rest, BDF2) on the
    4.5k-vertex mesh at dt = 10 ms: C_D,max within 1 % of John's 2.950921575,
    and Delta p(8 s) negative as his -0.1116 Pa (the decelerating flow reverses
    the pressure difference across the cylinder). Measured: C_D,max 2.9453
    (-0.19 %; +5.4 % on the 1.2k mesh), Delta p(8 s) -0.1003 (-10 %), C_L,max
    0.382 (-20 %: the shedding after t = 5 s needs the finer meshes); MigFlow on
    the same mesh and dt: +1.8 %, -12 %, -23 % (benchmarks/results/accuracy.json)."""
    r = dfg_ours.run("DFG 2D-3", str(dfg_meshes[0.02]), 0.01, 8.0, "lu", time_scheme="bdf2")
    v = r["values"]
    print("DFG 2D-3", v, f"{r['cpu_seconds']:.1f} CPU s")
    ref = dfg_case.CASES["DFG 2D-3"]["reference"]
    assert abs(v["C_D,max"] - ref["C_D,max"]) <= 0.01 * ref["C_D,max"], v
    assert v["Delta p(8 s)"] is not None and v["Delta p(8 s)"] < 0.0, v


@pytest.mark.parametrize("own_part", [False, None])
def test_porous_block_eq19_and_momentum(tmp_path, own_part):
    """Darcy-Brinkman flow through a fixed bed, cells of 3.3 grain diameters
    (10 mm), steady (step change < 1e-10): the bed's force F_bed equals H times
    the pressure drop across the channel (the walls take no shear, the
    exchange of momentum is exact; measured to 6e-8), and without the grain's
    own part the pressure gradient inside the bed is the model's
    -n gamma U / phi^2 within 1 % (measured +0.29 % here, -0.15 % on 2.5 mm
    cells, the smooth kernel's porosity uniform at either size). With the own
    part (the default) the gradient is 2.3 % low here and 11 % low on 2.5 mm
    cells: it takes away S(0) = 0.29 of each grain's own part, the hard-disk
    value at solid fraction 0.28, where a lattice's S(0) is 0 (recorded in
    benchmarks/results/accuracy.json, not asserted)."""
    mesh, grains = tmp_path / "block.msh", tmp_path / "grains.npy"
    porous_case.mesh(0.01, mesh)
    gmsh.model.remove()
    x = porous_case.positions("Porous block", grains)
    run = porous_ours.block("Porous block", str(mesh), str(grains), 1.0, 400.0, own_part)
    assert run["last_change"] < 1e-10
    v = run["values"]
    assert v["F_bed"] == pytest.approx(porous_case.H * v["Delta p"], rel=1e-6)
    if own_part is False:
        assert v["dp/dx"] == pytest.approx(porous_case.reference("Porous block", x)["dp/dx"], rel=0.01)
