"""The NSCD grain solver against cases whose answer the physics fixes."""

import copy
import math
from pathlib import Path

import numpy as np
import pytest

from gransuspension import Boundaries, GrainSolver, Grains
from gransuspension.grains import nscd
from gransuspension.grains.boundaries import KIND_GRAIN
from gransuspension.grains.anderson import REGION_BELOW, working_margin, working_set
from gransuspension.validation import ValidationError

G = 9.81


def unit(dim, axis):
    e = np.zeros(dim)
    e[axis] = 1.0
    return e


# ---------------------------------------------------------------- impacts
@pytest.mark.parametrize("dim", [2, 3])
def test_head_on_impact_is_perfectly_inelastic_and_conserves_momentum(dim):
    """Two grains of different mass collide head on: after the contact they
    move together (U_N+ = 0, Eq. 4) with the centre-of-mass velocity."""
    g = Grains(dim)
    r1, r2 = 1e-3, 1.5e-3
    g.add(np.zeros(dim), r1, 2500, unit(dim, 0) * 0.8)
    g.add(unit(dim, 0) * (r1 + r2 + 5e-5), r2, 1200, -unit(dim, 0) * 0.3)
    p0 = g.momentum()
    s = GrainSolver(g, tolerance=1e-12)
    for _ in range(20):
        s.step(1e-4)
    vcm = p0 / g.m.sum()
    np.testing.assert_allclose(g.momentum(), p0, rtol=0, atol=1e-15 * np.abs(p0).max())
    np.testing.assert_allclose(g.u[0], vcm, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(g.u[1], vcm, rtol=1e-12, atol=1e-15)
    # touching, not overlapping beyond the tolerance
    gap = np.linalg.norm(g.x[1] - g.x[0]) - r1 - r2
    assert -1e-12 < gap < 1e-9


@pytest.mark.parametrize("dim", [2, 3])
def test_oblique_impact_keeps_tangential_velocity_without_friction(dim):
    g = Grains(dim)
    g.add(np.zeros(dim), 1e-3, 2500, unit(dim, 0) * 1.0 + unit(dim, 1) * 0.4)
    g.add(unit(dim, 0) * 2.0e-3, 1e-3, 2500)  # touching: the first step resolves it
    s = GrainSolver(g, tolerance=1e-12)
    assert not s.rotations
    s.step(1e-4)
    # normal along x at contact: y velocity untouched, x velocities equal
    assert g.u[0, 1] == pytest.approx(0.4, rel=1e-12)
    assert g.u[1, 1] == 0.0
    assert g.u[0, 0] == pytest.approx(g.u[1, 0], rel=1e-12)


# -------------------------------------------------------------- at rest
@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("wall", ["plane", "mesh"])
def test_grain_at_rest_on_a_wall(dim, wall):
    """No drift over many steps; the impulse per step is the weight times dt."""
    b = Boundaries(dim)
    up = unit(dim, dim - 1)
    if wall == "plane":
        b.add_plane("floor", np.zeros(dim), up, friction=0.3)
    elif dim == 2:
        b.add_segments("floor", [[-1, 0], [0.3, 0], [1, 0]], [[0, 1], [1, 2]], friction=0.3)
    else:
        b.add_triangles("floor", [[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], [[0, 1, 2], [0, 2, 3]], friction=0.3)
    g = Grains(dim)
    r = 1e-3
    x0 = np.full(dim, 0.0123)
    x0[-1] = r
    g.add(x0, r, 2500)
    zeta = 1e-9
    s = GrainSolver(g, b, gravity=-G * up, tolerance=zeta)
    dt = 1e-3
    for _ in range(500):
        rep = s.step(dt)
        weight_impulse = g.m[0] * G * dt
        # round-off only: the mesh normal is exact to ~1e-14
        np.testing.assert_allclose(b.impulse("floor"), -weight_impulse * up, rtol=1e-12, atol=1e-12 * weight_impulse)
    assert rep.converged and rep.active == 1
    assert np.abs(g.x[0] - x0).max() < zeta
    np.testing.assert_allclose(b.force("floor"), -g.m[0] * G * up, rtol=1e-12, atol=1e-12 * g.m[0] * G)


# ---------------------------------------------------------------- incline
def incline(dim, angle, mu, rotations, n_steps=200, dt=1e-3):
    """A grain starting at rest on a plane tilted by ``angle``; returns its
    velocity along the slope, its spin times r, and the elapsed time."""
    n = np.array([-math.sin(angle), math.cos(angle)] + [0.0] * (dim - 2))
    tangent = np.array([math.cos(angle), math.sin(angle)] + [0.0] * (dim - 2))
    b = Boundaries(dim)
    b.add_plane("slope", np.zeros(dim), n, friction=mu)
    g = Grains(dim)
    r = 2e-3
    g.add(r * n, r, 2500)
    s = GrainSolver(g, b, gravity=-G * unit(dim, 1), tolerance=1e-12, rotations=rotations)
    for _ in range(n_steps):
        s.step(dt)
    v_down = -g.u[0] @ tangent
    spin = g.omega[0] if dim == 2 else g.omega[0][2]
    # height above the plane stays r: the grain neither sinks nor jumps
    assert (g.x[0] @ n) == pytest.approx(r, abs=1e-10)
    return v_down, spin * r, n_steps * dt


@pytest.mark.parametrize("dim", [2, 3])
def test_incline_sticks_below_the_friction_threshold(dim):
    angle = math.radians(20)  # tan = 0.364
    v, _, _ = incline(dim, angle, mu=0.4, rotations=False)
    assert abs(v) < 1e-12


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("rotations", [False, True])
def test_incline_slides_with_the_coulomb_acceleration(dim, rotations):
    """mu below tan(angle) (and, rolling, below a tan/(1+a)): a = g (sin - mu cos)."""
    angle, mu = math.radians(30), 0.1
    v, spin_r, t = incline(dim, angle, mu, rotations)
    assert v / t == pytest.approx(G * (math.sin(angle) - mu * math.cos(angle)), rel=1e-10)
    if rotations:
        # friction spins the grain up: d(omega r)/dt = mu g cos / a  (a = 2/5)
        assert spin_r / t == pytest.approx(mu * G * math.cos(angle) / 0.4, rel=1e-10)


@pytest.mark.parametrize("dim", [2, 3])
def test_incline_rolls_without_slipping_with_rotations(dim):
    """With rotations and enough friction the grain rolls: a = g sin / (1 + a)."""
    angle, mu = math.radians(30), 0.5
    v, spin_r, t = incline(dim, angle, mu, rotations=True)
    assert v / t == pytest.approx(G * math.sin(angle) / 1.4, rel=1e-10)
    assert spin_r == pytest.approx(v, rel=1e-10)


# ------------------------------------------------------------ convergence
def column_of_grains(dim, n_side=6, n_layers=12, seed=1):
    rng = np.random.default_rng(seed)
    r = 1e-3
    idx = np.stack(np.meshgrid(*[np.arange(n_side)] * (dim - 1), np.arange(n_layers), indexing="ij"), -1).reshape(
        -1, dim
    )
    x = (idx + 0.5) * 2.1 * r
    x[:, :-1] += rng.uniform(-0.02, 0.02, (len(x), dim - 1)) * r
    g = Grains(dim)
    g.add(x, rng.uniform(0.95, 1.0, len(x)) * r, 2500)
    b = Boundaries(dim)
    hi = np.full(dim, n_side * 2.1 * r)
    hi[-1] = 3 * n_layers * 2.1 * r
    b.add_box(np.zeros(dim), hi, friction=0.2)
    return g, b


@pytest.mark.parametrize("dim", [2, 3])
def test_residual_overlap_below_the_tolerance_and_shrinking_with_it(dim):
    """In a settled packing, with overlaps pushed out (overlap_recovery=1), the
    overlap left after a converged step is below zeta, and falls with it (measured: 0.5-0.97 zeta at zeta = 1e-6 and
    1e-8 m, 2D and 3D). Convergence ends on a sweep that changed no contact by
    more than zeta, so the linearised gap at the end of the step is within
    zeta of zero. (In a collapsing packing the constant local frame of Eq. 10
    adds an overlap ~ (v_t dt)^2 / (r_a + r_b) that no tolerance removes.)"""
    overlaps = []
    for zeta in (1e-6, 1e-8):
        g, b = column_of_grains(dim, n_side=6 if dim == 2 else 4, n_layers=12 if dim == 2 else 8)
        s = GrainSolver(
            g, b, gravity=-G * unit(dim, dim - 1), friction=0.3, tolerance=1e-7, max_sweeps=100000, overlap_recovery=1.0
        )
        for _ in range(200):  # settle
            s.step(1e-3)
        s.tolerance = zeta
        for _ in range(5):
            s.step(1e-3)
        worst = 0.0
        for _ in range(30):
            rep = s.step(1e-3)
            assert rep.converged and rep.splits == 0
            worst = max(worst, rep.max_overlap)
        assert rep.active > len(g)  # a real packing carries the load
        assert worst < zeta
        overlaps.append(worst)
    assert overlaps[1] < overlaps[0] / 10


def test_splitting_triggers_and_stops_at_the_maximum():
    g, b = column_of_grains(2)
    s = GrainSolver(g, b, gravity=(0, -G), friction=0.3, tolerance=1e-12, max_sweeps=1, max_splits=3)
    for _ in range(5):
        rep = s.step(1e-3)
    assert rep.splits == 3 and not rep.converged
    # a step that converges does not split
    s = GrainSolver(g, b, gravity=(0, -G), friction=0.3, tolerance=1e-6, max_sweeps=10000, max_splits=3)
    rep = s.step(1e-3)
    assert rep.converged and rep.splits == 0


def test_splitting_recovers_convergence():
    """A budget too small for the whole step is enough for its halves."""
    g, b = column_of_grains(2, n_layers=6)
    s = GrainSolver(g, b, gravity=(0, -G), friction=0.0, tolerance=1e-7, max_sweeps=3000, max_splits=6)
    for _ in range(20):
        s.step(1e-3)  # settle
    s.max_sweeps = 2
    reps = [s.step(1e-3) for _ in range(3)]
    assert any(r.splits > 0 for r in reps)
    assert all(r.splits <= 6 for r in reps)


# --------------------------------------------------------- gmsh boundaries
def _box_obstacle_mesh(path, size=0.02):
    """A 3D cube obstacle [0, size]^3 with physical surface 'obstacle'."""
    import gmsh

    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.add("cube")
    gmsh.model.occ.addBox(0, 0, 0, size, size, size)
    gmsh.model.occ.synchronize()
    surfaces = [t for _, t in gmsh.model.getEntities(2)]
    gmsh.model.addPhysicalGroup(2, surfaces, name="obstacle")
    gmsh.model.addPhysicalGroup(3, [1], name="solid")
    gmsh.option.setNumber("Mesh.MeshSizeMax", size / 3)
    gmsh.model.mesh.generate(2)
    gmsh.write(str(path))
    gmsh.finalize()


@pytest.mark.parametrize(
    "target,out,kind",
    [((0.0123, 0.0117, 0.02), (0, 0, 1), 4), ((0.0123, 0.02, 0.02), (0, 1, 1), 2), ((0.02, 0.02, 0.02), (1, 1, 1), 3)],
    ids=["face", "edge", "vertex"],
)
def test_grain_is_stopped_by_each_kind_of_mesh_entity(tmp_path, target, out, kind):
    """A grain thrown at a face, an edge and a corner of a meshed cube stops
    at contact: gap zero within the tolerance, along the entity's normal."""
    path = tmp_path / "cube.msh"
    _box_obstacle_mesh(path)
    b = Boundaries(3)
    b.add_gmsh("obstacle", source=path)
    target = np.array(target)  # away from the mesh nodes of edges and faces
    out = np.array(out, dtype=float) / np.linalg.norm(out)
    r = 1e-3
    g = Grains(3)
    g.add(target + out * (r + 2e-4), r, 2500, -out * 0.5)
    zeta = 1e-10
    s = GrainSolver(g, b, tolerance=zeta)
    kinds = set()
    for _ in range(10):
        s.step(1e-3)
        kinds |= set(s.contacts.kind[s.contacts.pn > 0].tolist())
    assert kinds == {kind}
    np.testing.assert_allclose(g.u[0], 0.0, atol=1e-12)
    dist = np.linalg.norm(g.x[0] - target)
    assert dist == pytest.approx(r, abs=zeta)


def test_gmsh_2d_segments_and_vertex(tmp_path):
    import gmsh

    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.add("sq")
    gmsh.model.occ.addRectangle(0, 0, 0, 0.02, 0.02)
    gmsh.model.occ.synchronize()
    gmsh.model.addPhysicalGroup(1, [t for _, t in gmsh.model.getEntities(1)], name="block")
    gmsh.model.addPhysicalGroup(2, [1], name="inside")
    gmsh.model.mesh.generate(1)
    b = Boundaries(2)
    b.add_gmsh(["block"])  # the live model
    gmsh.finalize()
    r = 1e-3
    for target, out, kind in (((0.0123, 0.02), (0, 1), 2), ((0.02, 0.02), (1, 1), 3)):
        g = Grains(2)
        out = np.array(out, dtype=float) / np.linalg.norm(out)
        g.add(np.array(target) + out * 1.2 * r, r, 2500, -out)
        s = GrainSolver(g, b, tolerance=1e-10)
        kinds = set()
        for _ in range(5):
            s.step(1e-3)
            kinds |= set(s.contacts.kind[s.contacts.pn > 0].tolist())
        assert kinds == {kind}
        np.testing.assert_allclose(g.u[0], 0.0, atol=1e-12)
        assert np.linalg.norm(g.x[0] - target) == pytest.approx(r, abs=1e-10)


@pytest.mark.parametrize("dim", [2, 3])
def test_moving_boundary_drags_and_pushes_grains(dim):
    up = unit(dim, dim - 1)
    belt = 0.2 * unit(dim, 0)
    b = Boundaries(dim)
    b.add_plane("belt", np.zeros(dim), up, friction=0.5)
    b.set_velocity("belt", belt)
    g = Grains(dim)
    r = 1e-3
    g.add(r * up, r, 2500)
    s = GrainSolver(g, b, gravity=-G * up, tolerance=1e-12, rotations=False)
    dt = 1e-3
    for _ in range(100):
        s.step(dt)
    # friction mu g accelerates the grain up to the belt's speed, then it sticks
    np.testing.assert_allclose(g.u[0], belt, atol=1e-12)
    # a floor moving up lifts the grain at its speed
    b2 = Boundaries(dim)
    b2.add_plane("lift", np.zeros(dim), up)
    b2.set_velocity("lift", lambda t: 0.05 * up)
    g2 = Grains(dim)
    g2.add(r * up, r, 2500)
    s2 = GrainSolver(g2, b2, gravity=-G * up, tolerance=1e-12)
    for _ in range(50):
        s2.step(dt)
    np.testing.assert_allclose(g2.u[0], 0.05 * up, atol=1e-12)
    assert g2.x[0] @ up == pytest.approx(r + 50 * dt * 0.05, abs=1e-10)


def test_fixed_grains_move_at_their_velocity_and_push():
    g = Grains(2)
    r = 1e-3
    g.add([[0.0, 0.0]], r, 2500, [[0.1, 0.0]], fixed=True)
    g.add([[2.2 * r, 0.0]], r, 2500)
    s = GrainSolver(g, tolerance=1e-12)
    for _ in range(10):
        s.step(1e-3)
    assert g.x[0, 0] == pytest.approx(10 * 1e-3 * 0.1, rel=1e-12)
    np.testing.assert_allclose(g.u[1], [0.1, 0.0], atol=1e-12)
    np.testing.assert_allclose(g.u[0], [0.1, 0.0], atol=0)


def test_add_and_remove_keep_the_warm_start():
    """Counted with the queue Gauss-Seidel, whose cost follows the distance
    from the warm start (the Anderson solver's cold start costs only a few
    times its warm one, so the ratio would say little about the warm start)."""
    g, b = column_of_grains(2, n_layers=6)
    s = GrainSolver(g, b, gravity=(0, -G), friction=0.3, tolerance=1e-7, max_sweeps=100000, solver="queue")
    for _ in range(40):
        rep = s.step(1e-3)
    warm = s.step(1e-3).solves
    # removing a grain at the top and adding one far above keeps the rest warm
    top = int(np.argmax(g.x[:, 1]))
    g.remove(np.arange(g.n) == top)
    g.add([[5e-3, 0.1]], 1e-3, 2500)
    rep = s.step(1e-3)
    cold = GrainSolver(g, b, gravity=(0, -G), friction=0.3, tolerance=1e-7, max_sweeps=100000, solver="queue").step(
        1e-3
    )
    assert rep.solves < 0.5 * cold.solves
    assert warm < 0.5 * cold.solves


def test_substeps_when_grains_move_fast():
    g = Grains(2)
    g.add([[0.0, 0.0]], 1e-3, 2500, [[2.0, 0.0]])
    walls = Boundaries(2)
    walls.add_plane("far", (1.0, 0.0), (-1.0, 0.0))
    s = GrainSolver(g, walls, max_displacement=0.25)
    rep = s.step(1e-3)  # 2 mm per step = 2 radii, relative to the wall
    assert rep.substeps == math.ceil(2.0e-3 / (0.25e-3))


def test_no_substeps_for_a_cloud_moving_as_a_whole():
    """Without boundaries only relative motion makes contacts (Galilean
    invariance): grains all moving at 2 m/s need no sub-steps; their spread of
    velocities (+-0.5 m/s) does."""
    g = Grains(2)
    g.add([[0.0, 0.0], [0.01, 0.0]], 1e-3, 2500, [[2.0, 0.0], [2.0, 0.0]])
    assert GrainSolver(g, max_displacement=0.25).step(1e-3).substeps == 1
    g.u[:] = [[2.5, 0.0], [1.5, 0.0]]
    assert GrainSolver(g, max_displacement=0.25).step(1e-3).substeps == math.ceil(0.5e-3 / 0.25e-3)


# ------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"radii": 0.0}, "radii"),
        ({"radii": -1e-3}, "radii"),
        ({"density": 0.0}, "density"),
        ({"density": -5.0}, "density"),
        ({"positions": [[np.nan, 0.0]]}, "positions"),
    ],
)
def test_bad_grain_input(kwargs, match):
    args = {"positions": [[0.0, 0.0]], "radii": 1e-3, "density": 2500}
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        Grains(2).add(**args)


def test_bad_solver_and_boundary_input(tmp_path):
    g = Grains(2)
    g.add([[0.0, 0.0]], 1e-3, 2500)
    with pytest.raises(ValueError, match="friction"):
        GrainSolver(g, friction=-0.1)
    b = Boundaries(2)
    with pytest.raises(ValueError, match="friction"):
        b.add_plane("floor", (0, 0), (0, 1), friction=-0.2)
    s = GrainSolver(g)
    for dt in (0.0, -1e-3, float("nan")):
        with pytest.raises(ValueError, match="dt"):
            s.step(dt)
    with pytest.raises(ValueError, match="tolerance"):
        GrainSolver(g, tolerance=0)
    # unknown physical group name, with the names that exist
    import gmsh

    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.add("sq")
    gmsh.model.occ.addRectangle(0, 0, 0, 1, 1)
    gmsh.model.occ.synchronize()
    gmsh.model.addPhysicalGroup(1, [1, 2, 3, 4], name="walls")
    gmsh.model.mesh.generate(1)
    gmsh.write(str(tmp_path / "sq.msh"))
    gmsh.finalize()
    with pytest.raises(
        ValueError,
        match=r"names=\['cylinder'\]: allowed names of 1D physical groups of mesh file .*sq\.msh': \['walls'\]; unknown",
    ):
        Boundaries(2).add_gmsh(["walls", "cylinder"], source=tmp_path / "sq.msh")
    assert b.names == []  # nothing half-added


@pytest.mark.parametrize("recovery", [1.0, 0.5, 0.0])
def test_overlap_recovery_pushes_out_the_given_fraction(recovery):
    """Two grains overlapping by d at rest: the normal law max(0, U_N - f d/dt)
    separates them by f |d| in one step (f = overlap_recovery), momentum kept."""
    g = Grains(2)
    d = 1e-5
    g.add([[0.0, 0.0], [2e-3 - d, 0.0]], 1e-3, 2500)
    s = GrainSolver(g, tolerance=1e-14, overlap_recovery=recovery, overlap_limit=float("inf"))
    s.step(1e-3)
    gap = np.linalg.norm(g.x[1] - g.x[0]) - 2e-3
    assert gap == pytest.approx(-(1 - recovery) * d, abs=1e-15)
    np.testing.assert_allclose(g.momentum(), 0.0, atol=1e-18)
    with pytest.raises(ValueError, match="overlap_recovery"):
        GrainSolver(g, overlap_recovery=1.5)


def test_overlap_limit_pushes_back_by_at_most_zeta_per_step():
    """Two grains overlapping by d = 100 zeta at rest, no gravity: the first
    step takes back exactly zeta of the overlap, and the pair never separates
    faster than zeta/dt (the push-out speed is bounded by the solver's own
    velocity tolerance: NSCD keeps separating velocities, so the pair goes on
    apart at that speed, kinetic energy at most mu (zeta/dt)^2 / 2);
    momentum kept."""
    g = Grains(2)
    d, zeta, dt = 1e-5, 1e-7, 1e-3
    g.add([[0.0, 0.0], [2e-3 - d, 0.0]], 1e-3, 2500)
    s = GrainSolver(g, tolerance=zeta)
    assert s.overlap_limit == pytest.approx(5 * zeta)

    def gap():
        return np.linalg.norm(g.x[1] - g.x[0]) - 2e-3

    s.step(dt)
    assert gap() == pytest.approx(-(d - zeta), abs=1e-15)
    for _ in range(120):  # past the limit: 95 steps at zeta a step
        s.step(dt)
        assert np.linalg.norm(g.u[1] - g.u[0]) == pytest.approx(zeta / dt, rel=1e-9)
    assert gap() == pytest.approx(-d + 121 * zeta, abs=1e-13)
    np.testing.assert_allclose(g.momentum(), 0.0, atol=1e-18)
    with pytest.raises(ValueError, match="overlap_limit"):
        GrainSolver(g, overlap_limit=-1.0)


@pytest.mark.parametrize(
    "call,match",
    [
        (
            lambda: Boundaries(2).add_plane("floor", (0, 0), (0, 1), friction=-0.2),
            r"friction of boundary 'floor'=-0\.2: allowed a Coulomb coefficient >= 0 \[-\]",
        ),
        (
            lambda: Boundaries(2).add_plane("floor", (0, 0), (0, 0)),
            r"normal of plane 'floor'=\(0, 0\): allowed 2 finite numbers, not all zero",
        ),
        (
            lambda: Boundaries(2).add_box((0, 0), (0.1, -0.1)),
            r"hi=\[0\.1, -0\.1\]: allowed 2 finite numbers, each > lo=\[0\.0, 0\.0\] \[m\]",
        ),
        (lambda: Boundaries(4), r"dim=4: allowed 2 or 3"),
        (
            lambda: Boundaries(3).add_segments("s", [[0, 0, 0], [1, 0, 0]], [[0, 1]]),
            r"dim=3: allowed 2 for add_segments; use add_triangles in 3D",
        ),
        (
            lambda: Boundaries(2).add_segments("s", [[0, 0], [1, 0]], [[0, 2]]),
            r"cells of boundary 's'=.*: allowed indices in \[0, 2\) \(into points\)",
        ),
        (lambda: GrainSolver(_one_grain(), tolerance=0), r"tolerance=0\.0: allowed a length > 0 \[m\]"),
        (lambda: GrainSolver(_one_grain(), tolerance=-1e-6), r"tolerance=-1e-06: allowed a length > 0 \[m\]"),
        (lambda: GrainSolver(_one_grain(), max_sweeps=0), r"max_sweeps=0: allowed an integer >= 1"),
        (
            lambda: GrainSolver(_one_grain(), solver="fast"),
            r"solver='fast': allowed one of \('anderson', 'queue', 'apgd'\)",
        ),
        (
            lambda: GrainSolver(_one_grain(), friction=[[0.1, 0.2], [0.3, 0.1]]),
            r"friction=\[\[0\.1, 0\.2\], \[0\.3, 0\.1\]\]: allowed a symmetric",
        ),
        (
            lambda: GrainSolver(_one_grain(), Boundaries(3)),
            r"boundaries='Boundaries\(3\)': allowed boundaries of the "
            r"grains' dimension, 2",
        ),
        (lambda: GrainSolver(_one_grain()).step(0.0), r"dt=0\.0: allowed a finite number > 0 \[s\]"),
        (
            lambda: GrainSolver(_one_grain()).step(1e-3, forces=np.zeros((2, 2))),
            r"forces=array\([\s\S]*\): allowed real numbers of shape \(1, 2\) \[N\]; got shape \(2, 2\)",
        ),
        (
            lambda: Grains(2).add([[0.0, 0.0], [1.0, 0.0]], [1e-3, -1e-3], 2500),
            r"radii\[1\]=-0\.001: allowed a finite radius > 0 \[m\]",
        ),
        (
            lambda: Grains(2).add([[0.0, 0.0]], 1e-3, 0.0),
            r"density\[0\]=0\.0: allowed a finite density > 0 \[kg/m\^3\]",
        ),
        (
            lambda: Grains(2).add([[0.0, 0.0]], [1e-3, 2e-3], 2500),
            r"radii=\[0\.001, 0\.002\]: allowed one value or one per grain, shape \(1,\); got shape \(2,\)",
        ),
        (
            lambda: Grains(2).add([[0.0, np.inf]], 1e-3, 2500),
            r"positions\[0\]=\[0\.0, inf\]: allowed finite numbers \[m\]",
        ),
        (lambda: Grains(2).add([[0.0, 0.0]], 1e-3, 2500, material=-1), r"material\[0\]=-1: allowed an integer >= 0"),
        (
            lambda: Grains(2).add([[0.0, 0.0]], 1e-3, 2500, inertia_factor=1.5),
            r"inertia_factor\[0\]=1\.5: allowed a number in \(0, 1\]",
        ),
        (lambda: _one_grain().remove([3]), r"mask=.*: allowed booleans of shape \(1,\) or grain indices in \[-1, 1\)"),
    ],
)
def test_a_bad_argument_is_refused_naming_the_parameter_and_value(call, match):
    """Every layer refuses a bad argument through gransuspension.validation: a
    ValidationError (a ValueError) naming the parameter, its value and what is
    allowed, with its unit."""
    with pytest.raises(ValidationError, match=r"^invalid input: " + match):
        call()


def _one_grain():
    g = Grains(2)
    g.add([[0.0, 0.0]], 1e-3, 2500)
    return g


# ------------------------------------------------------------ contact solvers
DATA = Path(__file__).parent / "data"


def test_anderson_meets_eq15_in_fewer_solves_on_a_flowing_state():
    """A contact problem captured in the flowing 2D channel (1,738 disks,
    4,676 contacts, zeta = 1e-6 m, dt = 1 ms; benchmarks/flow_states.py):
    both solvers converge, the Anderson solver in fewer single-contact solves
    than the queue Gauss-Seidel (measured: 80 against 248 sweeps, 0.32), and
    its answer passes the test of Eq. 15: one more plain sweep changes no
    contact by more than zeta."""
    st = np.load(DATA / "channel2d_flowing.npz")
    C, ends, G, zh = st["C"], st["ends"], st["G"], float(st["zh"])
    m = len(C)
    Cq, Gq = C.copy(), G.copy()
    queue, ok_q = nscd.solve_contacts(Cq, ends, Gq, zh, 2000 * m, True, nscd.SWEEP_ABOVE, nscd.QUEUE_BELOW[2])
    Ca, Ga = C.copy(), G.copy()
    anderson, ok_a = nscd.solve_contacts_anderson(Ca, ends, Ga, zh, 2000 * m, queue_below=nscd.QUEUE_BELOW[2])
    assert ok_q and ok_a
    assert anderson < 0.5 * queue
    adj = nscd.contact_adjacency(ends, Ga, 2)
    solves, ok, off = nscd.gauss_seidel(
        Ca, ends, Ga, zh, m, True, 2.0, 0.0, *adj, np.arange(m, dtype=np.int32), np.empty(m, dtype=np.int32)
    )
    assert ok and off == 0 and solves == m


def test_the_region_meets_eq15_in_fewer_solves_on_a_flowing_3d_state():
    """A contact problem captured in the flowing 3D channel (6,651 spheres,
    33,358 contacts, zeta = 1e-6 m, dt = 1 ms; benchmarks/flow_states.py,
    stored in single precision: a problem of its own, as valid): the Anderson
    solver with its region (the contacts still off the tolerance; an option,
    not the default) converges in fewer solves than over every contact to
    the end (the default; measured: 88 against 122 sweeps), both in far
    fewer than the queue (402), and its answer passes the test of Eq. 15 over
    every contact."""
    st = np.load(DATA / "channel3d_flowing.npz")
    C, ends, G, zh = st["C"].astype(float), st["ends"], st["G"].astype(float), float(st["zh"])
    m = len(C)
    runs = {}
    for name, kw in (("region", {"region_below": REGION_BELOW}), ("everywhere", {})):
        Ck, Gk = C.copy(), G.copy()
        solves, ok = nscd.solve_contacts_anderson(Ck, ends, Gk, zh, 2000 * m, queue_below=nscd.QUEUE_BELOW[3], **kw)
        assert ok, name
        runs[name] = (solves, Ck, Gk)
    queue, ok_q = nscd.solve_contacts(C.copy(), ends, G.copy(), zh, 2000 * m, True, nscd.SWEEP_ABOVE,
                                      nscd.QUEUE_BELOW[3])  # fmt: skip
    assert ok_q
    assert runs["region"][0] < 0.85 * runs["everywhere"][0]
    assert runs["everywhere"][0] < 0.5 * queue
    _, Cr, Gr = runs["region"]
    every = np.arange(m, dtype=np.int32)
    assert nscd.sweep_contacts(
        Cr, ends, Gr, zh, *nscd.contact_adjacency(ends, Gr, 3), every, np.empty(m, dtype=np.int32)
    )


@pytest.mark.parametrize("name", ["channel2d_flowing", "channel3d_flowing"])
def test_the_working_set_meets_eq15_in_fewer_solves_on_a_flowing_state(name):
    """The captured flowing channel states (2D and 3D, zeta = 1e-6 m, dt = 1
    ms, g = 9.81 m/s^2): half their contacts are open and stay open. The
    Anderson solver over its working set (the contacts that carry an impulse
    or are within WORKING_MARGIN h |g| of closing, the default) converges in
    fewer single-contact solves than over every contact (measured: 56 against
    80 sweeps in 2D, 69 against 122 in 3D), its answer passes the test of Eq.
    15 over every contact, and no contact it left out carries an impulse."""
    st = np.load(DATA / f"{name}.npz")
    C, ends, G, zh = st["C"].astype(float), st["ends"], st["G"].astype(float), float(st["zh"])
    m, dim = len(C), 2 if C.shape[1] == 8 else 3
    margin = working_margin(1e-3, 9.81)  # GrainSolver's, at h = 1 ms and |g|
    left_out = np.setdiff1d(np.arange(m), working_set(C, ends, G, margin))
    assert 0.3 * m < len(left_out) < 0.6 * m
    runs = {}
    for mg in (margin, np.inf):
        Ck, Gk = C.copy(), G.copy()
        solves, ok = nscd.solve_contacts_anderson(Ck, ends, Gk, zh, 2000 * m, queue_below=nscd.QUEUE_BELOW[dim],
                                                  margin=mg)  # fmt: skip
        assert ok
        runs[mg] = (solves, Ck, Gk)
    assert runs[margin][0] < 0.8 * runs[np.inf][0]
    _, Cw, Gw = runs[margin]
    every = np.arange(m, dtype=np.int32)
    assert nscd.sweep_contacts(Cw, ends, Gw, zh, *nscd.contact_adjacency(ends, Gw, dim), every, np.empty(m, np.int32))
    assert np.mean(Cw[left_out, dim + 4] > 0) < 0.05  # those that closed (the verifying sweep let them in)


def test_a_contact_left_out_of_the_working_set_that_closes_is_solved():
    """Three equal disks in a row, frictionless: A (1 m/s) touches B, B is 0.2
    mm from C, h = 1 ms. B-C is 0.2 m/s from closing, beyond the margin of
    0.01 m/s, so the working set leaves it out; A's impact then drives B into
    C. Fixed by momentum and the two gap conditions (A and B together at v, C
    at v - 0.2 m/s): v = 0.4 m/s, C 0.2 m/s. The verifying sweep finds B-C
    off, the solve goes on over a wider set, and reaches that answer to
    within the tolerance zeta/h, as the solve over every contact does."""
    r, h, zeta = 1e-3, 1e-3, 1e-8
    u = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    invm = np.full(3, 1.0 / (2500 * math.pi * r * r))
    G = nscd.grain_rows(u, np.zeros(3), invm, np.zeros(3), np.full(3, r), np.zeros((0, 2)), False)
    normal = np.array([[1.0, 0.0], [1.0, 0.0]])
    args = (np.array([0, 1]), np.array([1, 2]), np.full(2, KIND_GRAIN), np.zeros(2, np.int32), normal,
            np.array([0.0, 2e-4]), np.zeros(2), np.zeros(2), np.zeros((2, 2)))  # fmt: skip
    C, ends = nscd.pack_contacts(*args, G, 3, h)
    assert list(working_set(C, ends, G, 0.01)) == [0]
    for margin in (0.0, 0.01, np.inf):  # 0: the set of the contacts that carry an impulse, widened from zeta/h
        Ck, Gk = C.copy(), G.copy()
        _, ok = nscd.solve_contacts_anderson(Ck, ends, Gk, zeta / h, 1000, queue_below=nscd.QUEUE_BELOW[2],
                                             margin=margin)  # fmt: skip
        assert ok
        assert Gk[:3, 0] == pytest.approx([0.4, 0.4, 0.2], abs=2 * zeta / h)
        assert Ck[1, 2 + 4] > 0


@pytest.mark.parametrize("dim", [2, 3])
def test_static_pile_wall_loads_agree_between_solvers(dim):
    """A column settled at rest, then 20 steps with each solver (queue,
    Anderson, APGD) from the same state.

    What the physics fixes: at rest the boundaries together carry the
    weight. A converged step leaves each contact's normal velocity within
    zeta/h of the exact one, so the total load may differ from the weight
    by k m_max zeta / h^2 over the k boundary contacts (besides the small
    acceleration of a pile at rest, bounded by the same).

    What it does not fix: the split between floor and walls. The column is
    hyperstatic with friction, its impulses indeterminate; the wall friction
    the solve mobilises depends on the iterations it makes. Measured here:
    the queue at zeta/2 against itself at zeta moves each wall's load by
    15-20 % in 3D (8e-4 to 1e-3 N on 5-7e-3 N, 500 times k m zeta/h^2). So
    each solver's wall loads are compared with the queue's within that
    spread, measured in the same run: the solvers differ from the queue by
    no more than the queue differs from itself when its tolerance halves."""
    zeta, h = 1e-8, 1e-3
    g, b = column_of_grains(dim, n_side=6 if dim == 2 else 4, n_layers=12 if dim == 2 else 8)
    s = GrainSolver(g, b, gravity=-G * unit(dim, dim - 1), friction=0.3, tolerance=zeta, solver="queue")
    for _ in range(300):
        s.step(h)
    loads, counts = {}, {}
    for solver, tol in (("queue", zeta), ("queue", zeta / 2), ("anderson", zeta), ("apgd", zeta)):
        s2 = copy.deepcopy(s)
        s2.solver = solver
        s2.tolerance = tol
        total = {grp.name: np.zeros(dim) for grp in s2.boundaries.groups}
        for _ in range(20):
            rep = s2.step(h)
            assert rep.converged
            for name in total:
                total[name] += s2.boundaries.force(name)
        loads[solver, tol] = {name: v / 20 for name, v in total.items()}
        counts[solver, tol] = int(np.count_nonzero(s2.contacts.kind != KIND_GRAIN))
    weight = float(np.sum(g.m)) * G
    queue = loads["queue", zeta]
    floor = queue[f"wall_{'yz'[dim - 2]}min"]
    assert abs(floor[dim - 1]) > 0.3 * weight  # the floor carries the column (the walls carry the rest by friction)
    bound = float(g.m.max()) * zeta / h**2
    for key, load in loads.items():
        carried = sum(load.values())
        expected = -weight * unit(dim, dim - 1)  # the force on the boundaries: down
        assert np.abs(carried - expected).max() <= 2 * counts[key] * bound, (key, carried, expected)
    spread = max(np.abs(loads["queue", zeta / 2][n] - queue[n]).max() for n in queue)
    assert spread > 0.0
    for solver in ("anderson", "apgd"):
        for name in queue:
            diff = np.abs(loads[solver, zeta][name] - queue[name]).max()
            assert diff <= spread, (solver, name, diff, spread)


def test_numbers_are_not_read_from_text_and_an_empty_set_steps():
    """A string where a number is due is refused with the parameter's name
    (not converted); a solver over no grains advances its clock and its
    moving boundaries, with nothing to solve."""
    g = Grains(2)
    for name, value in [("friction", "0.3"), ("tolerance", "1e-6"), ("max_displacement", "0.25"),
                        ("gravity", ("0", "-9.81")), ("max_sweeps", "100"), ("alert", "1e-4"),
                        ("overlap_limit", "1e-5"), ("overlap_recovery", True)]:  # fmt: skip
        with pytest.raises(ValueError, match=name):
            GrainSolver(g, **{name: value})
    b = Boundaries(2)
    b.add_plane("floor", (0.0, 0.0), (0.0, 1.0))
    b.set_velocity("floor", (0.0, -0.5))
    s = GrainSolver(g, b, gravity=(0, -G))
    rep = s.step(1e-3)
    assert rep.contacts == 0 and rep.converged and s.time == pytest.approx(1e-3)
    np.testing.assert_allclose(b.displacement()[0], [0.0, -0.5e-3], rtol=1e-12)
