"""The sweeps whose rows docs/results.md is built from (docs/data/*.csv).

Each named sweep is one :func:`gransuspension.sweeps.run_sweep` of the 2D
channel (:func:`gransuspension.scenes.channel_drag_case`): a parameter grid,
the seeds and the settings common to every case. Running one writes its
``results.csv`` under ``output/docs_sweeps/<name>/`` and each case's tables
under ``runs/<case>/`` there (restartable: a stopped sweep runs only what is
missing) and copies it to ``docs/data/<file>``, with
the commit it ran on in ``docs/data/<file>.json``; ``make results`` then
rebuilds the tables.

    python docs/sweeps.py water2d          # run one sweep (2 processes)
    python docs/sweeps.py --list           # the sweeps, their cases and files
    python docs/sweeps.py fig11            # run Fig. 11's runs missing from docs/data/fig11 and copy their fields there
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

#: common to the 2D channel sweeps at the paper's tolerance
CHANNEL_2D = {"dim": 2, "tolerance": 1e-6, "t_flow": 2.0, "transient": 0.5}

#: the 3D channel of the sweeps of sections 3-4 and 6 (6,651 spheres), at the paper's tolerance
CHANNEL_3D = {
    "dim": 3,
    "width": 0.1,
    "depth": 0.05,
    "fill_height": 0.25,
    "cylinder_height": 0.08,
    "tolerance": 1e-6,
    "t_rest": 2.0,
    "t_flow": 1.0,
    "transient": 0.3,
    "rest_viscosity": 1e-3,
}
#: the fluids and bed velocities of the 3D sweep, and the two fluids between them (0.01 and 0.1 Pa s)
FLUIDS_3D = {"fluid_density": [1000.0], "fluid_viscosity": [1e-3, 1.0], "V": [0.032, 0.128]}
FLUIDS_3D_MID = {**FLUIDS_3D, "fluid_viscosity": [1e-2, 1e-1]}

#: name -> (CSV file in docs/data, grid, seeds, fixed parameters)
SWEEPS = {
    # section 2: the dry drag against V
    "velocity": ("velocity_zeta1e-6.csv", {"V": [0.032, 0.064, 0.128]}, [0, 1, 2], {**CHANNEL_2D, "t_rest": 1.5}),
    # section 5: the drag against the friction coefficients
    "friction": (
        "friction_zeta1e-6.csv",
        {"mu_p": [0.3], "mu_w": [0.0, 0.1, 0.3, 0.5, 0.6]},
        [0, 1],
        {**CHANNEL_2D, "t_rest": 1.5},
    ),
    "friction_mu_p": (
        "friction_zeta1e-6.csv",
        {"mu_p": [0.0, 0.1, 0.5], "mu_w": [0.3]},
        [0, 1],
        {**CHANNEL_2D, "t_rest": 1.5},
    ),
    # sections 3-4: the 2D channel in water and dry, the same seeds, 4 s of rest
    "water2d": (
        "water2d_zeta1e-6.csv",
        {"fluid_density": [1000.0], "fluid_viscosity": [1e-3]},
        [0, 1, 2],
        {**CHANNEL_2D, "t_rest": 4.0},
    ),
    "dry2d": ("dry2d_zeta1e-6.csv", {"V": [0.064]}, [0, 1, 2], {**CHANNEL_2D, "t_rest": 4.0}),
    # section 6 (Fig. 10): the immersed drag against the fluid's viscosity and the bed velocity
    "fluids2d": (
        "fluids2d_zeta1e-6.csv",
        {"fluid_viscosity": [1e-3, 1e-2, 1e-1], "V": [0.032, 0.064, 0.128]},
        [0],
        {**CHANNEL_2D, "t_rest": 1.5, "fluid_density": 1000.0},
    ),
    # section 7 (Fig. 10 with consolidated beds): water to 1 Pa s, the rest in a fluid of water's viscosity and
    # the study's density (the same apparent weight; rest_viscosity), two seeds
    "fluids2d_settled": (
        "fluids2d_settled_zeta1e-6.csv",
        {"fluid_density": [1000.0], "fluid_viscosity": [1e-3, 1e-2, 1e-1, 1.0], "V": [0.032, 0.128]},
        [0, 1],
        {**CHANNEL_2D, "t_rest": 1.5, "rest_viscosity": 1e-3},
    ),
    # the same at 2000 kg/m^3: the lighter apparent weight settles slower (after 1.5 s the bed's solid
    # fraction was 0.72 against 0.81, its Janssen fit hydrostatic), so a 4 s rest
    "fluids2d_settled_dense": (
        "fluids2d_settled_zeta1e-6.csv",
        {"fluid_density": [2000.0], "fluid_viscosity": [1e-3, 1e-2, 1e-1, 1.0], "V": [0.032, 0.128]},
        [0, 1],
        {**CHANNEL_2D, "t_rest": 4.0, "rest_viscosity": 1e-3},
    ),
    # the same beds driven 4x faster, towards the transition for the fluids that stayed quasi-static at
    # 0.128 m/s (measured there: I_m 0.06-0.1 in water, 0.12-0.17 at 0.1 Pa s). The flow is 4x shorter, so the bed
    # carries the same 0.26 m of the column out (the column is not reloaded when immersed: over 2 s it would
    # drain past the cylinder, which ChannelParams refuses) and the window covers the same 0.19 m of travel
    "fluids2d_settled_fast": (
        "fluids2d_settled_zeta1e-6.csv",
        {"fluid_density": [1000.0], "fluid_viscosity": [1e-3, 1e-2, 1e-1, 1.0], "V": [0.512]},
        [0, 1],
        {**CHANNEL_2D, "t_flow": 0.5, "transient": 0.125, "t_rest": 1.5, "rest_viscosity": 1e-3},
    ),
    "fluids2d_settled_dense_fast": (
        "fluids2d_settled_zeta1e-6.csv",
        {"fluid_density": [2000.0], "fluid_viscosity": [1e-3, 1e-2, 1e-1, 1.0], "V": [0.512]},
        [0, 1],
        {**CHANNEL_2D, "t_flow": 0.5, "transient": 0.125, "t_rest": 4.0, "rest_viscosity": 1e-3},
    ),
    # cases of fluids2d_settled run again on the code of the 512 mm/s sweeps: that the rows of the two codes
    # may be fitted together (docs/results.md section 7, table "recheck")
    "fluids2d_settled_recheck": (
        "fluids2d_settled_recheck_zeta1e-6.csv",
        {"fluid_density": [1000.0], "fluid_viscosity": [1e-3, 1.0], "V": [0.128]},
        [0, 1],
        {**CHANNEL_2D, "t_rest": 1.5, "rest_viscosity": 1e-3},
    ),
    # the 3D channel of sections 3-4 (6,651 spheres, W = 0.1 m, L = 50 mm, 0.25 m of grains, cells 12.5 mm;
    # 420-570 s a case in water there; 600 s in water, 1000 s and more at 1 Pa s here): the lightest and the
    # most viscous fluid at two velocities, rest in water (1000 kg/m^3), flow 1 s, mean over its last 0.7 s
    "fluids3d_settled": ("fluids3d_settled_zeta1e-6.csv", FLUIDS_3D, [0], CHANNEL_3D),
    # the same points' second seed, run later (on the working-set solver of issue 12): the same file, its own stamp
    "fluids3d_settled_seed1": ("fluids3d_settled_zeta1e-6.csv", FLUIDS_3D, [1], CHANNEL_3D),
    # the two fluids between them (0.01 and 0.1 Pa s), the same velocities, one seed: the same file
    "fluids3d_settled_mid": ("fluids3d_settled_zeta1e-6.csv", FLUIDS_3D_MID, [0], CHANNEL_3D),
    "fluids3d_settled_mid_seed1": ("fluids3d_settled_zeta1e-6.csv", FLUIDS_3D_MID, [1], CHANNEL_3D),
}


#: Fig. 11: one run per regime (label -> the sweep whose settings it takes, its parameters); each is run on
#: its own into output/docs_sweeps/fig11/<label>/ (the same case as in its sweep), and its flow.csv,
#: stress_flowing.csv and summary.json go to docs/data/fig11/<label>/. The 512 mm/s run is the fluidised
#: regime further past the transition (in the sweep I_m 0.34 against 0.19 at 128 mm/s; 100 s a run against 1,700)
FIELDS = {
    "quasi_static": ("fluids2d_settled", {"fluid_density": 1000.0, "fluid_viscosity": 1e-3, "V": 0.128, "seed": 0}),
    "fluidised": ("fluids2d_settled", {"fluid_density": 1000.0, "fluid_viscosity": 1.0, "V": 0.128, "seed": 0}),
    "fluidised_fast": (
        "fluids2d_settled_fast",
        {"fluid_density": 1000.0, "fluid_viscosity": 1.0, "V": 0.512, "seed": 0},
    ),
}


FIELD_FILES = ("flow.csv", "stress_flowing.csv", "summary.json")


def run_fields(processes: int = 2, rerun: bool = False) -> list[Path]:
    """Run the Fig. 11 cases (:data:`FIELDS`) whose fields are not in
    docs/data/fig11/<label>/ yet (every one with ``rerun``), each with its
    sweep's settings, and copy their field tables there, with the commit it
    ran on, its sweep and parameters in ``provenance.json``."""
    from gransuspension import provenance
    from gransuspension.sweeps import read_table, run_sweep

    out = []
    for label, (sweep, params) in FIELDS.items():
        target = HERE / "data" / "fig11" / label
        if not rerun and all((target / name).exists() for name in FIELD_FILES):
            continue
        _file, _grid, _seeds, fixed = SWEEPS[sweep]
        grid = {k: [v] for k, v in params.items() if k != "seed"}
        root = ROOT / "output" / "docs_sweeps" / "fig11" / label
        run_sweep("gransuspension.scenes:channel_drag_case", grid, seeds=[params["seed"]], directory=root,
                  fixed=fixed, processes=processes, output_dirs=True)  # fmt: skip
        done = [r for r in read_table(root / "results.csv") if r.get("status") == "done"]
        if not done:
            raise SystemExit(f"fig11: the run {label} ({params}) did not finish: see {root / 'cases'}")
        source = root / "runs" / done[0]["case"]
        target.mkdir(parents=True, exist_ok=True)
        for name in FIELD_FILES:
            shutil.copy(source / name, target / name)
        record = {**provenance.stamp(ROOT), "sweep": sweep, "params": params, "fixed": fixed}
        (target / "provenance.json").write_text(json.dumps(record, indent=1) + "\n")
        out.append(target)
    return out


def run(name: str, processes: int = 2) -> Path:
    """Run sweep ``name`` and copy its table to docs/data (the friction sweeps share one file)."""
    from gransuspension import provenance
    from gransuspension.sweeps import read_table, run_sweep, write_table

    file, grid, seeds, fixed = SWEEPS[name]
    rows = run_sweep("gransuspension.scenes:channel_drag_case", grid, seeds=seeds,
                     directory=ROOT / "output" / "docs_sweeps" / name, fixed=fixed, processes=processes,
                     output_dirs=True)  # fmt: skip
    target = HERE / "data" / file
    shared = [n for n, s in SWEEPS.items() if s[0] == file and n != name]
    if shared and target.exists():  # keep the other sweep's rows of the same file
        keep = [r for r in read_table(target) if r.get("case") not in {r2["case"] for r2 in rows}]
        write_table(keep + list(rows), target)
    else:
        shutil.copy(rows.path, target)
    stamp = {**provenance.stamp(ROOT), "grid": grid, "seeds": seeds, "fixed": fixed}
    record = target.parent / (target.name + ".json")
    record.write_text(
        json.dumps(add_stamp(record, name, stamp) if shared else {"sweeps": {name: stamp}}, indent=1) + "\n"
    )
    return target


def add_stamp(record: Path, name: str, stamp: dict) -> dict:
    """The provenance record of a CSV that several sweeps share: ``{"sweeps": {name: stamp}}``
    with ``name``'s stamp (commit, date, grid, seeds, fixed parameters) set and the other
    sweeps' kept (a record of one sweep in the older flat form is read as that sweep's)."""
    old = json.loads(record.read_text()) if record.exists() else {}
    sweeps = dict(old.get("sweeps", {}))
    if "sweep" in old:  # the older flat form: one sweep's stamp
        sweeps[old["sweep"]] = {k: v for k, v in old.items() if k != "sweep"}
    sweeps[name] = stamp
    return {"sweeps": sweeps}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep", nargs="?", choices=sorted(SWEEPS) + ["fig11"], help="the sweep to run")
    parser.add_argument("--list", action="store_true", help="list the sweeps")
    parser.add_argument("--rerun", action="store_true", help="fig11: run every regime again, not only the missing")
    parser.add_argument("--processes", type=int, default=2, help="cases at a time (default: %(default)s)")
    args = parser.parse_args(argv)
    if args.list or args.sweep is None:
        for name, (file, grid, seeds, _fixed) in SWEEPS.items():
            n = len(seeds)
            for v in grid.values():
                n *= len(v)
            print(f"{name:>14}: {n:2d} cases -> docs/data/{file}  grid {grid} seeds {seeds}")
        return 0
    if args.sweep == "fig11":
        for path in run_fields(args.processes, rerun=args.rerun):
            print(f"wrote {path}")
        return 0
    print(f"wrote {run(args.sweep, args.processes)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
