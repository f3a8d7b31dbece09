"""The README's measured numbers come from the committed results files.

Every number the README's Performance section quotes is followed by a comment
``<!--file.json: key|other.key-->`` naming the results file and the key (a
dotted suffix of its path in the JSON) it was read from; a number joined to
others by ``-``, `` +- `` or `` against `` shares their comment. The test
reads each file and checks that some value under that key, rounded to the
digits the README gives, is the number quoted (a number followed by ``%`` is
a fraction x 100). A number with no comment must be one of the scene's
settings listed in ``SETTINGS`` below: anything else is an unsourced claim.
And every results file says which commit, date and machine produced it.
"""

import json
import math
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"

#: numbers of the section that are settings of the scenes or the paper's figure, not results
SETTINGS = {"64", "1e-4", "1e-6", "36", "5", "16k", "25k", "64k", "1k", "2", "3", "15"}

NUMBER = r"\d+(?:\.\d+)?(?:e[-+]?\d+)?k?"
GROUP = re.compile(
    rf"((?:{NUMBER})(?:(?:-| \+- | against )(?:{NUMBER}))*)(\s*%)?<!--\s*([\w.]+\.json):\s*([^>]*?)\s*-->"
)
ANY = re.compile(rf"(?<![\w.]){NUMBER}(?![\w.])")


def section() -> str:
    text = (ROOT / "README.md").read_text()
    start = text.index("## Performance")
    return text[start : text.index("\n## ", start + 5)]


def leaves(node, path=()):
    """(path, value) of every number in a JSON tree."""
    if isinstance(node, dict):
        for k, v in node.items():
            yield from leaves(v, path + (k,))
    elif isinstance(node, list):
        for v in node:
            yield from leaves(v, path)
    elif isinstance(node, (int, float, str)) and not isinstance(node, bool):
        yield path, node


def quoted(token: str, value) -> bool:
    """Whether ``value`` (a JSON number or label) is what ``token`` quotes, to its digits."""
    if isinstance(value, str):
        return value == token
    if not math.isfinite(value) or value == 0:
        return False
    mantissa = token.rstrip("k").split("e")[0]
    digits = len(mantissa.replace(".", "").lstrip("0")) or 1  # 0.60: 2, 26562: 5, 1.0: 2
    x = float(token[:-1]) * 1e3 if token.endswith("k") else float(token)
    if token.endswith("k"):  # 26.6k: a count to the digits shown
        return abs(value - x) <= 0.5 * 10 ** (math.floor(math.log10(x)) - digits + 1)
    rounded = round(value, -math.floor(math.log10(abs(value))) + digits - 1)
    return math.isclose(rounded, x, rel_tol=1e-9, abs_tol=0.0)


def test_every_number_of_the_performance_section_is_in_the_file_it_names():
    """Each sourced number of the README (anywhere) is in its file; each number
    of the Performance section is sourced or a setting."""
    whole = (ROOT / "README.md").read_text()
    text = section()
    files = {p.name: json.loads(p.read_text()) for p in RESULTS.glob("*.json")}
    problems, covered = [], []
    start = whole.index(text)
    for m in GROUP.finditer(whole):
        group, percent, name, keys = m.group(1), m.group(2), m.group(3), m.group(4)
        covered.append((m.start(1) - start, m.end(1) - start))
        if name not in files:
            problems.append(f"{group}: {name} is not in benchmarks/results")
            continue
        wanted = [tuple(k.split(".")) for k in re.split(r"\s*\|\s*", " ".join(keys.split()))]
        values = [v for path, v in leaves(files[name]) if any(path[-len(w) :] == w for w in wanted)]
        if not values:
            problems.append(f"{group}: no key {keys!r} in {name}")
            continue
        # a minus sign just before the group is the first number's (``drop -8.8 %``): quoted as read
        before = whole[max(0, m.start(1) - 2) : m.start(1)]
        sign = -1.0 if before in (" -", "(-", "\n-") else 1.0  # not a range's dash (``0.295<!---->-0.305``)
        for i, token in enumerate(re.split(r"(?<!e)-(?=\d)| \+- | against ", group)):
            scale = (100.0 if percent else 1.0) * (sign if i == 0 else 1.0)
            if not any(quoted(token, v * scale if not isinstance(v, str) else v) for v in values):
                problems.append(f"{token} (in {group!r}): no {keys!r} value of {name} rounds to it")
    stripped = re.sub(r"<!--.*?-->", lambda c: " " * len(c.group(0)), text, flags=re.S)
    stripped = re.sub(r"`[^`]*`", lambda c: " " * len(c.group(0)), stripped)
    for m in ANY.finditer(stripped):
        inside = any(a <= m.start() < b for a, b in covered)
        token = m.group(0)
        after = stripped[m.end() : m.end() + 1]
        if inside or token in SETTINGS or re.fullmatch(r"\d", token) or after == "D":
            continue
        if token.isdigit() and (stripped[m.start() - 1 : m.start()] == "-" or after == "-"):  # 1-2 sweeps
            continue
        problems.append(
            f"{token}: quoted without the results file it comes from "
            f"(...{stripped[max(0, m.start() - 30) : m.end() + 10]!r}...)"
        )
    assert not problems, "README numbers without their source:\n" + "\n".join(problems)


@pytest.mark.parametrize("path", sorted(RESULTS.glob("*.json")), ids=lambda p: p.name)
def test_every_results_file_says_where_it_came_from(path):
    data = json.loads(path.read_text())
    assert re.fullmatch(r"[0-9a-f]{40}(\+dirty)?", data.get("commit", "")), "commit"
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT.*", data.get("date", "")), "date"
    assert data.get("machine"), "machine"
