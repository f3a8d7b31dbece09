"""Scenes from parameter files: the frozen parameter sets (gransuspension.scenes.params),
the TOML files (gransuspension.scenes.files) and ``python -m gransuspension``."""

import dataclasses
import json
import re
import subprocess
import sys
import tomllib

import numpy as np
import pytest

from gransuspension.__main__ import main
from gransuspension.scenes import ChannelParams, HopperParams, channel_scene
from gransuspension.scenes.files import read_scene_file, run_scene_file

TINY = dict(dim=2, width=0.06, diameter=0.02, fill_height=0.12, cylinder_height=0.05, t_rest=0.05, t_flow=0.05,
            tolerance=1e-5)  # fmt: skip


def write_file(path, params: dict, scene="channel", run=None):
    lines = [f'scene = "{scene}"', "[parameters]"]
    lines += [f"{k} = {json.dumps(v)}" for k, v in params.items()]
    if run:
        lines += ["[run]"] + [f"{k} = {json.dumps(v)}" for k, v in run.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_parameters_are_frozen_checked_and_resolved():
    """A parameter set cannot change after it is checked; a change makes a new,
    checked, set; the defaults that depend on others are those documented."""
    p = ChannelParams(dim=2)
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.radius = 1.0
    with pytest.raises(ValueError, match=r"radius=-0\.003: allowed a finite number > 0 \[m\]"):
        p.replace(radius=-3e-3)
    r2, r3 = p.resolved(), ChannelParams(dim=3).resolved()
    assert (r2.fluid_volume_factor, r2.mass_source, r2.reload) == (0.7, "solid_flux", True)
    assert (r3.fluid_volume_factor, r3.mass_source) == (1.0, "porosity")
    wet = ChannelParams(dim=2, fluid_density=1000.0, fluid_viscosity=1e-3).resolved()
    assert wet.reload is False and wet.immersed
    with pytest.raises(ValueError, match=r"reload=True: allowed False \(or None\) in an immersed channel"):
        ChannelParams(fluid_density=1000.0, fluid_viscosity=1e-3, reload=True)
    with pytest.raises(ValueError, match=r"radus=0\.003.*did you mean 'radius'"):
        ChannelParams.from_mapping({"radus": 3e-3})


@pytest.mark.parametrize("cls", [ChannelParams, HopperParams])
def test_example_file_reads_back_to_the_defaults(cls):
    """``python -m gransuspension example`` writes every parameter: read back,
    it is the default set (None entries left as comments stay None)."""
    text = cls().to_toml()
    data = tomllib.loads(text)
    assert data["scene"] == cls.scene
    assert cls.from_mapping(data["parameters"]) == cls()
    assert len([ln for ln in text.splitlines() if " = " in ln]) == len(cls.names()) + 1


def test_bad_file_is_refused_before_anything_is_written(tmp_path, capsys):
    """A misspelt parameter, a bad value, an unknown table or scene: exit
    status 2, a message naming it, and no results folder."""
    out = tmp_path / "out"
    cases = [
        ({**TINY, "fil_height": 0.1}, "channel", None, r"fil_height=0\.1.*did you mean 'fill_height'"),
        ({**TINY, "dt": "1 ms"}, "channel", None, r"dt='1 ms': allowed a finite number > 0 \[s\]"),
        (TINY, "silo", None, r"scene='silo': allowed \"channel\" or \"hopper\""),
        (TINY, "channel", {"t_stop": 1.0}, r"t_stop=.*allowed the \[run\] keys t_end, results"),
    ]
    for params, scene, run, message in cases:
        f = write_file(tmp_path / "bad.toml", params, scene, {**(run or {}), "results": str(out)})
        assert main(["run", str(f)]) == 2
        assert re.search(message, capsys.readouterr().err), message
        assert not out.exists()
    (tmp_path / "broken.toml").write_text("scene = channel\n")
    assert main(["run", str(tmp_path / "broken.toml")]) == 2
    assert "not readable as TOML" in capsys.readouterr().err


def test_dry_run_prints_the_resolved_parameters(tmp_path):
    """``--dry-run`` builds nothing and prints every resolved parameter."""
    f = write_file(tmp_path / "s.toml", {"dim": 3, "fill_height": 0.3}, run={"results": str(tmp_path / "r")})
    res = subprocess.run([sys.executable, "-m", "gransuspension", "run", str(f), "--dry-run"], capture_output=True,
                         text=True, check=True)  # fmt: skip
    assert "t_end = 10 s" in res.stdout  # t_rest + t_flow, the defaults
    assert "fluid_volume_factor = 1.0" in res.stdout and "mass_source = 'porosity'" in res.stdout
    assert not (tmp_path / "r").exists()


def test_a_file_run_is_the_scene_run_and_says_where_it_came_from(tmp_path):
    """Same parameters, same output: the drag series of a file's run is bit for
    bit the one of ``channel_scene`` with those parameters (same seed), and its
    results hold the whole resolved parameter set, the version and the commit."""
    out = tmp_path / "results"
    f = write_file(tmp_path / "tiny.toml", TINY, run={"results": str(out)})
    summary = run_scene_file(f, echo=None)
    sf = read_scene_file(f)
    ref = channel_scene(**TINY).run()
    drag = np.loadtxt(out / "drag.csv", delimiter=",", skiprows=1)
    assert drag.shape[0] == len(ref.t) == 100
    np.testing.assert_allclose(drag[:, 1:3], ref.drag, rtol=1e-9, atol=0)  # the CSV holds 10 digits
    assert summary["drag_mean"] == ref.summary["drag_mean"]
    params = json.loads((out / "parameters.json").read_text())
    saved = json.loads((out / "summary.json").read_text())
    for d in (params, saved):
        assert d["parameters"] == sf.parameters.as_dict() and d["parameters"]["fluid_volume_factor"] == 0.7
        assert d["version"] and d["commit"]
    assert saved["drag_mean"] == pytest.approx(ref.summary["drag_mean"], rel=1e-15)
