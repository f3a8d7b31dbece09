"""Rebuild the tables of docs/results.md from the sweep rows committed in docs/data/.

Each generated table of ``docs/results.md`` sits between two markers::

    <!-- table: velocity -->
    | ... the table ... |
    <!-- end table -->

and :data:`TABLES` says how each one is made from its CSV (one row per case
and seed, as :func:`gransuspension.sweeps.run_sweep` writes them): which rows,
grouped by which parameters, and each column's statistic. A value "a +- b" is
the mean over the seeds and its standard error (sample standard deviation
over sqrt(seeds)).

    python docs/make_results.py           # rewrite the tables in docs/results.md
    python docs/make_results.py --check   # exit 1 when a table differs from its data
"""

from __future__ import annotations

import argparse
import csv
import functools
import json
import math
import re
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
DOC = HERE / "results.md"
G = 9.81  # m/s^2
D = 0.0381  # m, the paper's cylinder


def read_rows(name: str) -> list[dict]:
    """The rows of ``docs/data/<name>``, numbers as floats (empty cells: None)."""
    out = []
    with open(HERE / "data" / name, newline="") as fh:
        for r in csv.DictReader(fh):
            row = {}
            for k, v in r.items():
                try:
                    row[k] = float(v) if v != "" else None
                except ValueError:
                    row[k] = v
            out.append(row)
    return out


def mean_sem(values) -> tuple[float, float]:
    """Mean and standard error of the mean (ddof = 1; 0 for one value)."""
    n = len(values)
    m = sum(values) / n
    if n < 2:
        return m, 0.0
    var = sum((v - m) ** 2 for v in values) / (n - 1)
    return m, math.sqrt(var / n)


def pm(key: str, digits: int):
    """A column "mean +- standard error" of ``key`` over the seeds (one seed: its value
    alone, since one run gives no standard error)."""

    def cell(rows):
        m, s = mean_sem([r[key] for r in rows])
        return f"{m:.{digits}f}" if len(rows) < 2 else f"{m:.{digits}f} +- {s:.{digits}f}"

    return cell


def mean(key: str, digits: int, scale: float = 1.0):
    """A column: the mean of ``key`` over the seeds (times ``scale``)."""
    return lambda rows: f"{scale * sum(r[key] for r in rows) / len(rows):.{digits}f}"


def smallest(key: str, digits: int):
    """A column: the smallest ``key`` over the seeds."""
    return lambda rows: f"{min(r[key] for r in rows):.{digits}f}"


def value(key: str, digits: int, fn=lambda v: v):
    """A column: a parameter of the group (the same in every row)."""
    return lambda rows: f"{fn(rows[0][key]):.{digits}f}"


def fluid_columns(drag_unit: str, drag_digits: int) -> list:
    """The columns of an immersed sweep's table (section 7), by fluid and velocity: the
    drag in ``drag_unit`` (N/m in 2D, N in 3D) with ``drag_digits`` decimals."""
    return [
        ("rho_f [kg/m^3]", value("fluid_density", 0)),
        ("eta [Pa s]", value("fluid_viscosity", 3)),
        ("V [mm/s]", value("V", 0, lambda v: 1e3 * v)),
        ("Re", mean("Re", 1)),
        (f"drag [{drag_unit}]", pm("drag_mean", drag_digits)),
        ("P [Pa]", pm("P", 0)),
        ("F*", pm("Fstar", 2)),
        ("I_m (beta = 39.9)", mean("I_m", 3)),
        ("Fr (buoyant)", mean("Fr", 3)),
        ("seeds", lambda rows: str(len(rows))),
        ("converged", smallest("converged_fraction", 3)),
    ]


#: the consolidated immersed sweep of section 7 (docs/sweeps.py fluids2d_settled)
SETTLED = "fluids2d_settled_zeta1e-6.csv"
#: bootstrap draws of the collapse fits (seeded: the same table every time)
RESAMPLES = {"I_m": 100, "I_s": 40}

#: name -> (CSV, group-by keys, the groups in the table's order (None: sorted), columns (header, cell))
TABLES = {
    "velocity": (
        "velocity_zeta1e-6.csv",
        ("V",),
        None,
        [
            ("V [mm/s]", value("V", 0, lambda v: 1e3 * v)),
            ("Fr = V / sqrt(g D)", value("V", 3, lambda v: v / math.sqrt(G * D))),
            ("drag [N/m]", pm("drag_mean", 0)),
            ("std in time [N/m]", mean("drag_std", 0)),
            ("static drag (end of rest) [N/m]", pm("drag_static", 0)),
            ("F*", pm("Fstar", 2)),
            ("grain speed beside the cylinder [m/s]", mean("V_measured", 3)),
            ("converged", smallest("converged_fraction", 3)),
        ],
    ),
    "friction": (
        "friction_zeta1e-6.csv",
        ("mu_p", "mu_w"),
        [(0.3, 0.0), (0.3, 0.1), (0.3, 0.3), (0.3, 0.5), (0.3, 0.6), (0.0, 0.3), (0.1, 0.3), (0.3, 0.3), (0.5, 0.3)],
        [  # fmt: skip
            ("mu_p", value("mu_p", 1)),
            ("mu_w", value("mu_w", 1)),
            ("drag [N/m]", pm("drag_mean", 0)),
            ("static drag [N/m]", pm("drag_static", 0)),
            ("P [Pa]", pm("P", 0)),
            ("F*", pm("Fstar", 2)),
            ("converged", smallest("converged_fraction", 3)),
        ],
    ),
    "fluids": (
        "fluids2d_zeta1e-6.csv",
        ("fluid_viscosity", "V"),
        None,
        [
            ("eta [Pa s]", value("fluid_viscosity", 3)),
            ("V [mm/s]", value("V", 0, lambda v: 1e3 * v)),
            ("Re = rho_f V D / eta", mean("Re", 0)),
            ("drag [N/m]", pm("drag_mean", 0)),
            ("P [Pa]", pm("P", 0)),
            ("F*", pm("Fstar", 2)),
            ("I_m (beta = 39.9)", mean("I_m", 3)),
            ("converged", smallest("converged_fraction", 3)),
        ],
    ),
    "fluids_settled": (SETTLED, ("fluid_density", "fluid_viscosity", "V"), None, fluid_columns("N/m", 0)),
    "fluids3d": (
        "fluids3d_settled_zeta1e-6.csv",
        ("fluid_density", "fluid_viscosity", "V"),
        None,
        fluid_columns("N", 2) + [("seconds a case", mean("seconds", 0))],
    ),
}


def by_seed(source: str) -> dict[int, dict]:
    """The finished rows of ``source``, by seed."""
    return {int(r["seed"]): r for r in read_rows(source) if r.get("status", "done") == "done"}


def table_water_force() -> str:
    """Section 3: the 2D channel in water with the defaults, per seed: the
    drag, the static drag, the fluid's own force (mean over the window, its
    standard deviation in time) and its share of the drag."""
    wet = by_seed("water2d_zeta1e-6.csv")
    lines = [
        "| seed | drag [N/m] | static drag [N/m] | fluid's own force [N/m] | its std [N/m] | of the drag |",
        "|---|---|---|---|---|---|",
    ]
    for k in sorted(wet):
        r = wet[k]
        lines.append(
            f"| {k} | {r['drag_mean']:.0f} | {r['drag_static']:.0f} | {r['fluid_force_mean']:.2f} | "
            f"{r['fluid_force_std']:.1f} | {100 * r['fluid_force_mean'] / r['drag_mean']:.2f} % |"
        )
    return "\n".join(lines)


def table_dry_water() -> str:
    """Section 4: the same seeds dry and in water: the drags, the static drags,
    P and their ratios, with the mean and standard error over the seeds."""
    dry, wet = by_seed("dry2d_zeta1e-6.csv"), by_seed("water2d_zeta1e-6.csv")
    seeds = sorted(set(dry) & set(wet))
    if not seeds:
        raise ValueError("table dry_water: no seed run both dry and in water")
    lines = [
        "| seed | drag dry / water [N/m] | ratio | static drag dry / water [N/m] | P dry / water [Pa] | ratio of P |",
        "|---|---|---|---|---|---|",
    ]
    for k in seeds:
        d, w = dry[k], wet[k]
        lines.append(
            f"| {k} | {d['drag_mean']:.0f} / {w['drag_mean']:.0f} | {w['drag_mean'] / d['drag_mean']:.2f} | "
            f"{d['drag_static']:.0f} / {w['drag_static']:.0f} | {d['P']:.0f} / {w['P']:.0f} | "
            f"{w['P'] / d['P']:.2f} |"
        )
    rd = mean_sem([wet[k]["drag_mean"] / dry[k]["drag_mean"] for k in seeds])
    rp = mean_sem([wet[k]["P"] / dry[k]["P"] for k in seeds])

    def avg(src, key):
        return mean_sem([src[k][key] for k in seeds])[0]

    lines.append(
        f"| mean | {avg(dry, 'drag_mean'):.0f} / {avg(wet, 'drag_mean'):.0f} | {rd[0]:.2f} +- {rd[1]:.2f} | "
        f"{avg(dry, 'drag_static'):.0f} / {avg(wet, 'drag_static'):.0f} | {avg(dry, 'P'):.0f} / "
        f"{avg(wet, 'P'):.0f} | {rp[0]:.2f} +- {rp[1]:.2f} |"
    )
    return "\n".join(lines)


@functools.cache
def settled_fits() -> tuple[dict, dict]:
    """The runs of the consolidated sweep (:func:`analysis.immersed_runs`) and
    the fits of the collapse with their bootstrap ranges: I_m on every run,
    I_m without the most viscous fluid (as the paper fits it), I_s."""
    from gransuspension import analysis

    runs = analysis.immersed_runs(read_rows(SETTLED))
    eta = runs["fluid_viscosity"]
    keep = eta < eta.max()
    cols = ("Fstar", "P", "gamma_dot")

    def spread(sel, **kw):
        a = [runs[k][sel] for k in cols]
        return analysis.fit_collapse_spread(*a, runs["d"], runs["rho_p"], eta[sel], seed=0, **kw)

    every = np.ones(eta.size, dtype=bool)
    fits = {"I_m": spread(every, resamples=RESAMPLES["I_m"]),
            "I_m, most viscous fluid left out": spread(keep, resamples=RESAMPLES["I_m"]),
            "I_s": spread(every, fit_n=True, resamples=RESAMPLES["I_s"])}  # fmt: skip
    return runs, fits


def table_collapse() -> str:
    """Section 7: beta (Eq. 34), n (Eq. 35-36) and the power law F* = c I^e
    that collapse the consolidated sweep best, each with its bootstrap
    one-sigma range over the runs, beside the paper's constants."""
    _runs, fits = settled_fits()

    def rng(f, key, fmt):
        if f[key] is None:
            return "-"
        lo, hi = f[key]
        return f"{f['fit'][key]:{fmt}} ({lo:{fmt}}-{hi:{fmt}})"

    lines = ["| number | runs | beta | n | c | e |", "|---|---|---|---|---|---|"]
    for name, f in fits.items():
        nruns = len(f["fit"]["I"])
        lines.append(f"| {name} | {nruns} | {rng(f, 'beta', '.3g')} | {rng(f, 'n', '.2f')} | "
                     f"{rng(f, 'c', '.3g')} | {rng(f, 'e', '.2f')} |")  # fmt: skip
    lines.append("| the paper (3D) | | 39.9 | 0.7 (I_s) | | |")
    return "\n".join(lines)


#: the I_m bins of the transition table (the paper: 0.15-0.4)
I_BINS = (0.0, 0.05, 0.15, 0.4, 1.0, float("inf"))


def table_transition() -> str:
    """Section 7: F* over its quasi-static value (the mean over the runs with
    I_m < 0.05, the paper's beta = 39.9) in bins of I_m, with each bin's
    runs and buoyant Froude numbers."""
    from gransuspension import analysis

    runs, _fits = settled_fits()
    I_m = analysis.modified_inertial_number(runs["P"], runs["gamma_dot"], runs["d"], runs["rho_p"],
                                            runs["fluid_viscosity"])  # fmt: skip
    F = runs["Fstar"]
    base = F[I_m < I_BINS[1]]
    if base.size == 0:
        raise ValueError(f"table transition: no run of {SETTLED} with I_m < {I_BINS[1]} (the quasi-static F*)")
    F0 = float(base.mean())
    lines = [f"| I_m (beta = 39.9) | runs | F* / F*_qs (F*_qs = {F0:.2f}) | Fr (buoyant) |", "|---|---|---|---|"]
    for lo, hi in zip(I_BINS[:-1], I_BINS[1:]):
        sel = (I_m >= lo) & (I_m < hi)
        if not sel.any():
            continue
        m, e = mean_sem(list(F[sel] / F0))
        fr = runs["Fr"][sel]
        lines.append(f"| {lo:g}-{hi:g} | {int(sel.sum())} | {m:.2f} +- {e:.2f} | {fr.min():.2f}-{fr.max():.2f} |")
    return "\n".join(lines)


def figures(directory: Path = HERE) -> list[Path]:
    """Fig. 10 of the consolidated sweep, with the fitted constants:
    ``fig10_settled.png`` (and ``.pdf``) in ``directory``."""
    from gransuspension import plots

    runs, fits = settled_fits()
    best = {"I_m": fits["I_m"]["fit"], "I_s": fits["I_s"]["fit"]}
    return list(plots.plot_fig10(runs, directory / "fig10_settled", fits=best)) + figure11(directory)


#: Fig. 11's runs (docs/sweeps.py FIELDS): label -> folder under docs/data/fig11
REGIMES = {"quasi-static": "quasi_static", "fluidised": "fluidised", "strongly fluidised": "fluidised_fast"}


def regime_fields(label: str) -> dict:
    """One Fig. 11 run's fields: the flow grid's axes [m], the shear rate
    (nx, ny) [1/s], |u| / V on the grid, the cylinder (xc, yc, D) [m] and the
    flowing stress snapshot's points [m] and tensors [Pa]."""
    import json

    folder = HERE / "data" / "fig11" / REGIMES[label]
    flow = np.genfromtxt(folder / "flow.csv", delimiter=",", names=True)
    summary = json.loads((folder / "summary.json").read_text())
    par, geo = summary["parameters"], summary.get("geometry") or {}
    nx, ny = int(flow["nx"][0]), int(flow["ny"][0])
    x, y = flow["x"].reshape(nx, ny), flow["y"].reshape(nx, ny)
    W = float(par["width"])
    yc = float(geo["y_c"]) if "y_c" in geo else float(par["bed_margin"] + par["bed_thickness"] + par["cylinder_height"])
    stress = np.genfromtxt(folder / "stress_flowing.csv", delimiter=",", names=True)
    pts = np.column_stack([stress["x"], stress["y"]])
    sig = np.stack([np.column_stack([stress["sxx"], stress["sxy"]]), np.column_stack([stress["syx"], stress["syy"]])],
                   axis=1)  # fmt: skip
    return {"axes": (x[:, 0], y[0]), "points": np.column_stack([flow["x"], flow["y"]]),
            "shear_rate": flow["shear_rate"].reshape(nx, ny), "speed": flow["speed"].reshape(nx, ny) / float(par["V"]),
            "cylinder": (0.5 * W, yc, float(par["diameter"])), "width": W, "stress_points": pts, "sigma": sig,
            "summary": summary}  # fmt: skip


def table_regimes() -> str:
    """Section 7: the Fig. 11 runs: I_m, F*, the shear zone's elongation
    along the flow (:func:`analysis.shear_zone_aspect`, 1 = circular) and
    the grains' speed beside the cylinder over V."""
    from gransuspension import analysis

    lines = ["| regime | rho_f [kg/m^3] | eta [Pa s] | V [mm/s] | I_m (beta = 39.9) | F* | shear zone, "
             "along / across the flow | mean shear rate [1/s] | grain speed / V beside the cylinder |",
             "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for label in REGIMES:
        f = regime_fields(label)
        s, xc, yc, D = f["summary"], *f["cylinder"]
        g = f["shear_rate"].ravel()
        aspect = analysis.shear_zone_aspect(f["points"], g, (xc, yc), 0.5 * D)
        xa, ya = f["axes"]
        row = int(np.argmin(np.abs(ya - yc)))
        beside = np.abs(xa - xc) > 0.5 * D
        u = f["speed"][beside, row]
        lines.append(f"| {label} | {s['fluid_density']:.0f} | {s['fluid_viscosity']:g} | {1e3 * s['V']:.0f} | "
                     f"{s['I_m']:.3f} | {s['Fstar']:.2f} | {aspect:.2f} | {np.nanmean(g):.2f} | "
                     f"{np.nanmean(u):.2f} |")  # fmt: skip
    return "\n".join(lines)


def figure11(directory: Path = HERE) -> list[Path]:
    """Fig. 11: for each regime, the grain shear rate map with the |u|/V
    profile across the channel at the cylinder's height (``fig11_<regime>``)
    and the flowing stress field near the cylinder (``fig11_<regime>_stress``)."""
    from gransuspension import plots

    paths = []
    for label, folder in REGIMES.items():
        f = regime_fields(label)
        xa, ya = f["axes"]
        xc, yc, D = f["cylinder"]
        row = int(np.argmin(np.abs(ya - yc)))
        paths += plots.plot_shear_velocity(f["axes"], f["shear_rate"], directory / f"fig11_{folder}",
                                           profiles={f"{label}, y = y_c": (xa, f["speed"][:, row])},
                                           cylinder=f["cylinder"])  # fmt: skip
        pts, sig = f["stress_points"], f["sigma"]
        near = (np.abs(pts[:, 1] - yc) <= 1.5 * D) & np.all(np.isfinite(sig.reshape(len(sig), -1)), axis=1)
        paths += plots.plot_stress_field(pts[near], sig[near], directory / f"fig11_{folder}_stress",
                                         cylinder=f["cylinder"], walls=(0.0, f["width"]))  # fmt: skip
    return paths


#: the cases of the consolidated sweep run again on a later code (docs/sweeps.py fluids2d_settled_recheck)
RECHECK = "fluids2d_settled_recheck_zeta1e-6.csv"


def table_recheck() -> str:
    """Section 7: each case of :data:`RECHECK` beside the same case (the same
    id: parameters and seed) in :data:`SETTLED`, with the commits they ran on:
    P, the drag and F*."""
    stamps = json.loads((HERE / "data" / (SETTLED + ".json")).read_text())["sweeps"]
    again = json.loads((HERE / "data" / (RECHECK + ".json")).read_text())["sweeps"]["fluids2d_settled_recheck"]
    first = {r["case"]: r for r in read_rows(SETTLED) if r.get("status", "done") == "done"}
    old_commit = stamps.get("fluids2d_settled", stamps.get("fluids2d_settled_dense", {})).get("commit", "unknown")
    lines = [
        f"| rho_f [kg/m^3] | eta [Pa s] | V [mm/s] | seed | P [Pa], {old_commit[:7]} / {again['commit'][:7]} "
        "| drag [N/m] | F* |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in sorted(read_rows(RECHECK), key=lambda r: (r["fluid_viscosity"], r["seed"])):
        if r.get("status", "done") != "done":
            continue
        o = first.get(r["case"])
        if o is None:
            raise ValueError(f"table recheck: case {r['case']} of {RECHECK} is not in {SETTLED}")
        lines.append(
            f"| {r['fluid_density']:.0f} | {r['fluid_viscosity']:.3f} | {1e3 * r['V']:.0f} | {r['seed']:.0f} | "
            f"{o['P']:.0f} / {r['P']:.0f} | {o['drag_mean']:.0f} / {r['drag_mean']:.0f} | "
            f"{o['Fstar']:.2f} / {r['Fstar']:.2f} |"
        )
    return "\n".join(lines)


#: tables made by a function of their own (several files, per-seed rows)
SPECIAL = {"water_force": table_water_force, "dry_water": table_dry_water, "collapse": table_collapse,
           "transition": table_transition, "regimes": table_regimes, "recheck": table_recheck}  # fmt: skip


def table(name: str) -> str:
    """The markdown of table ``name`` from its CSV."""
    if name in SPECIAL:
        return SPECIAL[name]()
    source, keys, order, columns = TABLES[name]
    rows = [r for r in read_rows(source) if r.get("status", "done") == "done"]
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in keys), []).append(r)
    order = sorted(groups) if order is None else [tuple(float(v) for v in g) for g in order]
    missing = [g for g in order if g not in groups]
    if missing:
        raise ValueError(f"table {name!r}: no rows of {source} for {dict(zip(keys, missing[0]))}")
    lines = ["| " + " | ".join(h for h, _ in columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(cell(groups[g]) for _, cell in columns) + " |" for g in order]
    return "\n".join(lines)


#: a marked table: its body holds no marker (an empty body is allowed)
MARKED = re.compile(r"(<!-- table: (\w+) -->\n)((?:(?!<!--).)*?)(\n?<!-- end table -->)", re.S)


def rebuild(text: str) -> str:
    """``text`` with every marked table rebuilt from its data."""
    names = [m.group(2) for m in MARKED.finditer(text)]
    unknown = sorted(set(names) - set(TABLES) - set(SPECIAL))
    if unknown:
        raise ValueError(f"docs/results.md marks tables {unknown} that TABLES does not define")
    return MARKED.sub(lambda m: m.group(1) + table(m.group(2)) + "\n<!-- end table -->", text)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if a table differs from its data")
    args = parser.parse_args(argv)
    text = DOC.read_text()
    new = rebuild(text)
    if args.check:
        if new != text:
            print("docs/results.md: tables differ from docs/data (run python docs/make_results.py)", file=sys.stderr)
            return 1
        return 0
    if new != text:
        DOC.write_text(new)
        print("rewrote the tables of docs/results.md")
    for path in figures():
        print(f"wrote {path.relative_to(HERE.parent)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
