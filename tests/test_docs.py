"""docs/results.md: its generated tables are those its committed data give
(docs/make_results.py), so no number of them is typed by hand."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def make_results():
    spec = importlib.util.spec_from_file_location("make_results", ROOT / "docs" / "make_results.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_tables_of_results_md_are_rebuilt_from_docs_data():
    mr = make_results()
    text = mr.DOC.read_text()
    marked = [m.group(2) for m in mr.MARKED.finditer(text)]
    assert set(marked) == set(mr.TABLES) | set(mr.SPECIAL)  # every defined table is in the document
    assert mr.rebuild(text) == text, "run python docs/make_results.py"
    # a number changed by hand in a table is put back from the data
    first = next(mr.MARKED.finditer(text))
    edited = text[: first.start(3)] + first.group(3).replace("+-", "+/-", 1) + text[first.end(3) :]
    assert edited != text and mr.rebuild(edited) == text


def test_a_mean_and_its_standard_error():
    mr = make_results()
    m, s = mr.mean_sem([350.2, 366.2, 330.6])
    assert abs(m - 349.0) < 1e-9 and abs(s - 10.3) < 0.05  # sample std 17.8 / sqrt(3)


def test_fig10_is_drawn_from_the_committed_sweep(tmp_path):
    """The consolidated sweep's Fig. 10 and Fig. 11 come from docs/data: the
    fits the collapse table reports (I_s with an n, I_m without), and a PNG
    and a PDF of each figure."""
    mr = make_results()
    runs, fits = mr.settled_fits()
    assert len(runs["Fstar"]) >= 8 and set(fits) == {"I_m", "I_m, most viscous fluid left out", "I_s"}
    assert fits["I_s"]["n"] is not None and fits["I_m"]["n"] is None
    paths = mr.figures(tmp_path)  # Fig. 10, then Fig. 11's two regimes (shear and velocity, stress)
    names = ["fig10_settled"] + [f"fig11_{r}{k}" for r in mr.REGIMES.values() for k in ("", "_stress")]
    assert [p.name for p in paths] == [f"{n}.{e}" for n in names for e in ("png", "pdf")]
    assert all(p.stat().st_size > 10_000 for p in paths)


def test_a_shared_csv_keeps_the_stamp_of_every_sweep_that_wrote_to_it(tmp_path):
    """docs/data/<file>.json of a CSV that two sweeps fill holds both sweeps'
    commits: adding one keeps the other's, and the older flat record (one
    sweep's stamp) is read as that sweep's."""
    spec = importlib.util.spec_from_file_location("doc_sweeps", ROOT / "docs" / "sweeps.py")
    sw = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(sw)
    record = tmp_path / "rows.csv.json"
    record.write_text('{"sweep": "a", "commit": "c1", "seeds": [0]}')
    first = sw.add_stamp(record, "b", {"commit": "c2"})
    assert first == {"sweeps": {"a": {"commit": "c1", "seeds": [0]}, "b": {"commit": "c2"}}}
    record.write_text(__import__("json").dumps(first))
    again = sw.add_stamp(record, "a", {"commit": "c3"})
    assert again["sweeps"] == {"a": {"commit": "c3"}, "b": {"commit": "c2"}}
