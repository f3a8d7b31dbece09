"""Input validation: refuse a bad scene before any work, with a clear message.

One place checks a scene's parameters: types, ranges, the unit confusions
that are likely (millimetres given for metres, g/cm^3 for kg/m^3, cm/s^2 for
m/s^2, mPa s for Pa s, a time step in ms), mesh physical names, grains inside
the domain and not overlapping beyond a tolerance, and the time step against
the grains' size and speed. Every problem names the parameter, the value and
what is allowed; all problems of a scene are reported together in one
:class:`ValidationError` (a ``ValueError``). What is suspicious but may be
meant (cells smaller than the grains, grains above a hopper's walls, a large
friction coefficient) is returned as warnings.

Entry points:

- :func:`real_array` for any number or array a class takes (``Grains.add``,
  ``Boundaries``, the fluid's boundary conditions, the scenes): real numbers
  only, never read from text (``"0.003"`` and ``"3 mm"`` are refused with the
  parameter's name, not numpy's message), of the shape asked;
- :func:`check_path` for a folder or file a run will write: refused when it
  cannot be written (a regular file in the way or among its parents, no
  permission), before anything is written;
- :func:`validate_parameters` for raw numbers, before building anything
  (``radius=3e-3, grain_density=2500, viscosity=1e-3, dt=1e-3, ...``);
- :func:`validate_mesh` for the physical names of a gmsh mesh;
- :func:`gransuspension.preflight.validate_simulation` for built solvers, which
  :class:`~gransuspension.simulation.Simulation` calls in its constructor,
  and :func:`~gransuspension.preflight.validate_time_step`, which it calls in ``run`` / the first ``step``,
  both before any output is written. Besides each grain's values it checks
  the grains as a whole in O(N log N), before any contact detection: none at
  the same point, no pile of more grains in a cell of 2 r_max than fit there,
  and a total volume the domain can hold (a million grains in a 1 cm box is
  refused at once, not after minutes of overlap search).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from pathlib import Path

import numpy as np

__all__ = [
    "Checks",
    "Problem",
    "ValidationError",
    "check_coupling_options",
    "check_time_step",
    "described",
    "shown",
    "check_path",
    "invalid",
    "number",
    "optional_number",
    "real_array",
    "validate_mesh",
    "validate_parameters",
]

#: Plausible ranges (SI) outside of which a unit confusion is likely.
RADIUS_RANGE = (1e-7, 0.1)  # m
GRAIN_DENSITY_RANGE = (10.0, 25000.0)  # kg/m^3
FLUID_DENSITY_RANGE = (0.05, 25000.0)  # kg/m^3 (gases to mercury)
VISCOSITY_RANGE = (1e-7, 1e4)  # Pa s
GRAVITY_MAX = 100.0  # m/s^2
#: The grains may move this many (smallest) radii in one step before the time
#: step is refused (the grain solver sub-steps below that, at a cost).
MAX_RADII_PER_STEP = 20.0
#: Overlap of two grains (or a grain and a wall) tolerated at the start, as a
#: fraction of the smaller radius.
OVERLAP_TOLERANCE = 0.05


@dataclasses.dataclass
class Problem:
    """One problem: ``parameter`` (its name), ``value``, what is ``allowed``, and a ``hint``."""

    parameter: str
    value: object
    allowed: str
    hint: str = ""

    def __str__(self) -> str:
        v = self.value
        if isinstance(v, float):
            v = f"{v:.6g}"
        elif isinstance(v, np.ndarray):
            v = np.array2string(v, precision=4, threshold=8)
        text = f"{self.parameter}={v}: allowed {self.allowed}"
        return text + (f"; {self.hint}" if self.hint else "")


class ValidationError(ValueError):
    """An input refused before any work (a scene's parameter, an argument of
    any layer); ``problems`` lists every :class:`Problem`."""

    def __init__(self, problems: list[Problem]):
        self.problems = list(problems)
        if len(self.problems) == 1:
            msg = f"invalid input: {self.problems[0]}"
        else:
            msg = f"invalid input, {len(self.problems)} problems:\n  - " + "\n  - ".join(map(str, self.problems))
        super().__init__(msg)


def shown(value, limit: int = 60) -> str:
    """``repr(value)``, shortened to ``limit`` characters (a Problem's value)."""
    t = repr(value)
    return t if len(t) <= limit else t[: limit - 3] + "..."


def real_array(
    name: str, value, *, shape=None, unit: str = "", finite: bool = True, integer: bool = False, logical: bool = False
) -> np.ndarray:
    """``value`` as a NumPy array of real numbers (float; int64 with
    ``integer``; bool with ``logical``), or :class:`ValidationError` naming
    ``name`` and the value. Nothing is converted from text: a string where a
    number is due (``"0.003"``, ``"3 mm"``) is an error, as are ``None``,
    objects, ragged lists and (unless ``logical``) booleans. ``shape``: the
    required shape, ``-1`` for any length (e.g. ``(-1, 2)``); ``finite``:
    refuse NaN and infinities."""
    u = f" [{unit}]" if unit else ""
    kind = "booleans" if logical else ("integers" if integer else "real numbers")
    if shape == ():
        what = "a boolean" if logical else ("an integer" if integer else "a real number")
    else:
        what = kind if shape is None else f"{kind} of shape {tuple('n' if k == -1 else k for k in shape)}"

    def fail(hint=""):
        raise ValidationError([Problem(name, shown(value), f"{what}{u}", hint)])

    if isinstance(value, (str, bytes)):
        fail(f"got a {type(value).__name__}: numbers are not read from text")
    try:
        a = np.asarray(value)
    except (TypeError, ValueError) as e:  # ragged sequences
        fail(f"not an array ({e})")
    if a.dtype.kind in "USO" or a.dtype.kind not in "biuf":
        bad = next((v for v in a.ravel() if not isinstance(v, (numbers.Real, np.bool_))), None) if a.size else None
        fail(f"got {type(bad).__name__ if bad is not None else a.dtype} entries: numbers are not read from text")
    if logical:
        if a.dtype.kind != "b" and not np.all((a == 0) | (a == 1)):
            fail()
        a = a.astype(bool)
    else:
        if a.dtype.kind == "b":
            fail("got booleans")
        if integer:
            if a.dtype.kind == "f" and not np.all(np.isfinite(a) & (a == np.round(a))):
                fail()
            a = a.astype(np.int64)
        else:
            a = a.astype(float)
            if finite and not np.all(np.isfinite(a)):
                fail("not finite")
    if shape is not None:
        ok = a.ndim == len(shape) and all(k == -1 or k == m for k, m in zip(shape, a.shape))
        if not ok:
            fail(f"got shape {a.shape}")
    return a


def invalid(name: str, value, allowed: str, hint: str = "") -> ValidationError:
    """The :class:`ValidationError` (a ``ValueError``) naming a parameter, its
    value and what is allowed, to raise: ``raise invalid("dt", dt, "> 0 [s]")``."""
    return ValidationError([Problem(name, shown(value, 200), allowed, hint)])


def described(name: str, what: str, allowed: str, hint: str = "") -> ValidationError:
    """:func:`invalid` for a value given in words (``what``: "a 3D mesh", "Grains(2) with 0 grains"),
    shown as it is rather than by its repr."""
    return ValidationError([Problem(name, what, allowed, hint)])


def number(
    name: str,
    value,
    lo=None,
    hi=None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    unit: str = "",
    integer: bool = False,
) -> float | int:
    """``value`` as a finite float (``integer``: an int) in [lo, hi] (``lo_open``,
    ``hi_open``: the open end), or :class:`ValidationError` naming ``name``, the
    value and the allowed range with its ``unit``. Never read from text
    (``"0.003"`` is refused), booleans are not numbers."""
    kind = "integer" if integer else "number"
    u = f" [{unit}]" if unit else ""
    ends = [] if lo is None else [f"> {lo}" if lo_open else f">= {lo}"]
    ends += [] if hi is None else [f"< {hi}" if hi_open else f"<= {hi}"]
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise invalid(
            name,
            value,
            f"a finite {kind} {' and '.join(ends)}{u}".replace("  ", " ").rstrip(),
            "numbers are not read from text" if isinstance(value, str) else "",
        )
    v = float(value)
    if integer and math.isfinite(v) and v != int(v):
        raise invalid(name, value, "an integer")
    ok = math.isfinite(v)
    if lo is not None:
        ok = ok and (v > lo if lo_open else v >= lo)
    if hi is not None:
        ok = ok and (v < hi if hi_open else v <= hi)
    if not ok:
        raise invalid(name, value, f"a finite {kind} {' and '.join(ends)}{u}".replace("  ", " ").rstrip())
    return int(v) if integer else v


def optional_number(name: str, value, *args, **kwargs) -> float | int | None:
    """None, or :func:`number` of ``value`` (its error says that None is allowed too)."""
    if value is None:
        return None
    try:
        return number(name, value, *args, **kwargs)
    except ValidationError as e:
        p = e.problems[0]
        raise ValidationError([Problem(p.parameter, p.value, f"None or {p.allowed}", p.hint)]) from None


def check_path(name: str, path, *, file: bool = False) -> Path | None:
    """``path`` (a folder the run will write into, or with ``file`` a file to
    write) as a :class:`~pathlib.Path`, or :class:`ValidationError` when it
    cannot be written: not a str/PathLike, an existing entry of the other
    kind in the way, a regular file among its parents, or a parent without
    write permission. Creates nothing. None passes through."""
    import os

    if path is None:
        return None
    if not isinstance(path, (str, os.PathLike)) or isinstance(path, bytes):
        raise ValidationError([Problem(name, shown(path), "a path (str or pathlib.Path)")])
    p = Path(path)
    if str(path) == "":
        raise ValidationError([Problem(name, str(path), "a non-empty path")])
    if p.exists():
        if file and p.is_dir():
            raise ValidationError([Problem(name, str(p), "a file path (a directory is in the way)")])
        if not file and not p.is_dir():
            raise ValidationError([Problem(name, str(p), "a directory (an existing file is in the way)")])
        target = p if not file else p.parent
    else:
        target = p.parent
    # the nearest existing ancestor must be a writable folder
    q = target if str(target) else Path(".")
    while not q.exists():
        q = q.parent
    if not q.is_dir():
        raise ValidationError([Problem(name, str(p), "a path under a folder",
                                       f"{str(q)!r} is a regular file, not a folder")])  # fmt: skip
    if not os.access(q, os.W_OK | os.X_OK):
        raise ValidationError([Problem(name, str(p), "a writable location", f"no write permission in {str(q)!r}")])
    return p


class Checks:
    """Problems and warnings gathered over many checks; :meth:`done` raises them together."""

    def __init__(self):
        self.errors: list[Problem] = []
        self.warnings: list[str] = []

    def error(self, parameter, value, allowed, hint=""):
        self.errors.append(Problem(parameter, value, allowed, hint))

    def warn(self, text):
        self.warnings.append(text)

    def done(self) -> list[str]:
        if self.errors:
            raise ValidationError(self.errors)
        return self.warnings

    # ------------------------------------------------------ basic types
    def number(self, name, value, *, low=None, high=None, low_open=False, integer=False, unit=""):
        """A real (or integer) number in a range; False if it is not."""
        u = f" [{unit}]" if unit else ""
        kind = "an integer" if integer else "a finite number"
        if isinstance(value, bool) or not isinstance(value, (numbers.Real, np.floating, np.integer)):
            self.error(name, value, f"{kind}{u}", f"got a {type(value).__name__}")
            return False
        if integer and int(value) != value:
            self.error(name, value, f"{kind}{u}")
            return False
        x = float(value)
        if not math.isfinite(x):
            self.error(name, value, f"{kind}{u}")
            return False
        bad_low = low is not None and (x <= low if low_open else x < low)
        bad_high = high is not None and x > high
        if bad_low or bad_high:
            lo = "" if low is None else (f"> {low:g}" if low_open else f">= {low:g}")
            hi = "" if high is None else f"<= {high:g}"
            self.error(name, value, f"{kind} {' and '.join(s for s in (lo, hi) if s)}{u}")
            return False
        return True

    def array(self, name, value, **kw):
        """:func:`real_array`, its problem recorded (None) instead of raised."""
        try:
            return real_array(name, value, **kw)
        except ValidationError as e:
            self.errors += e.problems
            return None

    def vector(self, name, value, dim, unit=""):
        a = self.array(name, value, unit=unit, finite=False)
        if a is None:
            return None
        if a.shape != (dim,) or not np.all(np.isfinite(a)):
            self.error(name, value, f"{dim} finite numbers [{unit}]")
            return None
        return a

    # ---------------------------------------------- physical quantities
    def radius(self, name, r):
        r = self.array(name, r, unit="m", finite=False)
        if r is None:
            return
        r = np.atleast_1d(r)
        if not np.all(np.isfinite(r)) or np.any(r <= 0):
            i = int(np.flatnonzero(~(np.isfinite(r) & (r > 0)))[0])
            self.error(f"{name}[{i}]" if r.size > 1 else name, float(r[i]), "a finite radius > 0 [m]")
            return
        lo, hi = RADIUS_RANGE
        if r.max() > hi:
            i = int(np.argmax(r))
            self.error(f"{name}[{i}]" if r.size > 1 else name, float(r[i]), f"a radius in [{lo:g}, {hi:g}] m",
                       f"did you mean {r[i] * 1e-3:g} m (a value in mm)?")  # fmt: skip
        elif r.min() < lo:
            i = int(np.argmin(r))
            self.error(f"{name}[{i}]" if r.size > 1 else name, float(r[i]), f"a radius in [{lo:g}, {hi:g}] m",
                       "radii are in metres")  # fmt: skip

    def grain_density(self, name, rho):
        rho = self.array(name, rho, unit="kg/m^3", finite=False)
        if rho is None:
            return
        rho = np.atleast_1d(rho)
        if rho.size == 0:
            return
        lo, hi = GRAIN_DENSITY_RANGE
        if not np.all(np.isfinite(rho)) or np.any(rho <= 0):
            self.error(name, rho[~(np.isfinite(rho) & (rho > 0))][0], "a finite density > 0 [kg/m^3]")
        elif rho.min() < lo:
            v = float(rho.min())
            self.error(name, v, f"a grain density in [{lo:g}, {hi:g}] kg/m^3",
                       f"did you mean {v * 1e3:g} kg/m^3 (a value in g/cm^3)?")  # fmt: skip
        elif rho.max() > hi:
            v = float(rho.max())
            self.error(name, v, f"a grain density in [{lo:g}, {hi:g}] kg/m^3",
                       "denser than any material: densities are in kg/m^3")  # fmt: skip

    def fluid_density(self, name, rho):
        if not self.number(name, rho, low=0, low_open=True, unit="kg/m^3"):
            return
        lo, hi = FLUID_DENSITY_RANGE
        if rho < lo:
            self.error(name, rho, f"a fluid density in [{lo:g}, {hi:g}] kg/m^3",
                       f"did you mean {rho * 1e3:g} kg/m^3 (a value in g/cm^3)?")  # fmt: skip
        elif rho > hi:
            self.error(name, rho, f"a fluid density in [{lo:g}, {hi:g}] kg/m^3", "densities are in kg/m^3")

    def viscosity(self, name, eta):
        if not self.number(name, eta, low=0, low_open=True, unit="Pa s"):
            return
        lo, hi = VISCOSITY_RANGE
        if eta > hi:
            self.error(name, eta, f"a dynamic viscosity in [{lo:g}, {hi:g}] Pa s",
                       f"did you mean {eta * 1e-3:g} Pa s (a value in mPa s = cP)? water is 1e-3 Pa s")  # fmt: skip
        elif eta < lo:
            self.error(name, eta, f"a dynamic viscosity in [{lo:g}, {hi:g}] Pa s",
                       "the dynamic viscosity is in Pa s (water 1e-3, air 1.8e-5)")  # fmt: skip

    def gravity(self, name, g, dim):
        a = self.vector(name, g, dim, "m/s^2")
        if a is None:
            return None
        mag = float(np.linalg.norm(a))
        if mag > GRAVITY_MAX:
            self.error(name, a, f"an acceleration of at most {GRAVITY_MAX:g} m/s^2",
                       f"did you mean {(a / 100).tolist()} m/s^2 (a value in cm/s^2)?")  # fmt: skip
        return a

    def tolerance(self, name, zeta, r_min):
        if not self.number(name, zeta, low=0, low_open=True, unit="m"):
            return
        if r_min > 0 and zeta > 0.2 * r_min:
            self.error(name, zeta, f"a geometric tolerance up to 0.2 r_min = {0.2 * r_min:.3g} m",
                       "zeta (Eq. 15) is a length in metres, small against the grains (the paper: 1e-6 m)")  # fmt: skip
        elif r_min > 0 and zeta > 0.1001 * r_min:
            self.warn(f"tolerance={zeta:g} m is {zeta / r_min:.1%} of the smallest radius: contacts are loosely solved")

    def friction(self, name, mu):
        mu = self.array(name, mu, finite=False)
        if mu is None:
            return
        if mu.size and (not np.all(np.isfinite(mu)) or np.any(mu < 0)):
            self.error(name, mu, "friction coefficients >= 0")
        elif mu.size and mu.max() > 2.0:
            self.warn(f"{name}={float(mu.max()):g}: a Coulomb coefficient above 2 is unusual")


# ------------------------------------------------------------ raw parameters


def validate_parameters(
    *,
    dim: int | None = None,
    radius=None,
    grain_density=None,
    fluid_density=None,
    viscosity=None,
    gravity=None,
    dt=None,
    t_end=None,
    tolerance=None,
    friction=None,
    cell_size=None,
    lengths=None,
    positions=None,
    velocity=None,
    n_grains=None,
    kernel=None,
) -> list[str]:
    """Check a scene's raw parameters (SI units) before building anything.
    Any subset may be given (``kernel``: the coupling's, None for the default
    smooth one). Returns warnings; raises :class:`ValidationError` listing
    every problem."""
    ck = Checks()
    if dim is not None and dim not in (2, 3):
        ck.error("dim", dim, "2 or 3")
        dim = None
    if n_grains is not None:
        ck.number("n_grains", n_grains, low=0, integer=True)
    r_min = None
    if radius is not None:
        n_before = len(ck.errors)
        ck.radius("radius", radius)
        if len(ck.errors) == n_before:
            r = np.atleast_1d(np.asarray(radius, dtype=float))
            r_min = float(r.min()) if r.size and np.all(r > 0) else None
        else:
            radius = None
    if grain_density is not None:
        ck.grain_density("grain_density", grain_density)
    if fluid_density is not None:
        ck.fluid_density("fluid_density", fluid_density)
    if viscosity is not None:
        ck.viscosity("viscosity", viscosity)
    g = None
    if gravity is not None:
        g = ck.gravity("gravity", gravity, dim or np.size(gravity))
    if tolerance is not None:
        ck.tolerance("tolerance", tolerance, r_min or 0.0)
    if friction is not None:
        ck.friction("friction", friction)
    L = None
    if lengths is not None:
        L = ck.array("lengths", lengths, unit="m", finite=False)
        L = None if L is None else np.atleast_1d(L)
        if L is None:
            pass
        elif L.size not in (2, 3) or not np.all(np.isfinite(L)) or np.any(L <= 0):
            ck.error("lengths", L, "2 or 3 positive side lengths [m]")
            L = None
        elif L.max() > 100.0:
            ck.error("lengths", L, "side lengths up to 100 m", f"did you mean {(L * 1e-3).tolist()} m (values in mm)?")
            L = None
        elif r_min is not None and 2 * r_min > L.min():
            ck.error("radius", r_min, f"grains smaller than the domain ({L.min():g} m)")
    if cell_size is not None and ck.number("cell_size", cell_size, low=0, low_open=True, unit="m"):
        if L is not None and cell_size > L.max():
            ck.error("cell_size", cell_size, f"a mesh size up to the domain's largest side, {L.max():g} m")
        if kernel == "cell" and r_min is not None and radius is not None and cell_size < 4 * float(np.max(radius)):
            ck.warn(f"cell_size={cell_size:g} m is less than two grain diameters: with kernel='cell' the porosity "
                    "will be clamped (the cell kernel needs cells several grain diameters wide; the smooth kernel "
                    "does not)")  # fmt: skip
    if positions is not None:
        x = ck.array("positions", positions, unit="m", finite=False)
        if x is None:
            pass
        elif x.ndim != 2 or (dim is not None and x.shape[1] != dim) or not np.all(np.isfinite(x)):
            ck.error("positions", x.shape, f"a finite (n, {dim or 'dim'}) array [m]")
        elif L is not None and x.shape[1] == L.size:
            r = 0.0 if radius is None else np.broadcast_to(np.asarray(radius, float), (len(x),))
            rr = np.broadcast_to(r, (len(x),))[:, None]
            out = np.flatnonzero(np.any((x - rr < 0) | (x + rr > L), axis=1))
            if out.size:
                i = int(out[0])
                ck.error(f"positions[{i}]", x[i], f"grains inside the domain [0, {L.tolist()}] m",
                         f"{out.size} grain(s) are not")  # fmt: skip
    if dt is not None and ck.number("dt", dt, low=0, low_open=True, unit="s"):
        if t_end is not None and ck.number("t_end", t_end, low=0, low_open=True, unit="s") and dt > t_end:
            ck.error("dt", dt, f"a time step up to t_end={t_end:g} s")
        if r_min is not None:
            va = None if velocity is None else ck.array("velocity", velocity, unit="m/s")
            v = 0.0 if va is None or va.size == 0 else float(np.max(np.abs(va)))
            gm = 0.0 if g is None else float(np.linalg.norm(g))
            check_time_step(ck, dt, v, gm, r_min)
    elif t_end is not None:
        ck.number("t_end", t_end, low=0, low_open=True, unit="s")
    return ck.done()


def check_time_step(ck: Checks, dt: float, vmax: float, g: float, r_min: float) -> None:
    s = vmax * dt + 0.5 * g * dt * dt
    if s > MAX_RADII_PER_STEP * r_min:
        hint = f"the grains would move up to {s:.3g} m = {s / r_min:.0f} radii (r_min={r_min:g} m) in one step"
        if dt >= 0.1:
            hint += f"; did you mean dt={dt * 1e-3:g} s (a value in ms)?"
        ck.error("dt", dt, f"a time step in which grains move at most {MAX_RADII_PER_STEP:g} radii", hint)
    elif s > r_min:
        ck.warn(f"dt={dt:g} s: grains move up to {s / r_min:.1f} radii per step; the grain solver sub-steps "
                f"(~{math.ceil(4 * s / r_min)} parts per step)")  # fmt: skip


# --------------------------------------------------------------- mesh names


def check_coupling_options(
    dim, min_porosity, volume_factor, kernel, kernel_length, self_induced, *, kernels, volume_name="volume_factor"
) -> None:
    """The coupling's options (:class:`~gransuspension.coupling.Coupling`,
    passed on by :class:`~gransuspension.simulation.Simulation`, which calls
    the volume factor ``volume_name``) for grains of ``dim`` dimensions, or a
    :class:`ValidationError` naming the bad one. ``kernels``: the kernel names
    allowed (:data:`gransuspension.kernels.KERNELS`, passed in: this module
    imports no other layer)."""
    if min_porosity is not None:  # None: checked elsewhere (the Simulation's preflight, with the scene)
        real_array("min_porosity", min_porosity, shape=())
        if not (0.0 < float(min_porosity) < 1.0):
            raise invalid("min_porosity", min_porosity, "a number in (0, 1)")
    real_array(volume_name, volume_factor, shape=())
    if not (0.0 < float(volume_factor) <= 1.0):
        raise invalid(volume_name, volume_factor, "a number in (0, 1]")
    if kernel not in kernels:
        raise invalid("kernel", kernel, f"one of {tuple(kernels)}")
    if kernel == "exact" and dim != 2:
        raise invalid("kernel", kernel, "'smooth' or 'cell' in 3D (the exact overlap is 2D only)")
    if kernel_length is not None:
        real_array("kernel_length", kernel_length, shape=(), unit="m")
        if not float(kernel_length) > 0:
            raise invalid("kernel_length", kernel_length, "None or a length > 0 [m]")
    if self_induced not in (None, True, False):
        raise invalid("self_induced", self_induced, "None (on with the smooth kernel), True or False")


def validate_mesh(source, names, *, dim: int | None = None) -> list[str]:
    """Check that the physical groups ``names`` exist in a mesh: a ``.msh``
    path, a :func:`~gransuspension.fluid.read_mesh` result (``physical_groups``)
    or a dict of them. ``dim``: the groups' dimension (facets: dim - 1 of the
    mesh) when it matters. Raises :class:`ValidationError`."""
    ck = Checks()
    if isinstance(names, str):
        names = [names]
    groups = None
    if isinstance(source, (str, Path)):
        p = Path(source)
        if not p.is_file():
            ck.error("mesh", str(p), "an existing .msh file")
            return ck.done()
        import gmsh

        own = not gmsh.isInitialized()
        if own:
            gmsh.initialize()
        try:
            gmsh.option.setNumber("General.Terminal", 0)
            gmsh.model.add("gs_validate")
            gmsh.merge(str(p))
            groups = {gmsh.model.getPhysicalName(d, t): d for d, t in gmsh.model.getPhysicalGroups()}
            gmsh.model.remove()
        finally:
            if own:
                gmsh.finalize()
    else:
        pg = getattr(source, "physical_groups", source)
        if not isinstance(pg, dict):
            ck.error("mesh", type(source).__name__, "a .msh path, a read_mesh() result or a dict of physical groups")
            return ck.done()
        groups = {k: getattr(v, "dim", None) for k, v in pg.items()}
    for n in names:
        if n not in groups:
            ck.error("physical name", n, f"one of the mesh's physical groups {sorted(groups)}")
        elif dim is not None and groups[n] is not None and groups[n] != dim:
            ck.error(f"physical group {n!r} dimension", groups[n], f"{dim}")
    return ck.done()
