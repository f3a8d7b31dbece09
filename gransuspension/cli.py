"""Command lines of the demos: ``--help`` and the run's sizes as options.

Every demo's ``main`` takes keyword arguments with defaults; :func:`demo_parser`
gives the options they share (``--output``, ``--no-plot``, ``--quiet``) and
:func:`add_options` one option per named argument of ``main``, its default and
type read from ``main``'s signature (one place holds each default). An option
declared with its type instead (an argument that ``main`` passes on to a scene
through ``**scene``, or one a demo sets per run) defaults to ``None``, which
:func:`main_kwargs` leaves out: the scene's or the run's own default holds.
"""

from __future__ import annotations

import argparse
import inspect
from collections.abc import Callable, Mapping

__all__ = ["add_options", "demo_parser", "main_kwargs"]


def demo_parser(description: str, output: str) -> argparse.ArgumentParser:
    """A parser with the options every demo has.

    Parameters
    ----------
    description
        What the demo runs (one line, shown by ``--help``).
    output
        The default output directory.

    Returns
    -------
    argparse.ArgumentParser
        ``--output DIR``, ``--no-plot`` (``plot=False``) and ``--quiet``
        (``verbose=False``).
    """
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--output", default=output, help="output directory (default: %(default)s)")
    parser.add_argument("--no-plot", dest="plot", action="store_false", help="write no figures")
    parser.add_argument("--quiet", dest="verbose", action="store_false", help="print no progress")
    return parser


def add_options(parser: argparse.ArgumentParser, main: Callable, options: Mapping[str, str | tuple[type, str]]) -> None:
    """Add ``--NAME`` for each argument of ``main`` named in ``options``.

    Parameters
    ----------
    parser
        The demo's parser (from :func:`demo_parser`).
    main
        The demo's ``main``: an argument with a default there gets that default
        and its type (a tuple default: one or more values of its items' type).
    options
        Argument name -> help text (an argument with a default in ``main``),
        or -> ``(type, help)``: an option that defaults to ``None``, left out
        of :func:`main_kwargs` (for an argument ``main`` passes on through
        ``**scene``, or one the demo sets per run). Put units in the help text.
    """
    params = inspect.signature(main).parameters
    for name, spec in options.items():
        flag = "--" + name.replace("_", "-")
        if isinstance(spec, tuple):
            kind, text = spec
            parser.add_argument(
                flag, dest=name, type=kind, default=None, help=f"{text} (default: the demo's or the scene's)"
            )
            continue
        param = params.get(name)
        if param is None or param.default is inspect.Parameter.empty:
            raise TypeError(f"{main.__name__} has no default for {name!r}: give its type as (type, help)")
        default = param.default
        if isinstance(default, bool):
            raise TypeError(f"{name!r} is a flag: add it with action='store_true' or 'store_false'")
        text = f"{spec} (default: %(default)s)"
        if isinstance(default, tuple):
            parser.add_argument(flag, dest=name, type=type(default[0]), nargs="+", default=default, help=text)
        else:
            parser.add_argument(flag, dest=name, type=type(default), default=default, help=text)


def main_kwargs(args: argparse.Namespace) -> dict:
    """The parsed options as ``main``'s keyword arguments, those left at ``None`` out
    (lists back to tuples, as ``main``'s defaults)."""
    return {k: tuple(v) if isinstance(v, list) else v for k, v in vars(args).items() if v is not None}
