"""Parameter sweeps: a grid of parameters times seeds, run as parallel processes,
restartable, gathered in one CSV table.

One job: run a *case function* once per combination of a parameter grid and a
list of seeds, each in its own Python process (a clean interpreter: no shared
Numba, MPI or PETSc state), several at a time, and keep one result file per
case so that a stopped sweep restarted with the same arguments runs only what
is missing.

The case function is named by a string, ``"package.module:function"`` or
``"path/to/file.py:function"`` (a callable defined at a module's top level is
accepted and turned into such a string). It is called as ``function(**params,
seed=seed[, output=case_dir])`` and returns a flat dict of JSON-serialisable
measurements (numbers, strings, bools, None), e.g.
:func:`gransuspension.scenes.channel_drag_case`.

Files under ``directory``::

    cases/<case id>.json        one per finished case: {"params", "result", "seconds"}
                                (written to a temporary name, then renamed: atomic)
    cases/<case id>.error.txt   a failed case's traceback (rerun on restart)
    cases/<case id>.log         the case's standard output and error
    runs/<case id>/             the case's own output directory (when output_dirs)
    results.csv                 one row per case of the grid: the parameters,
                                seed, status ("done" / "failed" / "missing"),
                                seconds, and every measurement (union of keys)

The case id is readable and unique: the parameter values and the seed, plus a
hash of the whole parameter set, e.g. ``mu_p=0.15_mu_w=0.3_seed=0-1a2b3c4d``.

Example::

    from gransuspension.sweeps import run_sweep
    table = run_sweep("gransuspension.scenes:channel_drag_case",
                      {"mu_p": [0.1, 0.3], "mu_w": [0.1, 0.3, 0.5]}, seeds=[0, 1],
                      directory="output/friction_sweep", processes=2,
                      fixed={"t_rest": 1.0, "t_flow": 2.0})
"""

from __future__ import annotations

import csv
import hashlib
import importlib
import importlib.util
import itertools
import json
import math
import os
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from gransuspension.validation import check_path, invalid, number, optional_number

__all__ = ["Case", "SweepResult", "case_id", "load_function", "run_case", "run_sweep", "sweep_cases", "write_table"]


class Case(dict):
    """One case: its ``id``, ``params`` (dict, the seed included as ``seed``)."""

    @property
    def id(self) -> str:
        return self["id"]

    @property
    def params(self) -> dict:
        return self["params"]


class SweepResult(list):
    """The rows of the table (dicts), in grid order; ``path`` of the CSV,
    ``ran`` (ids run by this call), ``skipped`` (ids already done),
    ``failed`` (ids that failed in this call)."""

    path: Path
    ran: list
    skipped: list
    failed: list


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def case_id(params: Mapping, fixed: Mapping | None = None) -> str:
    """Readable unique id of a parameter set: ``name=value`` pairs of
    ``params`` (sorted, file name safe) and 8 hex digits of the hash of the
    JSON of ``params`` with the ``fixed`` ones."""
    text = json.dumps({**dict(fixed or {}), **dict(params)}, sort_keys=True, default=str)
    digest = hashlib.sha1(text.encode()).hexdigest()[:8]
    parts = "_".join(f"{k}={_fmt(v)}" for k, v in sorted(params.items()))
    safe = "".join(c if c.isalnum() or c in "=._-" else "-" for c in parts)[:120]
    return f"{safe}-{digest}"


def _json_value(name, v):
    if isinstance(v, (bool, int, str)) or v is None:
        return v
    if isinstance(v, float):
        if not math.isfinite(v):
            raise invalid(name, v, "a finite number", "the parameters go to JSON")
        return v
    try:  # numpy scalars
        import numpy as np

        if isinstance(v, np.generic):
            return _json_value(name, v.item())
    except ImportError:  # pragma: no cover
        pass
    if isinstance(v, (list, tuple)):
        return [_json_value(name, x) for x in v]
    raise invalid(name, v, "a number, string, bool, None or a list of them", "the parameters go to JSON")


def sweep_cases(grid: Mapping[str, Sequence], seeds: Sequence[int] = (0,), fixed: Mapping | None = None) -> list[Case]:
    """The cases of ``grid`` (name -> list of values, all combinations, in the
    order of the dict) times ``seeds``, each with the ``fixed`` parameters
    added. Raises :class:`~gransuspension.validation.ValidationError` (a
    ``ValueError``) on an empty grid axis, a repeated name or value, or a
    value JSON cannot hold."""
    if not isinstance(grid, Mapping):
        raise invalid("grid", grid, "a dict name -> list of values")
    fixed = dict(fixed or {})
    names = list(grid)
    for n in names:
        vals = grid[n]
        if isinstance(vals, (str, bytes)) or not isinstance(vals, Sequence) or len(vals) == 0:
            raise invalid(f"grid[{n!r}]", vals, "a non-empty list of values")
        if n in fixed:
            raise invalid(f"grid[{n!r}]", vals, "a name in grid or in fixed, not both",
                          f"{n!r} is also in fixed (={fixed[n]!r})")  # fmt: skip
        if n == "seed":
            raise invalid("grid['seed']", vals, "no 'seed' in grid", "give the seeds with seeds=[...]")
    if "seed" in fixed:
        raise invalid("fixed['seed']", fixed["seed"], "no 'seed' in fixed", "give the seeds with seeds=[...]")
    seeds = list(seeds)
    if not seeds or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds):
        raise invalid("seeds", seeds, "a non-empty list of integers >= 0")
    fixed = {k: _json_value(f"fixed[{k!r}]", v) for k, v in fixed.items()}
    cases = []
    for combo in itertools.product(*(grid[n] for n in names)):
        for seed in seeds:
            p = {n: _json_value(f"grid[{n!r}]", v) for n, v in zip(names, combo)}
            p["seed"] = seed
            key = dict(p)
            full = {**fixed, **p}
            cases.append(Case(id=case_id(key, fixed), params=full, key=key))
    ids = [c.id for c in cases]
    if len(set(ids)) != len(ids):
        texts = {n: [json.dumps(_json_value(n, v), sort_keys=True) for v in grid[n]] for n in names}
        n = next((n for n in names if len(set(texts[n])) < len(texts[n])), None)
        raise invalid("grid" if n is None else f"grid[{n!r}]", grid if n is None else grid[n],
                      "distinct values on each axis", "repeated values give the same case twice")  # fmt: skip
    return cases


def load_function(target: str | Callable) -> Callable:
    """The case function named ``"module:function"`` or ``"file.py:function"``."""
    spec = _target_string(target)
    mod_name, _, fn = spec.rpartition(":")
    if mod_name.endswith(".py"):
        path = Path(mod_name)
        if not path.is_file():
            raise invalid("target", spec, "'file.py:function' of an existing file", f"no file {str(path)!r}")
        s = importlib.util.spec_from_file_location(f"_sweep_case_{abs(hash(str(path)))}", path)
        module = importlib.util.module_from_spec(s)
        s.loader.exec_module(module)
    else:
        module = importlib.import_module(mod_name)
    try:
        return getattr(module, fn)
    except AttributeError:
        raise invalid("target", spec, f"a function of {mod_name}", f"{mod_name} has no {fn!r}") from None


def _target_string(target) -> str:
    if callable(target):
        mod = getattr(target, "__module__", None)
        name = getattr(target, "__qualname__", "")
        if mod is None or "<" in name or "." in name:
            raise invalid("target", target, "a function defined at a module's top level")
        if mod.split(".")[0] == "gransuspension":
            return f"{mod}:{name}"
        # elsewhere (a test, a script, __main__): by file, which a fresh process
        # finds whatever its sys.path
        path = getattr(sys.modules.get(mod), "__file__", None)
        if path is None:
            raise invalid("target", target, "a function of a module with a file",
                          "its module cannot be found again from another process")  # fmt: skip
        return f"{Path(path).resolve()}:{name}"
    if not isinstance(target, str) or ":" not in target:
        raise invalid("target", target, "'module:function', 'file.py:function' or a function")
    return target


def _check_names(fn: Callable, grid: Mapping, fixed: Mapping | None, output_dirs: bool) -> None:
    """Refuse a name of ``grid`` or ``fixed`` that the case function ``fn``
    does not take, and a function that takes no ``seed`` (or no ``output``
    with ``output_dirs``); a function with ``**kwargs`` takes any name."""
    import inspect

    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):  # no signature to read (a builtin): the workers will tell
        return
    ps = sig.parameters.values()
    if any(p.kind is p.VAR_KEYWORD for p in ps):
        return
    takes = tuple(p.name for p in ps if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY))
    allowed = f"a parameter of the case function {fn.__name__}: one of {takes}"
    for where, names in (("grid", grid), ("fixed", fixed or {})):
        for n in names:
            if n not in takes:
                raise invalid(f"{where} key", n, allowed)
    for n, why in (("seed", True), ("output", output_dirs)):
        if why and n not in takes:
            raise invalid("target", fn.__name__, f"a case function that takes {n}=... (its parameters: {takes})")


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def run_case(target: str, case_file: str | Path) -> int:
    """Run one case (the body of a worker process): read ``case_file`` (JSON
    with ``id``, ``params``, ``output``, ``result``), call the function, write
    the result JSON atomically (or the error file). Returns 0 or 1."""
    import traceback

    spec = json.loads(Path(case_file).read_text())
    result_path = Path(spec["result"])
    error_path = result_path.with_name(result_path.name.replace(".json", ".error.txt"))
    tic = time.perf_counter()
    try:
        fn = load_function(target)
        kwargs = dict(spec["params"])
        if spec.get("output"):
            kwargs["output"] = spec["output"]
        out = fn(**kwargs)
        if not isinstance(out, Mapping):
            raise TypeError(f"the case function returned {type(out).__name__}: allowed a dict of measurements")
        res = {k: _clean(v) for k, v in out.items()}
        _atomic_write(result_path, json.dumps({"id": spec["id"], "params": spec["params"], "result": res,
                                               "seconds": time.perf_counter() - tic}, indent=1))  # fmt: skip
        if error_path.exists():
            error_path.unlink()
        return 0
    except BaseException:  # noqa: BLE001 - any failure is the case's, reported in its file
        _atomic_write(error_path, traceback.format_exc())
        return 1


def _clean(v):
    try:
        import numpy as np

        if isinstance(v, np.generic):
            v = v.item()
    except ImportError:  # pragma: no cover
        pass
    if isinstance(v, float) and not math.isfinite(v):
        return None if math.isnan(v) else str(v)
    if isinstance(v, (bool, int, float, str)) or v is None:
        return v
    return str(v)


def run_sweep(
    target: str | Callable,
    grid: Mapping[str, Sequence],
    seeds: Sequence[int] = (0,),
    *,
    directory,
    fixed: Mapping | None = None,
    processes: int | None = None,
    output_dirs: bool = False,
    timeout: float | None = None,
    threads_per_case: int = 1,
    verbose: bool = True,
) -> SweepResult:
    """Run every case of ``grid`` x ``seeds`` (:func:`sweep_cases`) not already
    done in ``directory``, ``processes`` at a time (default: the CPU count),
    each in a fresh ``python`` process; then write ``results.csv``.

    Parameters
    ----------
    target
        the case function (module docstring).
    grid
        name -> list of values; seeds: the packing seeds.
    directory
        where the case files and the table go (created).
    fixed
        parameters common to every case (in the table too).
    processes
        parallel cases (>= 1).
    output_dirs
        pass each case ``output=<directory>/runs/<id>``.
    timeout
        seconds after which a case is killed and counted failed.
    threads_per_case
        OMP/NUMBA/OPENBLAS threads of each case.
    verbose
        a line per finished case.

    Returns
    -------
        a :class:`SweepResult` (the table's rows).
    """
    spec = _target_string(target)
    fn = load_function(spec)  # fail here, not in every worker
    cases = sweep_cases(grid, seeds, fixed)
    _check_names(fn, grid, fixed, output_dirs)
    if processes is None:
        processes = os.cpu_count() or 1
    processes = number("processes", processes, 1, integer=True)
    timeout = optional_number("timeout", timeout, 0, lo_open=True, unit="s")
    threads_per_case = number("threads_per_case", threads_per_case, 1, integer=True)
    if directory is None:
        raise invalid("directory", directory, "a path (str or pathlib.Path) of a folder to write into")
    root = check_path("directory", directory)
    cdir = root / "cases"
    cdir.mkdir(parents=True, exist_ok=True)
    todo, skipped = [], []
    for c in cases:
        if (cdir / f"{c.id}.json").exists():
            skipped.append(c.id)
        else:
            todo.append(c)
    env = dict(os.environ)
    for k in ("OMP_NUM_THREADS", "NUMBA_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        env[k] = str(int(threads_per_case))
    repo = str(Path(__file__).resolve().parent.parent)
    env["PYTHONPATH"] = repo + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    running: list[tuple[Case, subprocess.Popen, float, object]] = []
    ran, failed = [], []
    queue = list(todo)
    import signal
    import threading

    old_term = None
    if threading.current_thread() is threading.main_thread():

        def _term(signum, frame):  # a SIGTERM stops the workers too (via the finally below)
            raise SystemExit(128 + signum)

        old_term = signal.signal(signal.SIGTERM, _term)
    if verbose and skipped:
        print(f"sweep: {len(skipped)} case(s) already done, {len(todo)} to run", flush=True)
    try:
        while queue or running:
            while queue and len(running) < processes:
                c = queue.pop(0)
                cfile = cdir / f"{c.id}.case.json"
                out_dir = str(root / "runs" / c.id) if output_dirs else None
                _atomic_write(cfile, json.dumps({"id": c.id, "params": c.params, "output": out_dir,
                                                 "result": str(cdir / f"{c.id}.json")}))  # fmt: skip
                log = open(cdir / f"{c.id}.log", "w")
                cmd = [sys.executable, "-m", "gransuspension.sweeps", spec, str(cfile)]
                proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env, cwd=os.getcwd())
                running.append((c, proc, time.monotonic(), log))
            time.sleep(0.05)
            still = []
            for c, proc, start, log in running:
                rc = proc.poll()
                if rc is None and timeout is not None and time.monotonic() - start > timeout:
                    proc.kill()
                    proc.wait()
                    _atomic_write(cdir / f"{c.id}.error.txt", f"killed after the timeout of {timeout} s\n")
                    rc = -9
                if rc is None:
                    still.append((c, proc, start, log))
                    continue
                log.close()
                ok = rc == 0 and (cdir / f"{c.id}.json").exists()
                (ran if ok else failed).append(c.id)
                if verbose:
                    print(f"sweep: {'done' if ok else 'FAILED'} {c.id} ({time.monotonic() - start:.1f} s)", flush=True)
            running = still
    finally:
        for _, proc, _, log in running:  # interrupted: stop the workers we started
            proc.kill()
            proc.wait()
            log.close()
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
    rows = SweepResult(_rows(cases, cdir))
    rows.path = write_table(rows, root / "results.csv")
    rows.ran, rows.skipped, rows.failed = ran, skipped, failed
    return rows


def _rows(cases, cdir: Path) -> list[dict]:
    rows = []
    for c in cases:
        row = dict(c.params)
        done = cdir / f"{c.id}.json"
        if done.exists():
            data = json.loads(done.read_text())
            row["status"] = "done"
            row["seconds"] = data.get("seconds")
            for k, v in data["result"].items():
                row.setdefault(k, v)
        else:
            row["status"] = "failed" if (cdir / f"{c.id}.error.txt").exists() else "missing"
        row["case"] = c.id
        rows.append(row)
    return rows


def write_table(rows: Sequence[Mapping], path) -> Path:
    """CSV of the rows (columns: the union of their keys, first-seen order),
    written atomically. Returns its path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cols: list[str] = []
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in cols})
    os.replace(tmp, path)
    return path


def read_table(path) -> list[dict]:
    """The rows of a ``results.csv``, numbers parsed (empty cells: None)."""
    out = []
    with open(path, newline="") as fh:
        for r in csv.DictReader(fh):
            row = {}
            for k, v in r.items():
                if v == "":
                    row[k] = None
                    continue
                try:
                    row[k] = int(v)
                except ValueError:
                    try:
                        row[k] = float(v)
                    except ValueError:
                        row[k] = {"True": True, "False": False}.get(v, v)
            out.append(row)
    return out


__all__.append("read_table")


if __name__ == "__main__":  # worker: python -m gransuspension.sweeps TARGET CASE_FILE
    if len(sys.argv) != 3:
        print("usage: python -m gransuspension.sweeps module:function case.json", file=sys.stderr)
        sys.exit(2)
    sys.exit(run_case(sys.argv[1], sys.argv[2]))
