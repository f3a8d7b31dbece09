"""The sweep runner (gransuspension.sweeps): cases as parallel processes, one
result file per case, restarts that skip what is done, one CSV row per case;
and the friction-sweep demo at a tiny size."""

import csv
import json
import runpy
from pathlib import Path

import numpy as np
import pytest

from gransuspension.sweeps import case_id, read_table, run_sweep, sweep_cases

DEMOS = Path(__file__).resolve().parent.parent / "demos"


def toy_case(a, b=1.0, seed=0, output=None):
    """A case function for the tests: fails for a < 0, counts its calls in
    ``b``'s directory marker file when given one."""
    if a < 0:
        raise RuntimeError(f"negative a={a}")
    return {"total": a * b + seed, "label": f"a{a}", "nan": float("nan")}


def test_sweep_runs_each_case_once_and_skips_done_cases(tmp_path):
    grid = {"a": [1, 2, -1]}
    rows = run_sweep(toy_case, grid, seeds=[0, 7], directory=tmp_path, fixed={"b": 10.0}, processes=2,
                     verbose=False)  # fmt: skip
    assert len(rows) == 6 and len(rows.ran) == 4 and len(rows.failed) == 2 and rows.skipped == []
    by = {(r["a"], r["seed"]): r for r in rows}
    assert by[(2, 7)]["total"] == 27.0 and by[(2, 7)]["status"] == "done" and by[(2, 7)]["b"] == 10.0
    assert by[(-1, 0)]["status"] == "failed"
    err = next((tmp_path / "cases").glob("*.error.txt")).read_text()
    assert "negative a=-1" in err
    # one result file per done case, complete JSON (written atomically)
    done = sorted((tmp_path / "cases").glob("*-????????.json"))
    assert len(done) == 4 and all(json.loads(p.read_text())["result"]["total"] > 0 for p in done)
    assert not list(tmp_path.rglob("*.tmp"))
    stamp = {p: p.stat().st_mtime_ns for p in done}
    # restart: the done cases are skipped (files untouched), the failed ones retried
    again = run_sweep(toy_case, grid, seeds=[0, 7], directory=tmp_path, fixed={"b": 10.0}, processes=2,
                      verbose=False)  # fmt: skip
    assert sorted(again.skipped) == sorted(rows.ran) and again.ran == [] and len(again.failed) == 2
    assert all(p.stat().st_mtime_ns == t for p, t in stamp.items())
    # the table: one row per case, every parameter and measurement as a column
    with open(tmp_path / "results.csv") as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == 6
    assert {"a", "b", "seed", "status", "total", "label", "case"} <= set(table[0])
    parsed = read_table(tmp_path / "results.csv")
    assert sorted(r["total"] for r in parsed if r["status"] == "done") == [10.0, 17.0, 20.0, 27.0]
    assert all(r["nan"] is None for r in parsed)  # NaN measurements are empty cells


def test_extending_a_sweep_runs_only_the_new_cases(tmp_path):
    run_sweep(toy_case, {"a": [1]}, seeds=[0], directory=tmp_path, processes=1, verbose=False)
    more = run_sweep(toy_case, {"a": [1, 3]}, seeds=[0], directory=tmp_path, processes=1, verbose=False)
    assert len(more.skipped) == 1 and len(more.ran) == 1 and len(more) == 2


def test_case_ids_and_grid_checks():
    cases = sweep_cases({"mu_p": [0.1, 0.3], "mu_w": [0.2]}, seeds=[0, 1], fixed={"V": 0.064})
    assert len(cases) == 4 and len({c.id for c in cases}) == 4
    assert cases[0].params == {"V": 0.064, "mu_p": 0.1, "mu_w": 0.2, "seed": 0}
    assert cases[0].id.startswith("mu_p=0.1_mu_w=0.2_seed=0-")
    # the fixed parameters are part of the identity (hash), not of the readable name
    assert case_id({"a": 1}, {"V": 1}) != case_id({"a": 1}, {"V": 2})
    with pytest.raises(ValueError, match=r"grid\['mu_p'\]"):
        sweep_cases({"mu_p": []})
    with pytest.raises(ValueError, match="seeds"):
        sweep_cases({"mu_p": [0.1]}, seeds=[-1])
    with pytest.raises(ValueError, match="seed"):
        sweep_cases({"seed": [1, 2]})
    with pytest.raises(ValueError, match="also in fixed"):
        sweep_cases({"a": [1]}, fixed={"a": 2})
    with pytest.raises(ValueError, match="processes=0"):
        run_sweep(toy_case, {"a": [1]}, directory="/nonexistent-not-used", processes=0)
    with pytest.raises(ValueError, match="target"):
        run_sweep("no_colon_here", {"a": [1]}, directory="/nonexistent-not-used")


def test_a_bad_sweep_argument_is_named_with_its_value(tmp_path):
    """Refused before any case runs (nothing written), naming the argument, its value and what is allowed."""
    from gransuspension.validation import ValidationError

    with pytest.raises(ValidationError, match=r"grid key='c': allowed a parameter of the case function toy_case: "
                                              r"one of \('a', 'b', 'seed', 'output'\)"):  # fmt: skip
        run_sweep(toy_case, {"a": [1], "c": [2]}, directory=tmp_path, processes=1, verbose=False)
    with pytest.raises(ValidationError, match=r"fixed key='B': allowed a parameter of the case function toy_case"):
        run_sweep(toy_case, {"a": [1]}, fixed={"B": 2.0}, directory=tmp_path, processes=1, verbose=False)
    with pytest.raises(ValidationError, match=r"timeout=-5: allowed None or a finite number > 0 \[s\]"):
        run_sweep(toy_case, {"a": [1]}, directory=tmp_path, timeout=-5, verbose=False)
    with pytest.raises(ValidationError, match=r"fixed\['b'\]=nan: allowed a finite number; the parameters go to JSON"):
        sweep_cases({"a": [1]}, fixed={"b": float("nan")})
    with pytest.raises(ValidationError, match=r"grid\['a'\]=\[1, 2, 1\]: allowed distinct values on each axis"):
        sweep_cases({"a": [1, 2, 1]})
    with pytest.raises(ValidationError, match=r"seeds=\[-1\]: allowed a non-empty list of integers >= 0"):
        sweep_cases({"a": [1]}, seeds=[-1])
    with pytest.raises(ValidationError, match=r"target='.*toy_case_missing': allowed a function of"):
        run_sweep(f"{__file__}:toy_case_missing", {"a": [1]}, directory=tmp_path, verbose=False)
    file = tmp_path / "a_file"
    file.write_text("")
    with pytest.raises(ValidationError, match=r"directory=.*a_file: allowed a directory \(an existing file"):
        run_sweep(toy_case, {"a": [1]}, directory=file, processes=1, verbose=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]


def test_friction_sweep_demo_tiny(tmp_path):
    demo = runpy.run_path(str(DEMOS / "friction_sweep.py"))
    rows = demo["main"](mu_p=(0.3,), mu_w=(0.1, 0.5), output=tmp_path, processes=2, t_rest=0.3, t_flow=0.3,
                        transient=0.1, width=0.06, fill_height=0.2, cylinder_height=0.06, tolerance=1e-5,
                        verbose=False)  # fmt: skip
    assert [r["status"] for r in rows] == ["done", "done"]
    assert all(r["drag_mean"] > 0 and r["mu_p"] == 0.3 for r in rows)
    assert len(read_table(tmp_path / "results.csv")) == 2
    for name in ("drag_friction.png", "drag_friction.pdf", "fstar_friction.png", "fits.json"):
        assert (tmp_path / name).stat().st_size > 0, name
    assert np.isfinite(json.loads((tmp_path / "fits.json").read_text())["A"][0])


def test_immersed_sweep_demo_tiny(tmp_path):
    """Two fluids x two velocities of a small immersed channel: every case
    done, Fig. 10 drawn, and the fitted collapse consistent with its own
    definition (I_m of Eq. 34 with the fitted beta, recomputed from the
    table's P, V/D and eta, is the number the fit returned)."""
    demo = runpy.run_path(str(DEMOS / "immersed_sweep.py"))
    rows, fits = demo["main"](fluid_density=(1000.0, 1500.0), fluid_viscosity=(0.01,), V=(0.032, 0.064),
                              output=tmp_path, processes=2, t_rest=0.3, t_flow=0.3, transient=0.1, width=0.06,
                              fill_height=0.15, cylinder_height=0.06, tolerance=1e-5, verbose=False)  # fmt: skip
    assert [r["status"] for r in rows] == ["done"] * 4
    for name in ("fig10.png", "fig10.pdf", "fits.json"):
        assert (tmp_path / name).stat().st_size > 0, name
    done = list(read_table(tmp_path / "results.csv"))
    P = np.array([float(r["P"]) for r in done])
    gd = np.array([float(r["V"]) / float(r["diameter"]) for r in done])
    eta = np.array([float(r["fluid_viscosity"]) for r in done])
    d, rho_p = 2 * float(done[0]["radius"]), float(done[0]["density"])
    I_m = np.sqrt((rho_p * (d * gd) ** 2 + fits["I_m"]["beta"] * eta * gd) / P)
    np.testing.assert_allclose(np.sort(I_m), np.sort(fits["I_m"]["I"]), rtol=1e-12)
    assert 0.0 <= fits["I_s"]["n"] <= 2.0 and fits["I_s"]["beta"] > 0
