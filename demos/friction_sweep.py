# # Drag against the friction coefficients: a sweep (Sect. 4.1, Fig. 8-9)
#
# The dry channel is run for every pair (mu_p, mu_w) of a grid and several
# packing seeds, as parallel processes (gransuspension.sweeps): one result
# file per case, so a stopped sweep restarted with the same arguments only
# runs what is missing. The table `results.csv` holds every case's parameters
# and measurements (drag mean and std, Janssen fit, P, F*...). From it: the
# drag against mu_w and over the (mu_w, mu_p) plane (Fig. 8), F* against mu_w
# per mu_p with the fits of Eq. 31 (Fig. 9) and Eq. 32.
#
# Run it with `python demos/friction_sweep.py` (9 cases of 2.5 s of flow:
# about ten minutes on 2 cores). The paper's sweep: `mu_p` and `mu_w` from 0
# to 0.6 by 0.05, 3D, 40 s runs.

import json
from pathlib import Path

import numpy as np

from gransuspension import analysis, plots
from gransuspension.sweeps import run_sweep


def main(mu_p=(0.1, 0.3, 0.5), mu_w=(0.1, 0.3, 0.5), seeds=(0,), processes=2, output="output/friction_sweep",
         t_rest=1.5, t_flow=2.5, transient=0.5, plot=True, verbose=True, **scene):  # fmt: skip
    """Run (or complete) the sweep and plot it; returns the table's rows.
    ``scene``: other :func:`gransuspension.scenes.channel_scene` arguments,
    the same for every case."""
    out = Path(output)
    fixed = dict(t_rest=t_rest, t_flow=t_flow, transient=transient, **scene)

    # ## The sweep: one process per case, restartable
    rows = run_sweep("gransuspension.scenes:channel_drag_case", {"mu_p": list(mu_p), "mu_w": list(mu_w)},
                     seeds=list(seeds), directory=out, fixed=fixed, processes=processes, verbose=verbose)  # fmt: skip
    done = [r for r in rows if r["status"] == "done"]
    if verbose:
        print(f"{len(done)}/{len(rows)} cases done; table {rows.path}")
    if not done:
        return rows

    # ## Analysis: F* (Eq. 30) and the fits of Eq. 31-32
    mp = np.array([r["mu_p"] for r in done], dtype=float)
    mw = np.array([r["mu_w"] for r in done], dtype=float)
    F = np.array([r["drag_mean"] for r in done], dtype=float)
    Fs = np.array([np.nan if r.get("Fstar") is None else r["Fstar"] for r in done], dtype=float)
    fit = None
    ok = np.isfinite(Fs)
    if ok.sum() >= 2:
        fit = analysis.fit_friction_sweep(mp[ok], mw[ok], Fs[ok], mu_w_min=min(mw))
        (out / "fits.json").write_text(json.dumps({k: (v.tolist() if isinstance(v, np.ndarray) else v)
                                                   for k, v in fit.items()}, indent=1))  # fmt: skip

    # ## Figures
    if plot:
        unit = "N/m" if fixed.get("dim", 2) == 2 else "N"
        plots.plot_drag_friction(mp, mw, F, out / "drag_friction", mu_p_line=float(np.median(mp)), unit=unit)
        if ok.any():
            fits = {float(k): (float(a), float(b)) for k, a, b in zip(fit["mu_p"], fit["A"], fit["B"])} if fit else None
            plots.plot_fstar_friction(mp[ok], mw[ok], Fs[ok], out / "fstar_friction", fits=fits)
    return rows


if __name__ == "__main__":
    from gransuspension.cli import add_options, demo_parser, main_kwargs

    parser = demo_parser("Drag against the friction coefficients: a sweep of the dry channel (Fig. 8-9).",
                         "output/friction_sweep")  # fmt: skip
    add_options(parser, main, {"mu_p": "grain-grain friction values", "mu_w": "grain-wall friction values",
                               "seeds": "packing seeds", "processes": "parallel processes",
                               "t_rest": "rest before the bed moves [s]", "t_flow": "flow time [s]",
                               "transient": "start of the flowing window [s]",
                               "width": (float, "channel width [m]"), "fill_height": (float, "fill height [m]"),
                               "cylinder_height": (float, "cylinder centre height [m]"),
                               "tolerance": (float, "contact tolerance zeta [m]")})  # fmt: skip
    main(**main_kwargs(parser.parse_args()))
