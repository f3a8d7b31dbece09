"""Bad inputs (issue 17), the second list: each refused up front with its own
exception type, a message naming the parameter and its value, and nothing
written (the output and checkpoint folders absent). Each case is small: well
under 2 s."""

from __future__ import annotations

import time

import numpy as np
import pytest

from gransuspension import Boundaries, Grains, GrainSolver
from gransuspension.fluid import Outlet, VelocityInlet
from gransuspension.scenes import channel_scene, fluid_box, hopper_scene
from gransuspension.simulation import Simulation
from gransuspension.validation import ValidationError, validate_parameters

G = (0.0, -9.81)


def grains(n=4, r=1e-3, **add):
    g = Grains(2)
    x = np.column_stack([0.005 + 3.0 * r * np.arange(n), np.full(n, 0.005)])
    g.add(x, r, **{"density": 2500.0, **add})
    return g


def add(**kw):
    """Grains.add with one argument replaced."""

    def case(out):
        args = {"positions": [[0.01, 0.01], [0.02, 0.01]], "radii": 1e-3, "density": 2500.0, **kw}
        Grains(2).add(**args)

    return case


def boxed(g, **solver):
    walls = Boundaries(2)
    walls.add_box((0.0, 0.0), (0.05, 0.05), friction=0.3)
    return GrainSolver(g, walls, gravity=G, friction=0.3, **solver)


def sim(g=None, **kw):
    def case(out):
        opts = {"output": out / "out", "checkpoint_dir": out / "ck", **kw}
        Simulation(boxed(grains() if g is None else g()), **opts)

    return case


def refused_after(setup, act):
    """A case whose refusal comes from a call on something built first.

    ``setup(out)`` builds it (a scene, a simulation: its own cost, JIT compilation
    included, is not the refusal's); ``act(built)`` is the refused call, the only
    part the test times.
    """

    def case(out, built):
        act(built)

    case.setup = setup
    return case


def run(t_end=0.01, dt=1e-3):
    return refused_after(
        lambda out: Simulation(boxed(grains()), output=out / "out", checkpoint_dir=out / "ck"),
        lambda s: s.run(t_end, dt),
    )


def coincident():
    g = grains()
    g.x[2] = g.x[1]
    return g


def crowd():
    """A loose lattice over the box, and forty grains piled within 0.2 mm: the
    total area fits, the pile does not."""
    g = Grains(2)
    i, j = np.divmod(np.arange(400), 20)
    g.add(np.column_stack([0.002 + 0.0024 * j, 0.002 + 0.0024 * i]), 5e-4, 2500.0)
    g.add(np.random.default_rng(0).uniform(0.0101, 0.0103, (40, 2)), 5e-4, 2500.0)
    return g


def million_in_a_box(out):
    """10^6 grains requested in a 1 cm box: refused at once, not after minutes."""
    g = Grains(2)
    g.add(np.random.default_rng(0).uniform(0.0, 0.01, (1_000_000, 2)), 1e-3, 2500.0)
    walls = Boundaries(2)
    walls.add_box((0.0, 0.0), (0.01, 0.01))
    Simulation(GrainSolver(g, walls, gravity=G), output=out / "out")


def under_a_file(name):
    def case(out):
        out.mkdir(parents=True, exist_ok=True)
        (out / "file").write_text("a regular file")
        Simulation(boxed(grains()), **{name: out / "file" / "sub"})

    return case


def solver(**kw):
    def case(out):
        GrainSolver(grains(), **{"gravity": G, **kw})

    return case


def fluid(**kw):
    def case(out):
        fluid_box([0.02, 0.02], 0.005, **{"density": 1000.0, "viscosity": 1e-3, "gravity": G, **kw})

    return case


def square_mesh(path, named=False):
    """A 2 cm square meshed by gmsh, written to ``path``; ``named``: with the
    physical groups ``walls`` (its sides) and ``fluid`` (its surface)."""
    import gmsh

    path.parent.mkdir(parents=True, exist_ok=True)
    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.add("square")
    gmsh.model.occ.addRectangle(0, 0, 0, 0.02, 0.02)
    gmsh.model.occ.synchronize()
    if named:
        gmsh.model.addPhysicalGroup(1, [1, 2, 3, 4], name="walls")
        gmsh.model.addPhysicalGroup(2, [1], name="fluid")
    gmsh.model.mesh.generate(2)
    gmsh.write(str(path))
    gmsh.finalize()
    return path


def mesh_without_groups(out):
    from gransuspension.fluid import read_mesh

    read_mesh(square_mesh(out / "plain.msh"))


def not_a_mesh(out):
    from gransuspension.fluid import read_mesh

    out.mkdir(parents=True, exist_ok=True)
    (out / "notes.msh").write_text("these are notes, not a mesh\n")
    read_mesh(out / "notes.msh")


def walls_from_groupless(out):
    Boundaries(2).add_gmsh(["walls"], source=square_mesh(out / "plain.msh"))


def walls(call):
    def case(out):
        b = Boundaries(2)
        call(b)

    return case


def fluid_bc(make):
    def case(out):
        make()

    return case


def walls_friction_unknown_group(out):
    source = square_mesh(out / "named.msh", named=True)
    Boundaries(2).add_gmsh(["walls"], source=source, friction={"wall": 0.3})  # "wall": a typo


def empty_step(out):
    Simulation(GrainSolver(Grains(2)), validate=False).step(1e-3)


def step_boolean(out):
    Simulation(boxed(grains()), output=out / "out").step(True)


def tables_under_a_file(out):
    from gransuspension.scenes import DragRun

    out.mkdir(parents=True, exist_ok=True)
    (out / "file").write_text("a regular file")
    DragRun(np.array([0.1]), np.zeros((1, 2)), None, np.array([3]), np.array([True])).write_tables(out / "file" / "t")


def scene_run(**kw):
    return refused_after(
        lambda out: channel_scene(width=0.06, fill_height=0.1, cylinder=False, t_rest=0.01, t_flow=0.01,
                                  output=out / "out"),
        lambda scene: scene.run(**kw),
    )  # fmt: skip


def channel(**kw):
    def case(out):
        channel_scene(**{"t_rest": 0.01, "t_flow": 0.01, "output": out / "out", **kw})

    return case


def hopper(**kw):
    def case(out):
        hopper_scene(**{"t_rest": 0.01, "t_flow": 0.01, "output": out / "out", **kw})

    return case


def scene_under_a_file(out):
    out.mkdir(parents=True, exist_ok=True)
    (out / "file").write_text("a regular file")
    channel_scene(t_rest=0.01, t_flow=0.01, output=out / "file" / "out")


def params(**kw):
    def case(out):
        validate_parameters(**kw)

    return case


VE = ValidationError
# (id, case(out), exception type, regex naming the parameter and the value, files the case made itself)
CASES = [
    # Grains.add: never a conversion from text, never numpy's own message
    ("radii numeric string", add(radii="0.003"), VE, r"radii='0\.003': allowed real numbers.*not read from text"),
    ("radii with a unit", add(radii="3 mm"), VE, r"radii='3 mm': allowed real numbers"),
    ("density numeric string", add(density="2500"), VE, r"density='2500': allowed real numbers"),
    ("positions string", add(positions="0.01 0.01"), VE, r"positions='0\.01 0\.01': allowed real numbers"),
    (
        "positions ragged",
        add(positions=[[0.01, 0.01], [0.02]]),
        VE,
        r"positions=\[\[0\.01, 0\.01\], \[0\.02\]\]: allowed",
    ),
    ("radii with None", add(radii=[1e-3, None]), VE, r"radii=\[0\.001, None\]: allowed real numbers"),
    ("radii boolean", add(radii=True), VE, r"radii=True: allowed real numbers.*booleans"),
    ("velocities string", add(velocities="0 0"), VE, r"velocities='0 0': allowed real numbers"),
    ("fixed string", add(fixed="yes"), VE, r"fixed='yes': allowed booleans"),
    ("fixed number 2", add(fixed=2), VE, r"fixed=2: allowed booleans"),
    ("material string", add(material="0"), VE, r"material='0': allowed integers"),
    ("material fraction", add(material=0.5), VE, r"material=0\.5: allowed integers"),
    ("inertia_factor string", add(inertia_factor="0.4"), VE, r"inertia_factor='0\.4': allowed real numbers"),
    # Simulation: the grains as a whole
    ("no grains", sim(g=lambda: Grains(2)), VE, r"grains=Grains\(2\) with 0 grains: allowed at least one grain"),
    (
        "coincident grains",
        sim(g=coincident),
        VE,
        r"grains\.x\[2\]=\[0\.008 +0\.005\]: allowed a position other than "
        r"grain 1's; grains 1 and 2 are at the same point",
    ),
    ("grains piled up", sim(g=crowd), VE, r"grain positions=\d+ grains in a cell of 0\.001 m: allowed at most"),
    (
        "million grains in 1 cm",
        million_in_a_box,
        VE,
        r"grains=1000000 grains of total area 3\.14 m\^2: allowed a "
        r"total grain area up to the domain's \(0\.0001 m\^2",
    ),
    # paths
    (
        "output under a file",
        under_a_file("output"),
        VE,
        r"output=.*file/sub: allowed a path under a folder; "
        r".*file' is a regular file",
        ["file"],
    ),
    (
        "checkpoint_dir under a file",
        under_a_file("checkpoint_dir"),
        VE,
        r"checkpoint_dir=.*file/sub: allowed a path "
        r"under a folder",
        ["file"],
    ),
    ("output not a path", sim(output=3), VE, r"output=3: allowed a path"),
    ("output_every string", sim(output_every="10"), VE, r"output_every=10: allowed an integer >= 0"),
    ("seed string", sim(seed="zero"), VE, r"seed=zero: allowed None or an integer >= 0"),
    # run
    ("t_end string", run(t_end="0.01"), ValueError, r"t_end='0\.01': allowed a time after the present one"),
    ("dt string", run(dt="1e-3"), ValueError, r"dt='1e-3': allowed a finite number > 0"),
    ("dt boolean", run(dt=True), ValueError, r"dt=True: allowed a finite number > 0 \[s\]"),
    ("min_porosity string", sim(min_porosity="0.05"), VE, r"min_porosity=0\.05: allowed a finite number"),
    # boundaries
    ("box corner string", walls(lambda b: b.add_box("0 0", (0.1, 0.1))), VE, r"lo='0 0': allowed real numbers"),
    (
        "plane normal string",
        walls(lambda b: b.add_plane("floor", (0, 0), "up")),
        VE,
        r"normal of plane 'floor'='up': allowed real numbers",
    ),
    (
        "boundary friction string",
        walls(lambda b: b.add_box((0, 0), (0.1, 0.1), friction="0.3")),
        VE,
        r"friction of boundary 'wall_xmin'='0\.3': allowed real numbers",
    ),
    (
        "boundary velocity string",
        walls(lambda b: (b.add_box((0, 0), (0.1, 0.1)), b.set_velocity("wall_xmin", "0 1"))),
        VE,
        r"velocity of boundary 'wall_xmin'='0 1': allowed real numbers",
    ),
    (
        "segment cells fractional",
        walls(lambda b: b.add_segments("s", [(0, 0), (1, 0)], [(0, 0.5)])),
        VE,
        r"cells of boundary 's'=\[\(0, 0\.5\)\]: allowed integers",
    ),
    (
        "inlet velocity string",
        fluid_bc(lambda: VelocityInlet("0.1")),
        VE,
        r"VelocityInlet velocity='0\.1': allowed real numbers",
    ),
    ("outlet pressure string", fluid_bc(lambda: Outlet("0")), VE, r"Outlet pressure='0': allowed a real number \[Pa\]"),
    # GrainSolver
    ("tolerance string", solver(tolerance="1e-6"), VE, r"tolerance='1e-6': allowed a real number \[m\]"),
    ("gravity string", solver(gravity="9.81"), VE, r"gravity='9\.81': allowed real numbers"),
    # fluid
    (
        "fluid density string",
        fluid(density="1000"),
        ValueError,
        r"density='1000': allowed a finite number > 0 \[kg/m\^3\]; numbers are not read from text",
    ),
    (
        "viscosity string",
        fluid(viscosity="1e-3"),
        ValueError,
        r"viscosity='1e-3': allowed a finite number > 0 \[Pa s\]; numbers are not read from text",
    ),
    (
        "mesh without groups",
        mesh_without_groups,
        VE,
        r"mesh=.*plain\.msh: allowed a mesh with a physical group of "
        r"its 2D cells; mesh file '.*plain\.msh' has no 2D physical group",
        ["plain.msh"],
    ),
    ("not a mesh", not_a_mesh, VE, r"mesh=.*notes\.msh: allowed a gmsh \.msh file; gmsh cannot read it", ["notes.msh"]),
    (
        "walls from a mesh without groups",
        walls_from_groupless,
        ValueError,
        r"names=\['walls'\]: allowed names of 1D physical groups of mesh file '.*plain\.msh': \[\]; "
        r"unknown physical group name\(s\)",
        ["plain.msh"],
    ),
    # scenes: before any mesh is built or file written
    (
        "scene radius string",
        channel(radius="0.003"),
        VE,
        r"radius='0\.003': allowed a finite number > 0 \[m\]; numbers are not read from text",
    ),
    ("scene density string", channel(density="2500"), VE, r"density='2500': allowed a finite number > 0 \[kg/m\^3\]"),
    ("scene V string", channel(V="0.064"), VE, r"V='0\.064': allowed a finite number >= 0 \[m/s\]"),
    (
        "scene n_grains beyond fill_height",
        channel(n_grains=100000, fill_height=0.3),
        VE,
        r"n_grains=100000: allowed at most \d+, the grains a column of fill_height=0\.3 m holds",
    ),
    (
        "scene radius in micrometres",
        channel(radius=3e-6),
        VE,
        r"radius=3e-06: allowed a radius for which the scene "
        r"holds at most 1e\+07 grains",
    ),
    ("scene cylinder string", channel(cylinder="no"), VE, r"cylinder='no': allowed True or False"),
    ("scene reload string", channel(reload="yes"), VE, r"reload='yes': allowed True, False or None"),
    (
        "scene output under a file",
        scene_under_a_file,
        VE,
        r"output=.*file/out: allowed a path under a folder",
        ["file"],
    ),
    (
        "scene mesh_path not .msh",
        channel(mesh_path="mesh.vtk"),
        VE,
        r"mesh_path='mesh\.vtk': allowed a path ending "
        r"in \.msh",
    ),
    ("scene output_every string", channel(output_every="5"), VE, r"output_every='5': allowed a finite integer"),
    (
        "scene fluid density string",
        channel(fluid_density="1000", fluid_viscosity=1e-3),
        VE,
        r"fluid_density='1000': allowed a finite number",
    ),
    (
        "hopper aperture string",
        hopper(aperture="0.03"),
        VE,
        r"aperture='0\.03': allowed a finite number >= 0\.012 and < 0\.1 \[m\]",
    ),
    ("hopper n_grains beyond fill_height", hopper(n_grains=10**6), VE, r"n_grains=1000000: allowed at most \d+"),
    (
        "fluid_box lengths string",
        fluid_bc(lambda: fluid_box("0.02 0.02", 0.005, density=1000.0, viscosity=1e-3)),
        VE,
        r"lengths='0\.02 0\.02': allowed real numbers",
    ),
    (
        "fluid_box cell_size string",
        fluid_bc(lambda: fluid_box([0.02, 0.02], "0.005", density=1000.0, viscosity=1e-3)),
        VE,
        r"cell_size='0\.005': allowed a finite number > 0 and <= 0\.02 \[m\]; numbers are not read from text",
    ),
    (
        "fluid_box cell_size beyond the box",
        fluid_bc(lambda: fluid_box([0.02, 0.01], 0.05, density=1000.0, viscosity=1e-3)),
        VE,
        r"cell_size=0\.05: allowed a finite number > 0 and <= 0\.02 \[m\]",
    ),
    (
        "fluid_box four lengths",
        fluid_bc(lambda: fluid_box([0.02] * 4, 0.005, density=1000.0, viscosity=1e-3)),
        VE,
        r"lengths=\[0\.02, 0\.02, 0\.02, 0\.02\]: allowed 2 \(2D\) or 3 \(3D\) side lengths \[m\]; got 4",
    ),
    (
        "fluid_box a side it does not have",
        fluid_bc(lambda: fluid_box([0.02, 0.02], 0.005, density=1000.0, viscosity=1e-3, sides={"front": None})),
        VE,
        r"sides=\{'front': None\}: allowed a dict of conditions by side name, from \['left', 'right', 'bottom', 'top'\]",
    ),
    ("fluid gravity string", fluid(gravity="9.81"), VE, r"gravity='9\.81': allowed real numbers"),
    (
        "walls friction of an unknown group",
        walls_friction_unknown_group,
        ValueError,
        r"friction=\{'wall': 0\.3\}: allowed a coefficient >= 0 \[-\] or a dict keyed by the groups read, "
        r"\['walls'\]; unknown keys: \['wall'\]",
        ["named.msh"],
    ),
    ("empty scene stepped", empty_step, ValueError, r"grains=Grains\(2\) with 0 grains: allowed at least one grain"),
    ("step of True seconds", step_boolean, ValueError, r"dt=True: allowed a finite number > 0"),
    ("run to t_end=True", run(t_end=True), ValueError, r"t_end=True: allowed a time after the present one"),
    ("tables under a file", tables_under_a_file, VE, r"directory=.*file/t: allowed a path under a folder", ["file"]),
    ("scene sample_every zero", scene_run(sample_every=0), VE, r"sample_every=0: allowed a finite integer >= 1"),
    ("scene run t_end string", scene_run(t_end="1"), VE, r"t_end='1': allowed a finite number \[s\]"),
    ("scene fluid_solver unknown", channel(fluid_solver="fast"), VE, r"fluid_solver='fast': allowed 'auto', 'lu'"),
    (
        "scene checkpoint_every fraction",
        channel(checkpoint_every=2.5),
        VE,
        r"checkpoint_every=2\.5: allowed an integer",
    ),
    ("Grains dim float", lambda out: Grains(2.0), VE, r"dim=2\.0: allowed 2 or 3 \(an int\)"),
    (
        "remove mask string",
        lambda out: grains().remove("all"),
        VE,
        r"mask=array\('all', dtype='<U3'\): allowed integers",
    ),
    (
        "boundaries not Boundaries",
        lambda out: Simulation(GrainSolver(grains(), Grains(2)), output=out / "out"),
        VE,
        r"boundaries=Grains: allowed a gransuspension\.Boundaries",
    ),
    ("log file name", sim(log="run.log"), VE, r"log='run\.log': allowed None, a logging\.Logger or a text stream"),
    ("handle_signals string", sim(handle_signals="no"), VE, r"handle_signals=no: allowed True or False"),
    (
        "fluid_volume_factor string",
        sim(fluid_volume_factor="0.7"),
        VE,
        r"fluid_volume_factor='0\.7': allowed a real number",
    ),
    (
        "callback not callable",
        lambda out: Simulation(boxed(grains()), output=out / "out").run(0.01, 1e-3, callback=3),
        VE,
        r"callback=3: allowed a callable callback\(simulation, info\)",
    ),
    (
        "extra_forces returning text",
        lambda out: Simulation(boxed(grains()), extra_forces=lambda s: "x").run(0.01, 1e-3),
        VE,
        r"extra_forces\(simulation\)='x': allowed real numbers \[N\]",
    ),
    (
        "boundary velocity function returning text",
        walls(lambda b: (b.add_box((0, 0), (0.1, 0.1)), b.set_velocity("wall_xmin", lambda t: "up"), b.velocity(0.0))),
        VE,
        r"velocity of boundary 'wall_xmin' at t=0 s='up': allowed real numbers",
    ),
    (
        "checkpoint path under a file",
        lambda out: (
            out.mkdir(parents=True, exist_ok=True),
            (out / "file").write_text("x"),
            Simulation(boxed(grains())).checkpoint(out / "file" / "c.gsck"),
        ),
        VE,
        r"path=.*file/c\.gsck: allowed a path under a folder",
        ["file"],
    ),
    ("scene dim float", channel(dim=2.0), VE, r"dim=2\.0: allowed 2 or 3"),
    # 0.512 m/s for 2 s carries 0.998 m of the column out, against 0.6 - 0.15 - 0.0381/2 = 0.431 m above the
    # cylinder: the largest t_flow is 0.431 / 0.512 + 0.1 / 2 = 0.892 s
    (
        "immersed channel drained past its cylinder",
        channel(fluid_density=1000.0, fluid_viscosity=1e-2, V=0.512, t_flow=2.0),
        VE,
        r"t_flow=2\.0: allowed at most 0\.892 s at V=0\.512 m/s without reloading; the bed carries 0\.998 m",
    ),
    # raw parameters
    ("parameters radius with a unit", params(radius="3 mm"), VE, r"radius='3 mm': allowed real numbers"),
    ("parameters gravity string", params(gravity="9.81", dim=2), VE, r"gravity='9\.81': allowed real numbers"),
    ("parameters lengths string", params(lengths="0.1 0.2"), VE, r"lengths='0\.1 0\.2': allowed real numbers"),
    ("parameters positions string", params(positions="0 0", dim=2), VE, r"positions='0 0': allowed real numbers"),
]


def test_at_least_forty_cases():
    assert len(CASES) >= 40


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_bad_input_is_refused_clearly_before_anything_is_written(tmp_path, case):
    _, build, kind, message, *made = case
    # what the refused call needs built beforehand (refused_after) is built
    # outside the timing: only the refusal itself is bounded
    setup = getattr(build, "setup", None)
    built = (setup(tmp_path),) if setup else ()
    # the refusal's own cost: CPU seconds of this process (the wall clock also
    # counts what other processes do on a shared machine)
    tic = time.process_time()
    with pytest.raises(kind, match=message):
        build(tmp_path, *built)
    assert time.process_time() - tic < 2.0
    written = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*"))
    assert written == sorted(made[0] if made else []), written


# ------------------------------------------------------------ no silent caps


def test_a_grain_with_more_partners_than_the_initial_buffer_keeps_them_all():
    """1000 small grains around a large one: all 1000 contacts (the buffer was 512)."""
    g = Grains(2)
    th = np.linspace(0.0, 2.0 * np.pi, 1000, endpoint=False)
    ring = np.column_stack([np.cos(th), np.sin(th)]) * 0.010011
    g.add(np.vstack([[0.0, 0.0], ring]), np.r_[0.01, np.full(1000, 1e-5)], 2500.0)
    c = GrainSolver(g, tolerance=1e-7).detect_contacts()
    assert np.count_nonzero(c.a == 0) == 1000
    assert np.all(np.isfinite(c.normal))


def test_coincident_grains_get_a_finite_normal_in_the_kernel():
    """Refused up front (CASES); the kernel itself still makes no NaN."""
    g = Grains(3)
    g.add([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]], 1e-3, 2500.0)
    c = GrainSolver(g).detect_contacts()
    assert len(c) == 1 and np.all(np.isfinite(c.normal)) and np.isclose(np.linalg.norm(c.normal), 1.0)


# ---------------------------------------------------------- summary.json


def test_summary_json_holds_null_not_nan(tmp_path):
    import json

    from gransuspension.scenes import DragRun

    run = DragRun(np.array([0.1, 0.2]), np.zeros((2, 2)), None, np.array([3, 3]), np.array([True, True]))
    run.summary = {"drag_mean": float("nan"), "Fr": np.float64(np.inf), "K": np.float64(0.7), "n": np.int64(3),
                   "scene": "channel"}  # fmt: skip
    run.write_tables(tmp_path)

    def refuse(name):
        raise ValueError(f"{name} in summary.json")

    data = json.loads((tmp_path / "summary.json").read_text(), parse_constant=refuse)
    assert data == {"drag_mean": None, "Fr": None, "K": 0.7, "n": 3, "scene": "channel"}
