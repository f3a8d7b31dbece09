"""Where a result comes from: the package version, the commit, the date and the machine.

One job: the stamp every results file carries (``summary.json`` and
``parameters.json`` of a run, ``benchmarks/results/*.json``), so that a number
can be traced to the code that produced it.
"""

from __future__ import annotations

import platform
import subprocess
from datetime import UTC, datetime
from pathlib import Path

__all__ = ["commit", "stamp"]

_ROOT = Path(__file__).resolve().parent.parent
#: folders of results (not code): their changes do not make a checkout dirty
_RESULTS = ("benchmarks/results/", "docs/data/")


def commit(where: Path | str | None = None) -> str:
    """The git commit (40 hex digits) of the checkout holding ``where`` (default:
    this package's source), with ``+dirty`` when tracked files other than
    results (``benchmarks/results/``, ``docs/data/``) differ from it;
    ``"unknown"`` outside a git checkout (an installed wheel)."""
    cwd = Path(where) if where is not None else _ROOT
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True, text=True,
                              check=True, timeout=10).stdout.strip()  # fmt: skip
        status = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=cwd,
                                capture_output=True, text=True, check=True, timeout=10).stdout.splitlines()  # fmt: skip
        # results being rewritten are not the code that made them
        dirty = [ln for ln in status if not ln[3:].startswith(_RESULTS)]
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return head + ("+dirty" if dirty else "")


def stamp(where: Path | str | None = None) -> dict:
    """``{"version", "commit", "date" (UTC, ISO 8601), "machine", "python"}``."""
    from gransuspension import __version__

    return {"version": __version__, "commit": commit(where),
            "date": datetime.now(UTC).isoformat(timespec="seconds"),
            "machine": platform.processor() or platform.machine(), "python": platform.python_version()}  # fmt: skip
