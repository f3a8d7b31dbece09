"""Input validation (issue 6): bad inputs, each refused before any work with an
error that names the parameter, the value and what is allowed, and nothing
written to the output or checkpoint folders."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gransuspension import Boundaries, Grains, GrainSolver
from gransuspension.scenes import fluid_box
from gransuspension.simulation import Simulation
from gransuspension.validation import ValidationError, validate_mesh, validate_parameters

G = (0.0, -9.81)


def grains_2d(n=4, r=1e-3, density=2500.0, spacing=3.0, y=0.005):
    g = Grains(2)
    x = np.column_stack([0.005 + spacing * r * np.arange(n), np.full(n, y)])
    g.add(x, np.full(n, r), density=density)
    return g


def boxed(grains, gravity=G, **solver):
    walls = Boundaries(2)
    walls.add_box((0.0, 0.0), (0.05, 0.05), friction=0.3)
    return GrainSolver(grains, walls, gravity=gravity, friction=0.3, **solver)


def dry(out, **kw):
    return Simulation(boxed(grains_2d()), output=out / "out", checkpoint_dir=out / "ck", **kw)


def fluid(**kw):
    opts = {"density": 1000.0, "viscosity": 1e-3, "gravity": G, **kw}
    return fluid_box([0.02, 0.02], 0.005, **opts)


def immersed(out, grains=None, fl=None, **kw):
    g = grains if grains is not None else grains_2d(r=5e-4, spacing=4.0, y=0.01)
    return Simulation(GrainSolver(g, gravity=G), fl if fl is not None else fluid(), output=out / "out",
                      checkpoint_dir=out / "ck", **kw)  # fmt: skip


def nan_velocity(out):
    g = grains_2d()
    g.u[1] = (np.nan, 0.0)
    return Simulation(boxed(g), output=out / "out")


def outside_wall(out):
    g = grains_2d()
    g.x[2] = (0.06, 0.005)  # beyond wall_xmax at 0.05
    return Simulation(boxed(g), output=out / "out")


def overlap(out, **kw):
    g = grains_2d(spacing=1.5)  # centres 1.5 r apart: 50 % overlaps
    return Simulation(boxed(g, overlap_recovery=kw.pop("recovery", 0.0)), output=out / "out", **kw)


def existing_file(out):
    out.mkdir(parents=True, exist_ok=True)
    (out / "taken").write_text("not a folder")
    return Simulation(boxed(grains_2d()), output=out / "taken")


def run_with(dt, t_end=0.1, **kw):
    def case(out):
        sim = dry(out, **kw)
        sim.run(t_end, dt)

    return case


def grain_outside_mesh(out):
    g = Grains(2)
    g.add([[0.01, 0.01], [0.03, 0.01]], [5e-4, 5e-4], density=2500.0)  # the box is 0.02 wide
    return immersed(out, grains=g)


# (id, case(out) that should fail, exception type, regex of the message)
CASES = [
    (
        "radius in mm",
        lambda o: Simulation(boxed(grains_2d(r=3.0, spacing=3)), output=o / "out"),
        ValidationError,
        r"grains\.r\[\d\]=3: allowed a radius in \[1e-07, 0\.1\] m; did you mean 0\.003 m \(a value in mm\)\?",
    ),
    (
        "density in g/cm3",
        lambda o: Simulation(boxed(grains_2d(density=2.5)), output=o / "out"),
        ValidationError,
        r"grain density=2\.5: allowed a grain density in \[10, 25000\] kg/m\^3; did you mean 2500 kg/m\^3",
    ),
    (
        "density too high",
        lambda o: Simulation(boxed(grains_2d(density=2.5e6)), output=o / "out"),
        ValidationError,
        r"grain density=2\.5e\+06: .*denser than any material",
    ),
    (
        "gravity in cm/s2",
        lambda o: Simulation(boxed(grains_2d(), gravity=(0, -981.0)), output=o / "out"),
        ValidationError,
        r"gravity=\[ *0\. +-981\.\]: allowed an acceleration of at most 100 m/s\^2; did you mean \[0\.0, -9\.81\]",
    ),
    (
        "tolerance too large",
        lambda o: Simulation(boxed(grains_2d(), tolerance=1e-3), output=o / "out"),
        ValidationError,
        r"tolerance=0\.001: allowed a geometric tolerance up to 0\.2 r_min = 0\.0002 m",
    ),
    (
        "output_every negative",
        lambda o: dry(o, output_every=-1),
        ValidationError,
        r"output_every=-1: allowed an integer >= 0",
    ),
    (
        "grain_substeps zero",
        lambda o: dry(o, grain_substeps=0),
        ValidationError,
        r"grain_substeps=0: allowed an integer >= 1",
    ),
    (
        "checkpoint_every float",
        lambda o: dry(o, checkpoint_every=2.5),
        ValidationError,
        r"checkpoint_every=2\.5: allowed an integer >= 0",
    ),
    (
        "checkpoint_keep negative",
        lambda o: dry(o, checkpoint_keep=-1),
        ValidationError,
        r"checkpoint_keep=-1: allowed an integer >= 0",
    ),
    (
        "checkpoints without folder",
        lambda o: Simulation(boxed(grains_2d()), output=o / "out", checkpoint_every=5),
        ValidationError,
        r"checkpoint_dir=None: allowed a directory when checkpoint_every > 0",
    ),
    (
        "output is a file",
        existing_file,
        ValidationError,
        r"output=.*taken: allowed a directory \(an existing file is in the way\)",
    ),
    (
        "extra_forces not callable",
        lambda o: dry(o, extra_forces=3.0),
        ValidationError,
        r"extra_forces=3: allowed a callable",
    ),
    (
        "validate flag",
        lambda o: dry(o, validate="yes"),
        ValidationError,
        r"validate=yes: allowed True, False or 'strict'",
    ),
    (
        "min_porosity",
        lambda o: dry(o, min_porosity=1.5),
        ValidationError,
        r"min_porosity=1\.5: allowed a number in \(0, 1\)",
    ),
    ("NaN velocity", nan_velocity, ValidationError, r"grains\.u\[1\]=\[nan +0\.\]: allowed finite values"),
    (
        "grain outside a wall",
        outside_wall,
        ValidationError,
        r"grains\.x\[2\]=\[0\.06 +0\.005\]: allowed a position on the inner side of wall plane 'wall_xmax'",
    ),
    (
        "overlap with recovery",
        lambda o: overlap(o, recovery=0.5),
        ValidationError,
        r"grain positions=overlap 50%: allowed overlaps up to 5% of the smaller radius with overlap_recovery=0\.5.*grains \d and \d",
    ),
    (
        "overlap strict",
        lambda o: overlap(o, validate="strict"),
        ValidationError,
        r"grain positions=overlap 50%: allowed overlaps up to 5%",
    ),
    (
        "dt in ms",
        run_with(1.0, t_end=10.0),
        ValidationError,
        r"dt=1: allowed a time step in which grains move at most 20 radii; the grains would move up to 4\.91 m = 4905 radii .*did you mean dt=0\.001 s \(a value in ms\)\?",
    ),
    ("dt NaN", run_with(float("nan")), ValueError, r"dt=nan: allowed a finite number > 0 \[s\]"),
    (
        "t_end in the past",
        run_with(1e-3, t_end=-1.0),
        ValueError,
        r"t_end=-1\.0: allowed a time after the present one \(0 s\)",
    ),
    (
        "viscosity in mPa s",
        lambda o: immersed(o, fl=fluid(viscosity=1e5)),
        ValidationError,
        r"fluid viscosity=100000: allowed a dynamic viscosity in \[1e-07, 10000\] Pa s; did you mean 100 Pa s \(a value in mPa s = cP\)\?",
    ),
    (
        "fluid density in g/cm3",
        lambda o: immersed(o, fl=fluid(density=1e-3)),
        ValidationError,
        r"fluid density=0\.001: allowed a fluid density in \[0\.05, 25000\] kg/m\^3; did you mean 1 kg/m\^3",
    ),
    (
        "fluid gravity differs",
        lambda o: immersed(o, fl=fluid(gravity=None)),
        ValidationError,
        r"fluid gravity=\[0\. 0\.\]: allowed the grains' gravity \[0\.0, -9\.81\] m/s\^2",
    ),
    (
        "fluid without interaction",
        lambda o: immersed(o, fl=fluid(interaction=False)),
        ValidationError,
        r"fluid=FluidSolver: allowed a FluidSolver built with varying_porosity=True and interaction=True",
    ),
    (
        "grain outside the mesh",
        grain_outside_mesh,
        ValidationError,
        r"grains\.x\[1\]=\[0\.03 +0\.01\]: allowed a position inside the fluid mesh; 1 grain\(s\) are outside the fluid domain",
    ),
]


@pytest.mark.parametrize("build,kind,message", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_is_refused_before_any_output(tmp_path, build, kind, message):
    with pytest.raises(kind, match=message):
        build(tmp_path)
    # nothing written: no output folder, no checkpoint folder (the one test that
    # makes a file in the way wrote it itself)
    written = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*"))
    assert written in ([], ["taken"]), written


def test_several_problems_are_reported_together(tmp_path):
    g = grains_2d(density=2.5)
    with pytest.raises(ValidationError) as e:
        Simulation(boxed(g, gravity=(0, -981.0), tolerance=1e-3), output=tmp_path / "out")
    names = [p.parameter for p in e.value.problems]
    assert names == ["grain density", "gravity", "tolerance"]
    assert "3 problems" in str(e.value)


def test_raw_parameters_and_mesh_names():
    with pytest.raises(ValidationError, match=r"radius=3: allowed a radius .* did you mean 0\.003 m"):
        validate_parameters(radius=3.0, grain_density=2500.0)
    with pytest.raises(
        ValidationError,
        match=r"lengths=\[150\. +400\.\]: allowed side lengths up to 100 m; did you mean \[0\.15, 0\.4\] m",
    ):
        validate_parameters(lengths=[150.0, 400.0])  # the hopper's 0.15 m x 0.4 m in mm
    with pytest.raises(ValidationError, match=r"positions\[1\]=\[0\.05 +0\.01\]: allowed grains inside the domain"):
        validate_parameters(dim=2, lengths=[0.04, 0.06], radius=1e-3, positions=[[0.01, 0.01], [0.05, 0.01]])
    with pytest.raises(ValidationError, match=r"viscosity=0: allowed a finite number > 0 \[Pa s\]"):
        validate_parameters(viscosity=0.0)
    with pytest.raises(ValidationError, match=r"dt=0\.5: allowed a time step up to t_end=0\.1 s"):
        validate_parameters(dt=0.5, t_end=0.1)
    with pytest.raises(ValidationError, match=r"n_grains=2\.5: allowed an integer"):
        validate_parameters(n_grains=2.5)
    with pytest.raises(ValidationError, match=r"friction=.*allowed friction coefficients >= 0"):
        validate_parameters(friction=-0.1)
    warnings = validate_parameters(dim=2, radius=1e-3, grain_density=2500.0, fluid_density=1.2, viscosity=1.8e-5,
                                   gravity=[0, -9.81], dt=1e-3, t_end=1.0, tolerance=1e-6, friction=0.3,
                                   cell_size=3e-3, lengths=[0.05, 0.1], kernel="cell")  # fmt: skip
    assert len(warnings) == 1 and "cell_size" in warnings[0]  # a good scene, cells small for the cell kernel
    good = dict(dim=2, radius=1e-3, grain_density=2500.0, cell_size=3e-3, lengths=[0.05, 0.1])
    assert validate_parameters(**good) == []  # the smooth kernel (default) takes any cell size
    from gransuspension.scenes import box_walls

    class MeshData:  # what read_mesh returns: physical_groups by name
        physical_groups = {name: type("Group", (), {"dim": 1})() for name in box_walls(2)}

    assert validate_mesh(MeshData, ["left", "right"], dim=1) == []
    with pytest.raises(
        ValidationError,
        match=r"physical name=inlet: allowed one of the mesh's physical groups \['bottom', 'left', 'right', 'top'\]",
    ):
        validate_mesh(MeshData, ["left", "inlet"])
    with pytest.raises(ValidationError, match=r"mesh=.*nowhere\.msh: allowed an existing \.msh file"):
        validate_mesh(Path("/nowhere.msh"), ["left"])


def test_good_scene_passes_and_warns(tmp_path, caplog):
    import logging

    g = grains_2d()
    g.x[0] = (0.005, 0.1)  # above the hopper's walls: only a warning
    walls = Boundaries(2)
    walls.add_segments("floor", [[0.0, 0.0], [0.05, 0.0]], [[0, 1]])
    with caplog.at_level(logging.WARNING, logger="gransuspension"):
        sim = Simulation(GrainSolver(g, walls, gravity=G), output=tmp_path / "out")
    assert any("bounding box" in w for w in sim.warnings)
    assert "bounding box" in caplog.text
