"""The parameters of the drag scenes: frozen dataclasses, validated in one place.

:class:`ChannelParams` and :class:`HopperParams` hold every number a scene is
built from (SI units), with the paper's values as defaults. They are checked
when they are made (a bad value raises
:class:`~gransuspension.validation.ValidationError`, a ``ValueError`` naming
the parameter, its value and what is allowed, before anything is built), they
cannot change afterwards (``dataclasses.replace`` or :meth:`SceneParams.replace`
makes a new, checked, set), and :meth:`SceneParams.as_dict` is what a run
writes, whole, into its ``summary.json`` and ``parameters.json``.

A few defaults depend on other parameters (the fluid's share of a disk's
volume, the mass source, the channel's reloading); they are given as ``None``
and :meth:`SceneParams.resolved` fills them in: the scene runs with, and
writes, the resolved set.
"""

from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path

import numpy as np

from gransuspension.validation import check_path, invalid, number, optional_number

__all__ = ["ChannelParams", "HopperParams", "SceneParams", "MAX_SCENE_GRAINS", "PAPER_DIAMETER"]

G_DEFAULT = 9.81
#: A scene of more grains than this is refused (a unit confusion in the radius
#: is likelier than a run of days: the paper's 3D runs had 1e5 grains).
MAX_SCENE_GRAINS = 10_000_000
#: The paper's cylinder diameter [m] (1.5 inch).
PAPER_DIAMETER = 0.0381

_FLUID_SOLVERS = ("auto", "lu", "direct", "iterative")
_FLUID_WALLS = ("slip", "slip_walls", "no_slip")


def _p(default, unit: str, about: str):
    """A parameter: its default, SI unit and one line about it (field metadata,
    read by :meth:`SceneParams.describe` and the parameter-file template)."""
    return dataclasses.field(default=default, metadata={"unit": unit, "about": about})


def _choices(values) -> str:
    """``'a', 'b' or 'c'``."""
    q = [repr(v) for v in values]
    return ", ".join(q[:-1]) + " or " + q[-1]


@dataclasses.dataclass(frozen=True, kw_only=True)
class SceneParams:
    """What both drag scenes share (Sect. 3 of the paper). SI units.

    Geometry: ``dim`` (2 or 3); ``width`` [m] across the column (x);
    ``depth`` [m] along the cylinder (z, 3D only); the cylinder (``cylinder``:
    True, or False for the bare Janssen column) is the ``sides``-gon inscribed
    in ``diameter`` [m] (the paper's 38.1 mm octagon).

    Grains: ``radius`` [m] (3 mm), uniform in ``radius (1 +- polydispersity)``
    (0.05: the paper's 0.95 r - 1.05 r), ``density`` [kg/m^3] (2500),
    friction ``mu_p`` grain-grain (0.15), ``mu_w`` walls (0.3), ``mu_c`` the
    cylinder (None: ``mu_w``); ``n_grains`` (None: as many as the column
    holds); the packing is drawn from ``seed``.

    Time: at rest for ``t_rest`` [s] (5), then flowing for ``t_flow`` [s] (5);
    the drag is averaged from ``t_rest + transient`` [s] to ``reload_until``
    [s] (None: the end); time step ``dt`` [s] (1e-3), contact tolerance
    ``tolerance`` [m] (zeta of Eq. 15, 1e-6), ``gravity`` [m/s^2] (9.81);
    ``headroom`` [m] above the column.

    Fluid (immersed channel only): mesh size ``cell_size`` [m] (12.5 mm);
    ``mass_source`` (None: ``"solid_flux"`` in 2D, ``"porosity"`` in 3D),
    ``fluid_volume_factor`` (the fraction of a grain's volume the fluid sees;
    None: 0.7 in 2D as MigFlow's ``ratio_2d_3d``, 1 in 3D), ``fluid_walls``
    (``"slip"``, ``"slip_walls"``, ``"no_slip"``), ``fluid_solver``
    (``"auto"``, ``"lu"``, ``"direct"``, ``"iterative"``), ``kernel`` (the
    coupling's, :mod:`gransuspension.kernels`: ``"smooth"``, ``"cell"``,
    ``"exact"``).

    Output: ``output`` (a folder for the ParaView series, every
    ``output_every`` steps; None: none), ``progress_every`` steps between
    progress lines (0: none), ``mesh_path`` (a ``.msh`` file to keep the
    mesh), checkpoints every ``checkpoint_every`` steps into
    ``checkpoint_dir``.
    """

    dim: int = _p(2, "", "2 (disks) or 3 (spheres)")
    width: float = _p(0.1, "m", "the column across (x)")
    depth: float = _p(0.05, "m", "along the cylinder (z), 3D only")
    radius: float = _p(3e-3, "m", "mean grain radius")
    polydispersity: float = _p(0.05, "", "radii uniform in radius (1 +- polydispersity)")
    density: float = _p(2500.0, "kg/m^3", "grain density")
    diameter: float = _p(PAPER_DIAMETER, "m", "the cylinder: diameter of the circle its polygon is inscribed in")
    sides: int = _p(8, "", "the cylinder polygon's sides")
    cylinder: bool = _p(True, "", "a cylinder (false: the bare Janssen column)")
    fill_height: float = _p(0.6, "m", "height of the free grains' column")
    cylinder_height: float = _p(0.15, "m", "the cylinder's centre above the column's floor")
    mu_p: float = _p(0.15, "", "grain-grain friction")
    mu_w: float = _p(0.3, "", "grain-wall friction")
    mu_c: float | None = _p(None, "", "grain-cylinder friction (none: mu_w)")
    t_rest: float = _p(5.0, "s", "settling time before the flow")
    t_flow: float = _p(5.0, "s", "flowing time")
    transient: float = _p(0.0, "s", "left out of the drag average after t_rest")
    reload_until: float | None = _p(None, "s", "reloading stops then (none: never)")
    dt: float = _p(1e-3, "s", "time step")
    tolerance: float = _p(1e-6, "m", "contact tolerance zeta (Eq. 15)")
    gravity: float = _p(G_DEFAULT, "m/s^2", "gravity, downward (-y)")
    cell_size: float = _p(0.0125, "m", "fluid mesh size")
    seed: int = _p(0, "", "random packing seed")
    n_grains: int | None = _p(None, "", "free grains (none: as many as the column holds)")
    headroom: float = _p(0.03, "m", "space above the column")
    output: str | None = _p(None, "", "folder of the ParaView series (none: none)")
    output_every: int = _p(0, "", "steps between ParaView outputs (0: none)")
    progress_every: int = _p(0, "", "steps between progress lines (0: none)")
    mesh_path: str | None = _p(None, "", "a .msh file to keep the mesh (none: not kept)")
    mass_source: str | None = _p(None, "", '"porosity" or "solid_flux" (none: solid_flux in 2D, porosity in 3D)')
    fluid_volume_factor: float | None = _p(None, "", "grain volume share the fluid sees (none: 0.7 2D, 1 3D)")
    fluid_walls: str = _p("slip", "", '"slip", "slip_walls" or "no_slip"')
    checkpoint_every: int = _p(0, "", "steps between checkpoints (0: none)")
    checkpoint_dir: str | None = _p(None, "", "folder of the checkpoints")
    fluid_solver: str = _p("auto", "", '"auto", "lu", "direct" or "iterative"')
    kernel: str = _p("smooth", "", 'the coupling\'s spreading kernel: "smooth", "cell" or (2D) "exact"')

    #: the scene's name in a parameter file and in ``summary.json``
    scene = "scene"

    # ------------------------------------------------------------ making
    @classmethod
    def names(cls) -> list[str]:
        """Every parameter's name."""
        return [f.name for f in dataclasses.fields(cls)]

    @classmethod
    def from_mapping(cls, values: dict, *, source: str = "parameters"):
        """The parameters from a mapping (a parameter file's table, keyword
        arguments): an unknown name is refused with the allowed ones (a
        misspelt name would otherwise be silently ignored)."""
        if not isinstance(values, dict):
            raise invalid(source, values, f"a table of {cls.__name__} names and values")
        unknown = sorted(set(values) - set(cls.names()))
        if unknown:
            import difflib

            name = unknown[0]
            close = difflib.get_close_matches(name, cls.names(), n=1)
            hint = f"unknown in {source}" + (f" (did you mean {close[0]!r}?)" if close else "")
            raise invalid(name, values[name], f"the parameters of a {cls.scene} scene: "
                          + ", ".join(sorted(cls.names())), hint)  # fmt: skip
        return cls(**values)

    def replace(self, **changes):
        """A new set with ``changes``, checked (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict:
        """Every parameter, plain values (paths as text): what a run writes."""
        out = dataclasses.asdict(self)
        for k in ("output", "mesh_path", "checkpoint_dir"):
            if out[k] is not None:
                out[k] = str(out[k])
        return out

    def describe(self) -> str:
        """One line per parameter: name, value, unit and what it is."""
        rows = []
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            unit = f.metadata.get("unit", "")
            unit = f"[{unit}]" if unit else ""
            rows.append(f"{f.name:>20} = {v!r:<14} {unit:<10} {f.metadata.get('about', '')}")
        return "\n".join(rows)

    def to_toml(self) -> str:
        """The parameters as a TOML parameter file (what
        ``python -m gransuspension run`` reads): ``scene`` and a ``[parameters]``
        table, one commented line per parameter with its unit; a ``None``
        (a default that depends on others) is written as a comment."""
        lines = [f'scene = "{self.scene}"', "", "[parameters]"]
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            unit = f.metadata.get("unit", "")
            note = f"# {('[' + unit + '] ') if unit else ''}{f.metadata.get('about', '')}"
            if v is None:
                lines.append(f"# {f.name} = ...  {note}")
                continue
            text = ("true" if v else "false") if isinstance(v, (bool, np.bool_)) else (
                f'"{v}"' if isinstance(v, (str, Path)) else repr(v))  # fmt: skip
            lines.append(f"{f.name} = {text}  {note}")
        return "\n".join(lines) + "\n"

    def resolved(self):
        """The set with the defaults that depend on other parameters filled in
        (``fluid_volume_factor``, ``mass_source``, and the channel's
        ``reload``): what the scene is built from."""
        changes = {}
        if self.fluid_volume_factor is None:
            changes["fluid_volume_factor"] = 0.7 if self.dim == 2 else 1.0
        if self.mass_source is None:  # 2D disk packings (porosity ~0.15) need the implicit solid flux
            changes["mass_source"] = "solid_flux" if self.dim == 2 else "porosity"
        return self.replace(**changes) if changes else self

    # ------------------------------------------------------------ checking
    def __post_init__(self):
        self._check()

    def _check(self) -> None:
        """Every check of the parameters alone (ranges, types, the geometry's
        consistency); the first problem is raised."""
        if isinstance(self.dim, bool) or not isinstance(self.dim, (int, np.integer)) or self.dim not in (2, 3):
            raise invalid("dim", self.dim, "2 or 3")
        for name in ("cylinder",):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise invalid(name, getattr(self, name), "True or False")
        for name in ("output_every", "progress_every", "checkpoint_every"):
            number(name, getattr(self, name), 0, integer=True)
        check_path("output", self.output)
        check_path("checkpoint_dir", self.checkpoint_dir)
        if self.mesh_path is not None:
            check_path("mesh_path", self.mesh_path, file=True)
            if Path(self.mesh_path).suffix != ".msh":
                raise invalid("mesh_path", str(self.mesh_path), "a path ending in .msh (gmsh's format)")
        for name, unit in (("width", "m"), ("radius", "m"), ("density", "kg/m^3"), ("diameter", "m"),
                           ("dt", "s"), ("tolerance", "m"), ("gravity", "m/s^2"), ("fill_height", "m"),
                           ("cylinder_height", "m"), ("cell_size", "m")):  # fmt: skip
            number(name, getattr(self, name), 0, lo_open=True, unit=unit)
        if self.dim == 3:
            number("depth", self.depth, 0, lo_open=True, unit="m")
        number("polydispersity", self.polydispersity, 0, 0.5, hi_open=True)
        for name in ("mu_p", "mu_w"):
            number(name, getattr(self, name), 0)
        optional_number("mu_c", self.mu_c, 0)
        for name in ("t_rest", "t_flow", "transient", "headroom"):
            number(name, getattr(self, name), 0, unit="s" if name != "headroom" else "m")
        optional_number("reload_until", self.reload_until, 0, unit="s")
        number("sides", self.sides, 3, integer=True)
        if not isinstance(self.seed, (int, np.integer)) or isinstance(self.seed, bool) or self.seed < 0:
            raise invalid("seed", self.seed, "an integer >= 0")
        if self.n_grains is not None:
            number("n_grains", self.n_grains, 1, integer=True)
        optional_number("fluid_volume_factor", self.fluid_volume_factor, 0, 1, lo_open=True)
        if self.mass_source not in (None, "porosity", "solid_flux"):
            raise invalid("mass_source", self.mass_source, "None, 'porosity' or 'solid_flux'")
        if self.fluid_solver not in _FLUID_SOLVERS:
            raise invalid("fluid_solver", self.fluid_solver, _choices(_FLUID_SOLVERS))
        if self.kernel not in ("cell", "exact", "smooth") or (self.kernel == "exact" and self.dim != 2):
            raise invalid("kernel", self.kernel, "'smooth', 'cell' or (2D) 'exact'")
        if self.fluid_walls not in _FLUID_WALLS:
            raise invalid("fluid_walls", self.fluid_walls, _choices(_FLUID_WALLS))
        r, R = self.radius, 0.5 * self.diameter
        if self.cylinder and self.diameter >= self.width - 4 * r:
            raise invalid("diameter", self.diameter, f"< width - 4 radius = {self.width - 4 * r:.4g} m "
                          "(grains must pass beside the cylinder)")  # fmt: skip
        if self.width < 6 * r:
            raise invalid("width", self.width, f">= 6 radius = {6 * r:.4g} m")
        if self.cylinder and self.cylinder_height - R < 2 * r:
            raise invalid("cylinder_height", self.cylinder_height, f">= D/2 + 2 r = {R + 2 * r:.4g} m "
                          "(the cylinder above the floor of the column)")  # fmt: skip
        if self.cylinder and self.cylinder_height + R > self.fill_height - 2 * r:
            raise invalid("cylinder_height", self.cylinder_height,
                          f"<= fill_height - D/2 - 2 r = {self.fill_height - R - 2 * r:.4g} m "
                          "(the cylinder inside the column)")  # fmt: skip

    @property
    def r_max(self) -> float:
        """The largest grain radius [m]."""
        return self.radius * (1 + self.polydispersity)

    @property
    def immersed(self) -> bool:
        """Whether the scene has a fluid."""
        return False


@dataclasses.dataclass(frozen=True, kw_only=True)
class ChannelParams(SceneParams):
    """The channel with a cylinder (Sect. 3, Fig. 2 right; Sect. 4.2 immersed);
    besides :class:`SceneParams`:

    ``fill_height`` [m] of free grains above a bed of fixed grains
    ``bed_thickness`` [m] thick, ``bed_margin`` [m] above the channel's
    bottom; the cylinder ``cylinder_height`` [m] above the bed. After the rest
    the bed moves down at ``V`` [m/s] (64 mm/s), reached linearly over
    ``ramp`` [s]; grains that leave are put back at the top (``reload``; None:
    True when dry, False when immersed, where a grain added inside the fluid
    would expel its volume in one step). ``fluid_density`` [kg/m^3] and
    ``fluid_viscosity`` [Pa s], both or neither, fill the channel with fluid.
    ``rest_viscosity`` [Pa s] (None: ``fluid_viscosity``) is the fluid's
    viscosity during the rest only: a settled pile carries no drag, so the
    consolidated bed the flow starts from does not depend on it, but a
    viscous fluid's bed takes the hindered-settling time to get there
    (Richardson-Zaki: a 6 mm glass bead column settles 10-1000 times slower
    at 0.01-1 Pa s than in water). A rest in a fluid of water's viscosity and
    the study's density (the same apparent weight) consolidates the bed in
    the dry settling time; the study's viscosity applies from the start of
    the flow.
    """

    V: float = _p(0.064, "m/s", "the bed's downward speed")
    fluid_density: float | None = _p(None, "kg/m^3", "fluid density (none: dry)")
    fluid_viscosity: float | None = _p(None, "Pa s", "dynamic viscosity (none: dry)")
    rest_viscosity: float | None = _p(None, "Pa s", "the fluid's viscosity during the rest (none: fluid_viscosity)")
    bed_thickness: float = _p(0.018, "m", "the bed of fixed grains")
    bed_margin: float = _p(0.02, "m", "the bed above the channel's bottom")
    reload: bool | None = _p(None, "", "put leaving grains back at the top (none: true when dry)")
    ramp: float = _p(0.1, "s", "time for the bed to reach V")

    scene = "channel"

    @property
    def immersed(self) -> bool:
        """Whether the channel is filled with fluid."""
        return self.fluid_density is not None

    def resolved(self):
        out = super().resolved()
        return out.replace(reload=not out.immersed) if out.reload is None else out

    def _check(self) -> None:
        super()._check()
        number("V", self.V, 0, unit="m/s")
        number("bed_thickness", self.bed_thickness, 2 * self.radius, unit="m")
        number("bed_margin", self.bed_margin, 0, unit="m")
        number("ramp", self.ramp, 0, unit="s")
        if self.reload is not None and not isinstance(self.reload, (bool, np.bool_)):
            raise invalid("reload", self.reload, "True, False or None")
        if (self.fluid_density is None) != (self.fluid_viscosity is None):
            raise invalid("fluid_density" if self.fluid_density is None else "fluid_viscosity", None,
                          "both fluid_density and fluid_viscosity, or neither (a dry scene)")  # fmt: skip
        if self.reload and self.immersed:
            raise invalid(
                "reload",
                self.reload,
                "False (or None) in an immersed channel: a grain added inside "
                "the fluid expels its volume in one step (porosity jump); the column descends instead",
            )
        if self.immersed:
            number("fluid_density", self.fluid_density, 0, self.density, lo_open=True, hi_open=True,
                   unit="kg/m^3 (below the grain density)")  # fmt: skip
            number("fluid_viscosity", self.fluid_viscosity, 0, lo_open=True, unit="Pa s")
            if self.rest_viscosity is not None:
                number("rest_viscosity", self.rest_viscosity, 0, lo_open=True, unit="Pa s")
            if self.dim == 3 and self.fluid_walls == "no_slip" and self.depth < 3 * self.cell_size:
                warnings.warn(f"depth={self.depth!r} m is less than 3 fluid cells (cell_size={self.cell_size!r} "
                              "m): the no-slip front and back walls then hold nearly every node, and the fluid "
                              "cannot move with the grains (docs/results.md)", stacklevel=4)  # fmt: skip
        elif self.rest_viscosity is not None:
            raise invalid("rest_viscosity", self.rest_viscosity, "None in a dry channel (no fluid_viscosity given)")
        self._check_column_lasts()

    def _check_column_lasts(self) -> None:
        """Without reloading the column descends with the bed: over the flow the bed carries
        about ``V (t_flow - ramp / 2)`` of it out of the channel, which must stay below the
        grains above the cylinder (``fill_height - cylinder_height - D / 2``), or the drag of
        the window is measured on a cylinder the column has drained past."""
        reload = (not self.immersed) if self.reload is None else bool(self.reload)
        if reload:
            return
        above = self.fill_height - self.cylinder_height - 0.5 * self.diameter
        travel = self.V * max(self.t_flow - 0.5 * self.ramp, 0.0)
        if travel > above:
            longest = above / self.V + 0.5 * self.ramp if self.V > 0 else float("inf")
            raise invalid(
                "t_flow", self.t_flow,
                f"at most {longest:.3g} s at V={self.V!r} m/s without reloading",
                f"the bed carries {travel:.3g} m of the column out of the channel over the flow, more than "
                f"the {above:.3g} m of grains above the cylinder (fill_height - cylinder_height - D/2): the "
                "column would drain past the cylinder before the window ends. Shorten t_flow (and transient), "
                "raise fill_height" + (", or reload=True" if not self.immersed else ""),
            )  # fmt: skip


@dataclasses.dataclass(frozen=True, kw_only=True)
class HopperParams(SceneParams):
    """The hopper with a cylinder (Sect. 3, Fig. 2 left), dry; besides
    :class:`SceneParams`:

    a box on a funnel sloping at ``funnel_angle`` [degrees from horizontal]
    down to an ``aperture`` [m] at y = 0, closed by a gate during the rest;
    grains fill ``fill_height`` [m] above the funnel top, the cylinder
    ``cylinder_height`` [m] above it. At ``t_rest`` the gate slides down at
    ``gate_speed`` [m/s] by ``gate_drop`` [m]; while the level (99 % quantile
    of the grains' heights) is below ``reload_level`` [m above the funnel
    top; None: fill_height - 4 r] a row is added at the top, at most every
    ``reload_interval`` [s] (None: every step).
    """

    aperture: float = _p(0.03, "m", "the funnel's opening")
    funnel_angle: float = _p(60.0, "degrees", "the funnel's slope from horizontal")
    reload_level: float | None = _p(None, "m", "reload below this level above the funnel (none: fill_height - 4 r)")
    reload_interval: float | None = _p(None, "s", "at most one row per interval (none: every step)")
    gate_speed: float = _p(1.0, "m/s", "the gate's speed")
    gate_drop: float = _p(0.1, "m", "the gate's travel")

    scene = "hopper"

    def _check(self) -> None:
        super()._check()
        number("aperture", self.aperture, 4 * self.radius, self.width, hi_open=True, unit="m")
        number("funnel_angle", self.funnel_angle, 0, 90, lo_open=True, hi_open=True, unit="degrees")
        number("gate_speed", self.gate_speed, 0, lo_open=True, unit="m/s")
        number("gate_drop", self.gate_drop, 4 * self.radius, unit="m")
        optional_number("reload_level", self.reload_level, 0, self.fill_height, lo_open=True,
                        unit="m above the funnel top")  # fmt: skip
        optional_number("reload_interval", self.reload_interval, 0, unit="s")
