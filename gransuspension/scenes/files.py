"""A drag scene from a TOML parameter file, and its run.

The file names the scene and gives its parameters (those of
:class:`~gransuspension.scenes.ChannelParams` or
:class:`~gransuspension.scenes.HopperParams`, SI units), and optionally how to
run it::

    scene = "channel"            # "channel" or "hopper"

    [parameters]                 # any parameter left out keeps its default
    dim = 2
    fill_height = 0.3            # [m]
    t_rest = 0.5                 # [s]
    t_flow = 1.0                 # [s]

    [run]                        # optional
    t_end = 1.5                  # [s]; default t_rest + t_flow
    results = "output/my_scene"  # default: output/<the file's stem>

``python -m gransuspension example channel`` prints such a file with every
parameter, its default and unit. :func:`run_scene_file` checks the whole file
before building anything (an unknown name or a bad value is refused with the
allowed ones), writes ``parameters.json`` (the resolved parameters, the
version and the commit) into the results folder, runs the scene and writes
``drag.csv``, ``stress_static.csv``, ``stress_flowing.csv`` and
``summary.json`` beside it.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

from gransuspension import provenance
from gransuspension.scenes.channel import ChannelScene
from gransuspension.scenes.hopper import HopperScene
from gransuspension.scenes.params import ChannelParams, HopperParams, SceneParams
from gransuspension.scenes.records import write_json
from gransuspension.validation import check_path, invalid, number

__all__ = ["SCENES", "SceneFile", "read_scene_file", "run_scene_file", "scene_from_file"]

#: scene name -> (its parameters, its scene class)
SCENES: dict[str, tuple[type[SceneParams], type]] = {
    "channel": (ChannelParams, ChannelScene),
    "hopper": (HopperParams, HopperScene),
}
_RUN_KEYS = ("t_end", "results")


class SceneFile:
    """A parameter file, read and checked: ``path``, ``scene`` (its name),
    ``parameters`` (the resolved :class:`SceneParams`), ``t_end`` [s] and
    ``results`` (the folder the run's tables go to)."""

    def __init__(self, path: Path, scene: str, parameters: SceneParams, t_end: float, results: Path):
        self.path, self.scene, self.parameters, self.t_end, self.results = path, scene, parameters, t_end, results

    def as_dict(self) -> dict:
        """What ``parameters.json`` holds (besides the provenance)."""
        return {"scene": self.scene, "source": str(self.path), "t_end": self.t_end, "results": str(self.results),
                "parameters": self.parameters.as_dict()}  # fmt: skip


def read_scene_file(path) -> SceneFile:
    """Read and check a parameter file (format in the module's docstring);
    nothing is built. Raises :class:`~gransuspension.validation.ValidationError`
    (a ``ValueError``) naming what is wrong: an unreadable file, bad TOML, an
    unknown scene, table or parameter, a bad value."""
    p = check_path("path", path, file=True)
    if not p.is_file():
        raise invalid("path", str(path), "an existing TOML parameter file")
    try:
        data = tomllib.loads(p.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise invalid("path", str(p), "a TOML file", f"not readable as TOML: {e}") from None
    unknown = sorted(set(data) - {"scene", "parameters", "run"})
    if unknown:
        raise invalid(", ".join(unknown), "given", "the keys scene, [parameters] and [run]", f"unknown in {p}")
    name = data.get("scene")
    if name not in SCENES:
        raise invalid("scene", name, " or ".join(f'"{k}"' for k in SCENES), f"in {p}")
    params_cls, _ = SCENES[name]
    params = params_cls.from_mapping(data.get("parameters", {}), source=f"[parameters] of {p}").resolved()
    run = data.get("run", {})
    if not isinstance(run, dict):
        raise invalid("run", run, "a table: [run]")
    bad = sorted(set(run) - set(_RUN_KEYS))
    if bad:
        raise invalid(", ".join(bad), "given", "the [run] keys " + ", ".join(_RUN_KEYS), f"unknown in {p}")
    t_end = (
        params.t_rest + params.t_flow
        if run.get("t_end") is None
        else number("t_end", run["t_end"], 0, lo_open=True, unit="s")
    )
    results = check_path("results", run.get("results", Path("output") / p.stem))
    return SceneFile(p, name, params, float(t_end), results)


def scene_from_file(path):
    """The scene a parameter file describes, built (a
    :class:`~gransuspension.scenes.ChannelScene` or
    :class:`~gransuspension.scenes.HopperScene`)."""
    sf = read_scene_file(path)
    return SCENES[sf.scene][1](sf.parameters)


def run_scene_file(path, *, results=None, echo=print) -> dict:
    """Run the scene of a parameter file to its ``t_end`` and write its results.

    Parameters
    ----------
    path
        The TOML parameter file, or a :class:`SceneFile` already read from it.
    results
        The results folder (overrides the file's ``[run] results``).
    echo
        Where progress lines go (``print``; None: nowhere).

    Returns
    -------
    dict
        The run's summary (:meth:`~gransuspension.scenes.DragScene.summary`).
    """
    sf = path if isinstance(path, SceneFile) else read_scene_file(path)
    if results is not None:
        sf.results = check_path("results", results)
    say = echo or (lambda *a, **k: None)
    write_json(sf.results / "parameters.json", {**sf.as_dict(), **provenance.stamp()})
    say(f"{sf.scene} scene from {sf.path}: building")
    scene = SCENES[sf.scene][1](sf.parameters)
    say(f"  {scene.grains.n} grains{', immersed' if scene.fluid is not None else ', dry'}; running to "
        f"t = {sf.t_end:g} s in steps of {sf.parameters.dt:g} s")  # fmt: skip
    run = scene.run(t_end=sf.t_end)
    paths = run.write_tables(sf.results)
    say("wrote " + ", ".join(str(q) for q in [sf.results / "parameters.json", *paths]))
    return run.summary
