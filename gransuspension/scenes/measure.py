"""The measurements of a drag run: the stress field and its Janssen fit, and the summary.

:func:`stress_snapshot` takes Eq. 25 on a grid over a scene's column, its
width average and the Janssen fit (Eq. 26-29); :func:`drag_summary` reduces a
:class:`~gransuspension.scenes.records.DragRun` to the numbers of the paper
(mean drag, F* of Eq. 30, Fr, Re and I_m of Eq. 34). Both read a scene through
its public attributes (``params``, ``geometry``, ``grains``, ``solver``,
``simulation``, ``cylinder``, ``window``...).
"""

from __future__ import annotations

import numpy as np

from gransuspension.scenes.records import DragRun, StressSnapshot

__all__ = ["drag_summary", "stress_snapshot"]


def stress_snapshot(scene) -> StressSnapshot:
    """Eq. 25 on the grid of spacing sqrt(2) d over the column, its width
    average, the Janssen fit above the cylinder and P at the cylinder."""
    from gransuspension import analysis

    p, g = scene.params, scene.geometry
    gr = scene.grains
    if scene.solver.contacts.n_grains != gr.n:
        raise RuntimeError("stress_snapshot: grains were added or removed since the last step; "
                           "take it right after a step")  # fmt: skip
    d = 2.0 * p["radius"]
    free = ~gr.fixed
    y_free = gr.x[free, 1]
    top = float(np.quantile(y_free, 0.99)) + p["radius"] if y_free.size else g["H"]
    lo = [0.0, g["y_floor"]] + ([0.0] if scene.dim == 3 else [])
    hi = [p["width"], max(top, g["y_floor"] + d)] + ([p["depth"]] if scene.dim == 3 else [])
    grid = analysis.regular_grid(lo, hi, d)
    sigma = analysis.stress_from_solver(scene.solver, grid.points, d)
    if scene.cylinder is not None:
        inside = np.linalg.norm(grid.points[:, :2] - [g["x_c"], g["y_c"]], axis=1) < 0.5 * g["D"]
        sigma[inside] = np.nan
    # the width-averaged profile: Eq. 25 on a grid four times denser (spacing
    # d/2, the same volumes, overlapping) averaged over the width and over
    # rows one d high: the slab average of the same stress, less noisy
    fine = analysis.regular_grid(lo, hi, d, spacing=0.5 * d)
    sf = analysis.stress_from_solver(scene.solver, fine.points, d)
    if scene.cylinder is not None:
        near = np.linalg.norm(fine.points[:, :2] - [g["x_c"], g["y_c"]], axis=1) < 0.5 * g["D"]
        sf[near] = np.nan
    edges = np.arange(g["y_floor"], hi[1] + 0.5 * d, d)
    if edges.size < 2:
        edges = np.array([g["y_floor"], hi[1]])
    y, syy, _ = analysis.width_averaged_profile(fine.points, sf[:, 1, 1], bins=edges)
    _, sxx, _ = analysis.width_averaged_profile(fine.points, sf[:, 0, 0], bins=edges)
    # packing fraction of the column between the floor and the top, cylinder left out
    area = p["width"] * (top - g["y_floor"]) * (p["depth"] if scene.dim == 3 else 1.0)
    if scene.cylinder is not None:
        area -= g["cylinder_area"] * (p["depth"] if scene.dim == 3 else 1.0)
    sel = free & (gr.x[:, 1] >= g["y_floor"]) & (gr.x[:, 1] <= top)
    phi = float(gr.volume[sel].sum() / area) if area > 0 else float("nan")
    y_lo = g["y_floor"] + d
    if scene.cylinder is not None:
        y_lo = max(y_lo, g["y_c"] + 0.5 * g["D"] + g["D"])
    y_hi = top - d
    snap = StressSnapshot(scene.simulation.time, grid.points, grid.shape, grid.axes, grid.spacing, sigma,
                          y, syy, sxx, top, phi, (y_lo, y_hi))  # fmt: skip
    rows = (y >= y_lo) & (y <= y_hi) & np.isfinite(syy)
    if rows.sum() >= 4:
        L = p["depth"] if scene.dim == 3 else None
        try:
            # the rows reach the free surface: no top load (Q0 = 0, Eq. 26 alone;
            # a free Q0 makes the fit degenerate on columns ~1-2 y0 tall)
            fit = analysis.fit_janssen(y[rows], syy[rows], top, fit_Q0=False)
        except ValueError:
            fit = None
        snap.fit = fit
        if fit is not None and fit.y0 > 0:
            deep = rows & (top - y >= fit.y0)
            use = deep if deep.sum() >= 2 else rows
            K = float(np.mean(sxx[use]) / np.mean(syy[use])) if np.mean(syy[use]) > 0 else float("nan")
            snap.K = K
            if np.isfinite(K) and K > 0:
                snap.mu_w_eff = float(analysis.janssen_wall_friction(fit.y0, K, p["width"], p["radius"], L))
            if scene.cylinder is not None:
                snap.P = float(analysis.janssen_profile(g["y_c"], top, fit.y0, fit.sigma0, Q0=fit.Q0))
    return snap


def drag_summary(scene, run: DragRun) -> dict:
    """Flat dict of the parameters and measurements of ``run`` (one row of a
    sweep's table): drag mean and std of |F| and of -F_y over the flowing
    window [N or N/m], the fluid's own force (``fluid_force_mean`` and
    ``_std``: its component along the mean drag; ``fluid_force_norm_mean``:
    the mean of its norm, fluctuations included) and ``fluid_ratio``, the
    mean over the drag, the
    Janssen numbers (y0 [m], sigma0 [Pa], Q0 [Pa], K, mu_w_eff, phi_p), P
    [Pa], F* (Eq. 30), Fr (buoyancy-corrected when immersed), Re and I_m
    (Eq. 34, eta = 0 when dry), the measured grain speed at the cylinder's
    height [m/s], the grain count range and the wall time [s]."""
    from gransuspension import analysis

    p, g = scene.params, scene.geometry
    out = {k: v for k, v in p.items() if isinstance(v, (int, float, str, bool)) or v is None}
    for k in ("output", "checkpoint_dir", "checkpoint_every"):  # where it ran, not what
        out.pop(k, None)
    out["scene"] = scene.kind
    nan = float("nan")
    t = run.t
    t0, t1 = scene.window
    sel = (t >= t0) & (t <= t1)
    norm = np.linalg.norm(run.drag, axis=1) if len(t) else np.zeros(0)
    if sel.sum() >= 2:
        out["drag_mean"], out["drag_std"] = (float(v) for v in analysis.window_stats(t, norm, t0, t1))
        out["drag_y_mean"] = float(-run.drag[sel, 1].mean())
        out["window_samples"] = int(sel.sum())
    else:
        out["drag_mean"] = out["drag_std"] = out["drag_y_mean"] = nan
        out["window_samples"] = int(sel.sum())
    rest = t < p["t_rest"]
    out["drag_static"] = float(norm[rest][-max(1, int(0.1 / p["dt"])) :].mean()) if rest.any() else nan
    if run.fluid_force is not None and sel.sum() >= 2:
        # along the grains' mean drag: the mean and the fluctuation apart
        mean_drag = run.drag[sel].mean(axis=0)
        e = mean_drag / np.linalg.norm(mean_drag) if np.linalg.norm(mean_drag) > 0 else -np.eye(scene.dim)[1]
        along = run.fluid_force[sel] @ e
        out["fluid_force_mean"] = float(np.nanmean(along))
        out["fluid_force_std"] = float(np.nanstd(along))
        out["fluid_force_norm_mean"] = float(np.nanmean(np.linalg.norm(run.fluid_force[sel], axis=1)))
        out["fluid_force_y_mean"] = float(-np.nanmean(run.fluid_force[sel, 1]))
        out["fluid_ratio"] = out["fluid_force_mean"] / out["drag_mean"] if out["drag_mean"] > 0 else nan
        out["buoyancy"] = float(p["fluid_density"] * p["gravity"] * g["cylinder_area"]
                                * (p["depth"] if scene.dim == 3 else 1.0))  # fmt: skip
    else:
        for key in (
            "fluid_force_mean",
            "fluid_force_std",
            "fluid_force_norm_mean",
            "fluid_force_y_mean",
            "fluid_ratio",
            "buoyancy",
        ):
            out[key] = nan
    st = run.static
    for key in ("y0", "sigma0", "Q0"):
        out[key] = float(getattr(st.fit, key)) if st is not None and st.fit is not None else nan
    out["K"] = st.K if st is not None else nan
    out["mu_w_eff"] = st.mu_w_eff if st is not None else nan
    out["phi_p"] = st.phi_p if st is not None else nan
    out["H"] = st.H if st is not None else nan
    out["P"] = st.P if st is not None else nan
    rho_f = p.get("fluid_density") or 0.0
    eta = p.get("fluid_viscosity") or 0.0
    W = p["depth"] if scene.dim == 3 else None
    P = out["P"]
    out["Fstar"] = float(analysis.drag_number(out["drag_mean"], P, g["D"], W)) \
        if np.isfinite(P) and P > 0 and np.isfinite(out["drag_mean"]) else nan  # fmt: skip
    V = scene.flow_velocity_nominal
    out["V_measured"] = scene.measured_speed
    out["V_fluid"] = getattr(scene, "fluid_speed", nan)
    if V is not None and V > 0:
        # the apparent weight of a grain the fluid sees with fluid_volume_factor of its volume
        rho_b = rho_f * p["fluid_volume_factor"]
        out["Fr"] = float(analysis.froude(V, g["D"], p["gravity"], p["density"], rho_b))
        out["Re"] = float(analysis.reynolds(V, g["D"], rho_f, eta)) if rho_f > 0 else nan
        if np.isfinite(P) and P > 0:
            gd = analysis.nominal_shear_rate(V, g["D"])
            out["I_m"] = float(analysis.modified_inertial_number(P, gd, 2 * p["radius"], p["density"], eta))
        else:
            out["I_m"] = nan
    else:
        out["Fr"] = out["Re"] = out["I_m"] = nan
    out["n_min"] = int(run.n_grains.min()) if len(run.n_grains) else scene.grains.n
    out["n_max"] = int(run.n_grains.max()) if len(run.n_grains) else scene.grains.n
    out["n_initial"] = int(scene.n_initial)
    out["converged_fraction"] = float(run.converged.mean()) if len(run.converged) else nan
    out["wall_seconds"] = float(scene.wall_seconds)
    return out
