# # Drag on a cylinder in a granular flow down a channel (dry or immersed)
#
# The paper's channel (Sect. 3, Fig. 2 right): glass beads (r = 3 mm +- 5 %,
# 2500 kg/m^3) rest on a bed of fixed grains in a vertical channel with an
# octagonal cylinder (D = 38.1 mm) across it. After a rest, the bed moves down
# at V and drags the column past the cylinder; grains leaving the bed are
# reloaded at the top. The force of the grains on the cylinder (Eq. 24) is
# recorded every step. Immersed, the channel is filled with a fluid carried
# through it by the grains; the fluid's own force on the cylinder is recorded
# apart.
#
# What the run writes to `output/channel_drag/` (or `output`):
#
# - `drag.csv`: t [s], the drag vector and norm (2D: N per metre of depth),
#   its 0.5 s past-only moving average, the fluid's force (immersed), the
#   grain count;
# - `stress_static.csv`, `stress_flowing.csv`: the stress tensor of Eq. 25 on
#   the grid (spacing sqrt(2) d) at the end of the rest and of the run, with
#   principal stresses;
# - `summary.json`: mean drag and std over the flowing window, the Janssen fit
#   (y0, K, effective wall friction), P, F*, Fr, Re, I_m;
# - `drag_time.png/.pdf` (Fig. 3), `janssen.png/.pdf` (Fig. 5),
#   `stress_field.png/.pdf` (Fig. 7).
#
# Run it with `make demo` or `python demos/channel_drag.py` (2D dry, about a
# minute here); `--immersed` adds the 2D channel in water (about two minutes),
# `--immersed-3d` a 3D one (about 10 minutes); `--help` lists the sizes
# (`--t-flow`, `--fill-height`...). Scale up with the scene's arguments:
# `dim=3`, `t_rest=5`, `t_flow=35` (the paper's run), `tolerance=1e-6`.

import sys
from pathlib import Path

import numpy as np

from gransuspension import plots
from gransuspension.scenes import channel_scene


def main(dim=2, immersed=False, output="output/channel_drag", t_rest=1.5, t_flow=2.5, transient=0.5,
         fluid_density=1000.0, fluid_viscosity=1e-3, plot=True, verbose=True, **scene):  # fmt: skip
    """Build and run the channel; returns (scene, run). ``scene`` holds other
    :func:`gransuspension.scenes.channel_scene` arguments (small sizes for the
    tests: ``width``, ``fill_height``, ``cylinder_height``...)."""
    out = Path(output)
    out.mkdir(parents=True, exist_ok=True)

    # ## The scene
    # Every parameter has the paper's value by default (mu_p = 0.15, mu_w =
    # 0.3, V = 64 mm/s, dt = 1e-3 s); the rest and flow are shortened here.
    fluid = dict(fluid_density=fluid_density, fluid_viscosity=fluid_viscosity) if immersed else {}
    sc = channel_scene(dim, t_rest=t_rest, t_flow=t_flow, transient=transient,
                       progress_every=500 if verbose else 0, **fluid, **scene)  # fmt: skip
    if verbose:
        kind = f"immersed (rho_f {fluid_density} kg/m^3, eta {fluid_viscosity} Pa s)" if immersed else "dry"
        print(f"{dim}D channel, {kind}: {sc.grains.n} grains ({sc.n_bed} in the bed), "
              f"cylinder at y = {sc.geometry['y_c']:.3f} m")  # fmt: skip

    # ## The run
    # Drag every step; the stress field at the end of the rest (static) and
    # at the end (flowing).
    run = sc.run()
    s = run.summary
    unit = "N/m" if dim == 2 else "N"

    # ## Tables
    run.write_tables(out)  # drag.csv, stress_static/flowing.csv, summary.json
    if verbose:
        print(f"drag {s['drag_mean']:.4g} +- {s['drag_std']:.3g} {unit} over {sc.window[0]:g}-{sc.window[1]:g} s "
              f"(static {s['drag_static']:.4g}); Janssen y0 {s['y0']:.3g} m, K {s['K']:.3g}, "
              f"mu_w_eff {s['mu_w_eff']:.3g}; P {s['P']:.4g} Pa, F* {s['Fstar']:.3g}, Fr {s['Fr']:.3g}")  # fmt: skip
        if immersed:
            print(f"fluid's own force on the cylinder {s['fluid_force_mean']:.3g} {unit} "
                  f"({s['fluid_ratio']:.2g} of the drag); fluid velocity {s['V_fluid']:.3g} m/s")  # fmt: skip

    # ## Figures
    if plot:
        g = sc.geometry
        plots.plot_drag_time(run.t, run.drag, out / "drag_time", window=sc.window, unit=unit)
        st = run.static
        if st is not None:
            fits = None
            if st.fit is not None:
                fits = {f"Janssen fit, y0 = {st.fit.y0:.3g} m": dict(H=st.H, y0=st.fit.y0, sigma0=st.fit.sigma0,
                                                                     Q0=st.fit.Q0)}  # fmt: skip
            ok = np.isfinite(st.sigma_yy)
            plots.plot_janssen({"channel": (st.y[ok], st.sigma_yy[ok])}, out / "janssen", fits=fits,
                               cylinder=(g["y_c"] - g["D"] / 2, g["y_c"] + g["D"] / 2))  # fmt: skip
            pts, sig = st.plane()
            keep = np.all(np.isfinite(sig.reshape(len(sig), -1)), axis=1)
            plots.plot_stress_field(pts[keep], sig[keep], out / "stress_field", cylinder=(g["x_c"], g["y_c"], g["D"]),
                                    walls=(0.0, g["width"]))  # fmt: skip
        if verbose:
            print(f"wrote {out}/drag.csv, stress_*.csv, summary.json and the figures")
    return sc, run


if __name__ == "__main__":
    from gransuspension.cli import add_options, demo_parser, main_kwargs

    parser = demo_parser("Drag on a cylinder in a channel flow (the paper's Sect. 3-4): 2D dry, then the "
                         "immersed runs asked for, each in its folder under --output.",
                         "output/channel_drag")  # fmt: skip
    parser.add_argument("--immersed", action="store_true", help="also run the 2D channel in water (~2 min here)")
    parser.add_argument("--immersed-3d", action="store_true", help="also run a 3D channel in water (~10 min here)")
    # sizes: each run has its own defaults (main's; the 3D run's below), an option given replaces them in every run
    add_options(parser, main, {"t_rest": (float, "rest before the bed moves [s]"), "t_flow": (float, "flow time [s]"),
                               "transient": (float, "start of the flowing window after t_rest [s]"),
                               "width": (float, "channel width [m]"), "fill_height": (float, "fill height [m]"),
                               "cylinder_height": (float, "cylinder centre above the bed [m]"),
                               "cell_size": (float, "fluid cell size [m]"),
                               "tolerance": (float, "contact tolerance zeta [m]"),
                               "seed": (int, "random seed of the packing")})  # fmt: skip
    given = main_kwargs(parser.parse_args())
    base = Path(given.pop("output"))
    immersed, immersed_3d = given.pop("immersed"), given.pop("immersed_3d")
    main(output=base / "dry", **given)  # what `make demo` runs: 2D dry, about a minute
    if immersed:
        # the same channel in water: free-slip walls and cylinder, the fluid sees 0.7 of
        # each disk (a disk packing as porous as a sphere packing), 12.5 mm cells
        main(immersed=True, output=base / "immersed", **given)
    if immersed_3d:
        # 8 grain diameters deep with 4 fluid cells across
        main(dim=3, immersed=True, output=base / "immersed_3d", **{
            **dict(depth=0.05, fill_height=0.25, cylinder_height=0.08, cell_size=0.0125, t_rest=2.0, t_flow=1.0,
                   transient=0.3), **given})  # fmt: skip
    sys.exit(0)
