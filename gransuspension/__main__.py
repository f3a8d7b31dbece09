"""``python -m gransuspension``: run a scene from a parameter file.

- ``python -m gransuspension run scene.toml``: run it, writing the results
  (``parameters.json``, ``drag.csv``, ``stress_*.csv``, ``summary.json``);
- ``python -m gransuspension run scene.toml --dry-run``: check the file and
  print the resolved parameters, build and run nothing;
- ``python -m gransuspension example channel``: print a parameter file with
  every parameter of the scene, its default and its unit, to start from.

The file's format is :mod:`gransuspension.scenes.files`'.
"""

from __future__ import annotations

import argparse
import sys


def parser() -> argparse.ArgumentParser:
    """The command line's parser (``run`` and ``example``)."""
    top = argparse.ArgumentParser(prog="python -m gransuspension",
                                  description="Run a gransuspension scene from a TOML parameter file.")  # fmt: skip
    sub = top.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a scene from a parameter file",
                         description="Run the scene of a TOML parameter file; its results go to the file's "
                                     "[run] results folder (default output/<file stem>).")  # fmt: skip
    run.add_argument("file", help="the TOML parameter file")
    run.add_argument("--dry-run", action="store_true", help="check the file, print the resolved parameters, stop")
    run.add_argument("--results", default=None, help="the results folder (overrides the file's)")
    run.add_argument("--quiet", action="store_true", help="print no progress")
    ex = sub.add_parser("example", help="print a parameter file with every default")
    ex.add_argument("scene", choices=["channel", "hopper"], help="the scene")
    return top


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status (2: a refused input)."""
    args = parser().parse_args(argv)
    from gransuspension.scenes import files
    from gransuspension.validation import ValidationError, check_path

    if args.command == "example":
        print(files.SCENES[args.scene][0]().to_toml(), end="")
        return 0
    try:  # the whole file is checked before anything is built
        sf = files.read_scene_file(args.file)
        if args.results is not None:
            sf.results = check_path("results", args.results)
    except ValidationError as e:  # a refused input: the message names it
        print(f"error: {e}", file=sys.stderr)
        return 2
    if args.dry_run:
        print(f"scene = {sf.scene} (from {sf.path}), t_end = {sf.t_end:g} s, results in {sf.results}")
        print(sf.parameters.describe())
        return 0
    files.run_scene_file(sf, echo=None if args.quiet else print)  # read and checked above
    return 0


if __name__ == "__main__":
    sys.exit(main())
