"""The paper's drag scenes (gransuspension.scenes): the static Janssen column,
the channel's drag and reloading, the immersed channel's fluid force, the
parameter checks, and the channel and hopper demos at tiny sizes."""

import json
import runpy
from pathlib import Path

import numpy as np
import pytest

from gransuspension import analysis
from gransuspension.scenes import channel_scene, hopper_scene

DEMOS = Path(__file__).resolve().parent.parent / "demos"
SMALL = dict(width=0.06, fill_height=0.2, cylinder_height=0.06, tolerance=1e-5)


def test_static_column_stress_saturates_with_depth_janssen():
    """A 2D column (no cylinder) 4 cm wide, ~0.4 m of grains on the fixed bed,
    after 1 s of rest: the width-averaged sigma_yy (Eq. 25) grows much less
    than the hydrostatic phi rho g depth, its growth slows with depth (the
    walls carry the weight), the Janssen fit's y0 is shorter than the column
    and K = sigma_xx / sigma_yy in the deep part lies in a sensible band.

    Measured here (seed 0): H - floor = 0.41 m; sigma_yy 0.40, 1.33, 1.28,
    1.45 kPa in the four quarters of the depth against 0.99, 2.9, 4.9,
    6.8 kPa hydrostatic; the walls carry 51 % of the weight; y0 = 0.133 m
    (Eq. 26 fit, Q0 = 0), K = 0.83 (Eq. 28 with mu_p = 0.3: 0.55), effective
    wall friction 0.15 (mu_w = 0.5: walls far from Coulomb failure, as the
    paper finds)."""
    sc = channel_scene(width=0.04, fill_height=0.4, cylinder=False, t_rest=1.0, t_flow=0.0, mu_p=0.3, mu_w=0.5,
                       tolerance=1e-5, seed=0)  # fmt: skip
    run = sc.run()
    st = run.static
    assert st is not None and st.fit is not None
    rho, g = 2500.0, 9.81
    assert 0.75 < st.phi_p < 0.9  # 2D random disk packing
    y, s = st.y, st.sigma_yy
    depth = st.H - y
    col = st.H - sc.geometry["y_floor"]
    rows = np.isfinite(s) & (y > sc.geometry["y_floor"] + 4 * sc.params["radius"])
    hydro = st.phi_p * rho * g * depth
    deep = rows & (depth > 0.5 * col)
    mid = rows & (depth > 0.25 * col) & (depth <= 0.5 * col)
    low = rows & (depth > 0.5 * col) & (depth <= 0.8 * col)
    # far below hydrostatic in the lower half
    assert s[deep].mean() < 0.5 * hydro[deep].mean()
    # saturation: from the middle to the lower band the stress grows by less
    # than half of what a fluid's would
    assert s[low].mean() - s[mid].mean() < 0.5 * st.phi_p * rho * g * (depth[low].mean() - depth[mid].mean())
    # the walls carry a good part of the weight
    weight = sc.grains.m[~sc.grains.fixed].sum() * g
    wall_load = sum(sc.boundaries.force(n)[1] for n in sc.boundaries.names)
    assert -wall_load > 0.3 * weight
    # Janssen fit and K
    assert 0 < st.fit.y0 < col
    assert 0.4 < st.K < 1.2
    assert 0 < st.mu_w_eff < 0.5
    assert run.summary["K"] == pytest.approx(st.K)


def test_channel_drag_is_positive_and_reloading_keeps_the_grain_count(tmp_path):
    sc = channel_scene(**SMALL, t_rest=0.4, t_flow=0.6, transient=0.1, seed=1)
    n0, row = sc.grains.n, sc.n_row
    run = sc.run()
    s = run.summary
    assert run.drag.shape == (len(run.t), 2) and len(run.t) == 1000
    # grains push the cylinder down: the drag of Eq. 24 points down, |F| > 0
    assert s["drag_mean"] > 0 and s["drag_y_mean"] > 0
    assert s["drag_y_mean"] > 0.5 * s["drag_mean"]
    assert s["drag_static"] > 0
    # the bed moved down at V and took grains out; reloading put them back
    assert sc.removed > row and sc.reloaded > 0
    assert n0 - 2 * row <= run.n_grains.min() and run.n_grains.max() <= n0 + row
    # the flow past the cylinder: grains beside it move down
    assert 0.3 * sc.params["V"] < s["V_measured"] < 5 * sc.params["V"]
    # dimensionless numbers: low Froude, F* of order 1
    assert s["Fr"] == pytest.approx(0.064 / np.sqrt(9.81 * 0.0381))
    assert 0.1 < s["Fstar"] < 10
    assert sc.fluid is None  # a dry scene builds no fluid
    # the flow's velocity field (Fig. 11) as written: grains beside the cylinder move down at about V
    flow = np.genfromtxt(run.write_flow(tmp_path / "flow.csv"), delimiter=",", names=True)
    assert flow.size == len(run.grid.points) == int(flow["nx"][0] * flow["ny"][0])
    np.testing.assert_allclose(flow["shear_rate"], run.shear_rate, rtol=1e-5, equal_nan=True)  # 6 digits written
    beside = np.isfinite(flow["uy"]) & (np.abs(flow["y"] - sc.geometry["y_c"]) < 0.5 * sc.geometry["D"])
    assert 0.3 * sc.params["V"] < -np.median(flow["uy"][beside]) < 5 * sc.params["V"]


def test_immersed_3d_channel_records_the_fluid_force_apart():
    # a thin channel (fast): with no-slip walls the scene warns that so few cells across pin the fluid
    with pytest.warns(UserWarning, match="fluid cells"):
        sc = channel_scene(dim=3, width=0.1, depth=0.02, fill_height=0.12, cylinder_height=0.05, t_rest=0.1,
                           t_flow=0.05, tolerance=1e-5, fluid_density=1000.0, fluid_viscosity=1e-3,
                           fluid_walls="no_slip")  # fmt: skip
    assert sc.fluid is not None and not sc.params["reload"]
    run = sc.run()
    assert run.fluid_force.shape == run.drag.shape == (150, 3)
    assert np.all(np.isfinite(run.fluid_force))
    s = run.summary
    area = 0.5 * 8 * (0.0381 / 2) ** 2 * np.sin(2 * np.pi / 8)
    assert s["buoyancy"] == pytest.approx(1000.0 * 9.81 * area * 0.02)
    assert np.isfinite(s["fluid_force_mean"]) and np.isfinite(s["V_fluid"])
    assert np.isfinite(s["Re"]) and s["Re"] == pytest.approx(1000 * 0.064 * 0.0381 / 1e-3)


def test_immersed_2d_channel_fluid_force_is_negligible():
    """Sect. 4.2: the fluid's own force on the cylinder is negligible against
    the grains' drag (the paper: 3 to 4 orders below). A 2D channel with 0.4 m
    of grains in water, 2 s of rest, 2 s of flow, the scene's defaults (free-
    slip walls and cylinder, the fluid seeing 0.7 of each disk, 12.5 mm
    cells), two packings. Measured: a drag of 144 and 150 N/m, the fluid's
    own force -0.6 and +0.2 N/m, its fluctuations 6-7 N/m (the pressure noise
    of grains crossing cells). Bound: 1 % of the drag, on each packing.

    The fluid moves with the mixture: the injected flux is V times the
    inlet, so the fluid's mean interstitial velocity in the column is the
    grains', V, but for the column's dilation and stick-slip over the window.
    One run's mean is one realisation of a chaotic flow: seeds 0, 1 and 2 gave
    60.7, 63.6 and 64.5 mm/s, and seed 0 65.5 mm/s before the own part's mode
    sums were reordered (a change of 1e-15 in its velocity: another
    realisation), for V = 64 mm/s, a spread of 3.3 % (sample standard
    deviation). Bound: the mean of the two packings within 5 % of V, over
    twice that spread of the mean. The paper's no-slip walls with the disks'
    own volume give 14 % on the full channel (docs/results.md)."""
    speeds = []
    for seed in (0, 1):
        sc = channel_scene(2, fill_height=0.4, cylinder_height=0.12, t_rest=2.0, t_flow=2.0, transient=0.5,
                           tolerance=1e-5, seed=seed, fluid_density=1000.0, fluid_viscosity=1e-3)  # fmt: skip
        s = sc.run().summary
        print(f"seed {seed}: drag {s['drag_mean']:.4g} N/m, fluid's own force {s['fluid_force_mean']:.3g} +- "
              f"{s['fluid_force_std']:.3g} N/m, fluid velocity {s['V_fluid']:.4g} m/s")  # fmt: skip
        assert s["drag_mean"] > 50.0
        assert abs(s["fluid_force_mean"]) < 0.01 * s["drag_mean"]
        speeds.append(s["V_fluid"])
    assert np.mean(speeds) == pytest.approx(sc.params["V"], rel=0.05)


def test_rest_viscosity_holds_for_the_rest_and_the_study_viscosity_from_the_flow():
    """``rest_viscosity`` is the fluid's viscosity before the flow only: the
    drag law and the fluid see it during the rest, the study's viscosity from
    the first flowing step on, and a scene state taken in the flow puts the
    study's viscosity back (the restart goes on in its phase)."""
    kw = dict(fill_height=0.15, cylinder_height=0.07, t_rest=0.01, t_flow=0.01, transient=0.0, tolerance=1e-5,
              fluid_density=2000.0, fluid_viscosity=1.0, rest_viscosity=1e-3)  # fmt: skip
    sc = channel_scene(2, **kw)
    seen = []
    sc.run(callback=lambda s, info: seen.append((s.flowing, float(s.fluid.viscosity.value))))
    assert {eta for flowing, eta in seen if not flowing} == {1e-3}
    assert {eta for flowing, eta in seen if flowing} == {1.0}
    # 20 steps: the 10th ends the rest and starts the flow (after it is solved), so 9 are seen resting
    assert len(seen) == 20 and sum(f for f, _ in seen) == 11
    state = sc.state_dict()
    fresh = channel_scene(2, **kw)
    assert float(fresh.fluid.viscosity.value) == 1e-3
    fresh.load_state_dict(state)
    assert float(fresh.fluid.viscosity.value) == 1.0


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(dim=4), "dim=4"),
        (dict(V=-0.1), "V=-0.1"),
        (dict(radius=0.0), "radius=0.0"),
        (dict(mu_p=-0.2), "mu_p=-0.2"),
        (dict(width=0.04), "diameter=0.0381"),
        (dict(fluid_density=1000.0), "fluid_viscosity"),
        (dict(fluid_density=3000.0, fluid_viscosity=1e-3, dim=3), "fluid_density=3000.0"),
        (dict(cylinder_height=0.7), "cylinder_height=0.7"),
        (dict(seed=-1), "seed=-1"),
        (dict(reload=True, fluid_density=1000.0, fluid_viscosity=1e-3, dim=3), "reload=True"),
        (dict(colour="red"), "colour"),
        (dict(fluid_walls="sticky"), "fluid_walls='sticky'"),
        (dict(fluid_volume_factor=1.2), "fluid_volume_factor=1.2"),
        (dict(rest_viscosity=1e-3), "rest_viscosity=0.001: allowed None in a dry channel"),
        (dict(fluid_density=1000.0, fluid_viscosity=0.1, rest_viscosity=0.0), "rest_viscosity=0.0"),
    ],
)
def test_bad_channel_parameters_are_named(kwargs, name):
    with pytest.raises(ValueError, match=name.replace(".", r"\.")):
        channel_scene(**kwargs)


@pytest.mark.parametrize(
    "kwargs, name",
    [(dict(aperture=0.001), "aperture=0.001"), (dict(funnel_angle=95), "funnel_angle=95"),
     (dict(t_rest=-1.0), "t_rest=-1.0"), (dict(gate_speed=0), "gate_speed=0")],
)  # fmt: skip
def test_bad_hopper_parameters_are_named(kwargs, name):
    with pytest.raises(ValueError, match=name.replace(".", r"\.")):
        hopper_scene(**kwargs)


def test_hopper_discharges_past_the_cylinder_with_reloading():
    sc = hopper_scene(width=0.08, fill_height=0.25, cylinder_height=0.08, t_rest=0.3, t_flow=0.4,
                      transient=0.1, tolerance=1e-5)  # fmt: skip
    run = sc.run()
    s = run.summary
    assert sc.removed > 0 and sc.reloaded > 0
    assert s["drag_mean"] > 0 and s["V_measured"] > 0
    assert np.isfinite(s["Fr"])


def test_channel_drag_demo_writes_its_tables_and_figures(tmp_path):
    demo = runpy.run_path(str(DEMOS / "channel_drag.py"))
    sc, run = demo["main"](output=tmp_path, t_rest=0.3, t_flow=0.3, transient=0.1, verbose=False, **SMALL)
    for name in ("drag.csv", "stress_static.csv", "stress_flowing.csv", "summary.json", "drag_time.png",
                 "drag_time.pdf", "janssen.png", "stress_field.png"):  # fmt: skip
        assert (tmp_path / name).stat().st_size > 0, name
    table = np.genfromtxt(tmp_path / "drag.csv", delimiter=",", names=True)
    assert len(table) == 600
    assert np.allclose(table["F_norm_avg"], analysis.moving_average(run.t, np.linalg.norm(run.drag, axis=1)))
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["drag_mean"] == pytest.approx(run.summary["drag_mean"])


def test_hopper_drag_demo_writes_its_outputs(tmp_path):
    demo = runpy.run_path(str(DEMOS / "hopper_drag.py"))
    demo["main"](output=tmp_path, width=0.08, fill_height=0.2, cylinder_height=0.07, t_rest=0.2, t_flow=0.2,
                 transient=0.05, tolerance=1e-5, verbose=False)  # fmt: skip
    for name in ("drag.csv", "stress_static.csv", "summary.json", "drag_time.png", "stress_field.png"):
        assert (tmp_path / name).stat().st_size > 0, name
