# # Drag on a cylinder in a hopper discharge (dry)
#
# The paper's hopper (Sect. 3, Fig. 2 left): glass beads fill a vertical box
# on a funnel around an octagonal cylinder (D = 38.1 mm). After a rest, the
# gate under the aperture slides away; the grains discharge past the cylinder,
# rows are reloaded at the top while the level is below a limit, and the
# force on the cylinder (Eq. 24) is recorded every step. The flow velocity is
# set by the aperture and measured (mean grain speed at the cylinder's height).
#
# Writes to `output/hopper_drag/`: `drag.csv` (t, drag, moving average, grain
# count), `stress_static.csv` (Eq. 25 at the end of the rest),
# `summary.json`, `drag_time.png/.pdf` (Fig. 3) and `stress_field.png/.pdf`
# (Fig. 7, the hopper's panel a).
#
# Run it with `python demos/hopper_drag.py`.

from pathlib import Path

import numpy as np

from gransuspension import plots
from gransuspension.scenes import hopper_scene


def main(dim=2, output="output/hopper_drag", t_rest=1.5, t_flow=2.5, transient=0.5, plot=True, verbose=True,
         **scene):  # fmt: skip
    """Build and run the hopper; returns (scene, run)."""
    out = Path(output)
    out.mkdir(parents=True, exist_ok=True)

    # ## The scene (paper's grains and frictions; aperture 30 mm, funnel at 60 degrees)
    sc = hopper_scene(dim, t_rest=t_rest, t_flow=t_flow, transient=transient,
                      progress_every=500 if verbose else 0, **scene)  # fmt: skip
    if verbose:
        print(f"{dim}D hopper: {sc.grains.n} grains, cylinder at y = {sc.geometry['y_c']:.3f} m, "
              f"reload below y = {sc.reload_level:.3f} m")  # fmt: skip

    # ## The run
    run = sc.run()
    s = run.summary
    unit = "N/m" if dim == 2 else "N"
    run.write_tables(out)  # drag.csv, stress_static/flowing.csv, summary.json
    if verbose:
        print(f"drag {s['drag_mean']:.4g} +- {s['drag_std']:.3g} {unit} at a measured V = {s['V_measured']:.3g} m/s "
              f"(Fr {s['Fr']:.3g}); static {s['drag_static']:.4g} {unit}; removed {sc.removed}, "
              f"reloaded {sc.reloaded} grains")  # fmt: skip

    # ## Figures
    if plot:
        g = sc.geometry
        plots.plot_drag_time(run.t, run.drag, out / "drag_time", window=sc.window, unit=unit)
        if run.static is not None:
            pts, sig = run.static.plane()
            keep = np.all(np.isfinite(sig.reshape(len(sig), -1)), axis=1)
            plots.plot_stress_field(pts[keep], sig[keep], out / "stress_field", cylinder=(g["x_c"], g["y_c"], g["D"]),
                                    walls=(0.0, g["width"]))  # fmt: skip
    return sc, run


if __name__ == "__main__":
    from gransuspension.cli import add_options, demo_parser, main_kwargs

    parser = demo_parser("Drag on a cylinder in a hopper discharge (dry, the paper's Sect. 3).", "output/hopper_drag")
    add_options(parser, main, {"dim": "2 or 3", "t_rest": "rest before the gate opens [s]",
                               "t_flow": "discharge time [s]", "transient": "start of the flowing window [s]",
                               "width": (float, "hopper width [m]"), "fill_height": (float, "fill height [m]"),
                               "cylinder_height": (float, "cylinder centre above the funnel [m]"),
                               "tolerance": (float, "contact tolerance zeta [m]"),
                               "seed": (int, "random seed of the packing")})  # fmt: skip
    main(**main_kwargs(parser.parse_args()))
