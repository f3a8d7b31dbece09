"""Runtime guards of a run: stop cleanly when the numbers go wrong, warn when
they look suspicious.

One job: look at the state after (or before) a step and decide. The
:class:`~gransuspension.simulation.Simulation` calls these checks; a check that
fails raises :class:`SimulationError`, which says what happened (``guard``), when
(``time`` [s], ``step``) and where (``where``: a grain index and position, a
KSP reason). The driver then writes nothing more: the outputs and the last
checkpoint on disk are those of the last good state.

Fatal (:class:`SimulationError`, ``guard`` is one of :data:`GUARDS`):

- ``"nan"``: NaN or infinite grain positions, velocities, angular velocities or
  forces, or a non-finite fluid solution;
- ``"speed"``: a free grain faster than ``max_speed_factor`` times the
  scene's speed scale (free fall over the scene's size, plus the initial grain
  and boundary speeds and the fluid's present top speed): a blow-up caught
  while the numbers are still finite;
- ``"contact"``: the contact solve did not converge after the grain solver's
  maximum number of splits for ``max_unconverged`` steps in a row;
- ``"overlap"`` (opt-in): an interpenetration deeper than ``max_overlap``
  times the smallest radius (grains passing through each other or a wall);
- ``"outside"``: grains left the fluid domain (no fluid force would act on
  them), or crossed a wall plane, or went far out of the boundaries' bounding
  box of a dry scene;
- ``"ksp"``: the fluid's linear solver diverged;
- ``"fluid"``: the fluid step refused finite but invalid input (a porosity
  out of (0, 1], a negative drag coefficient).

Warnings (``logging``, logger ``gransuspension``, rank 0 only): porosity clamped
at some nodes, many grain sub-steps, an unconverged contact solve, an overlap
above ``overlap_warning`` radii; each kind is reported at its 1st, 10th, 100th...
occurrence, with the count.
"""

from __future__ import annotations

import dataclasses
import logging
import math

import numpy as np

__all__ = ["GUARDS", "Guards", "SimulationError", "escaped_grains", "first_nonfinite", "outside_mesh"]

logger = logging.getLogger("gransuspension")

#: The names of the fatal guards (``SimulationError.guard``).
GUARDS = ("nan", "speed", "contact", "overlap", "outside", "ksp", "fluid")


class SimulationError(RuntimeError):
    """A run stopped because its numbers went wrong (the message says what,
    when and where); the outputs and checkpoints written so far are kept.

    Attributes:
        guard: which guard stopped it (one of :data:`GUARDS`, or None).
        time: simulated time [s] of the failure; step: the step number that failed.
        where: a dict locating it (``grain``, ``position``, ``reason``...), or None.
    """

    def __init__(self, message: str, *, guard: str | None = None, time: float | None = None,
                 step: int | None = None, where: dict | None = None):  # fmt: skip
        super().__init__(message)
        self.guard = guard
        self.time = time
        self.step = step
        self.where = where


@dataclasses.dataclass
class Guards:
    """Thresholds of the runtime guards (module docstring).

    Attributes:
        max_unconverged: stop after this many consecutive steps whose contact
            solve did not converge even after the maximum splits (0: never stop,
            only warn).
        max_overlap: stop when an interpenetration exceeds this fraction of the
            smallest grain radius (0 or None: never, the default: a scene may
            start with overlaps that the solver keeps, see ``overlap_recovery``).
        overlap_warning: warn above this fraction of the smallest radius.
        substeps_warning: warn when the grain solver cuts a step into at least
            this many sub-steps (the time step is large for the grains' speed).
        max_speed_factor: stop when a free grain moves faster than this times
            the scene's speed scale (None or 0: never).
        escape: ``"stop"``, ``"warn"`` or ``"off"``: what to do when grains leave
            the domain.
        escape_margin: dry scenes: how far [m] a grain centre may go beyond the
            bounding box of the mesh boundaries before it counts as escaped
            (default: a quarter of the box's largest side plus two radii, so
            grains poured from above a hopper are not flagged).
    """

    max_unconverged: int = 10
    max_overlap: float | None = None
    overlap_warning: float = 0.05
    substeps_warning: int = 64
    max_speed_factor: float | None = 10.0
    escape: str = "stop"
    escape_margin: float | None = None

    def __post_init__(self):
        if not (isinstance(self.max_unconverged, (int, np.integer)) and self.max_unconverged >= 0):
            raise ValueError(f"Guards.max_unconverged={self.max_unconverged!r}: allowed an integer >= 0")
        if self.max_overlap is not None and not (math.isfinite(self.max_overlap) and self.max_overlap >= 0):
            raise ValueError(f"Guards.max_overlap={self.max_overlap!r}: allowed a number >= 0 (fraction of r_min) "
                             "or None")
        factor = self.max_speed_factor
        if factor is not None and not (math.isfinite(factor) and factor >= 0):
            raise ValueError(f"Guards.max_speed_factor={self.max_speed_factor!r}: allowed a number >= 0 or None")
        if not (math.isfinite(self.overlap_warning) and self.overlap_warning > 0):
            raise ValueError(f"Guards.overlap_warning={self.overlap_warning!r}: allowed a number > 0")
        if not (isinstance(self.substeps_warning, (int, np.integer)) and self.substeps_warning >= 1):
            raise ValueError(f"Guards.substeps_warning={self.substeps_warning!r}: allowed an integer >= 1")
        if self.escape not in ("stop", "warn", "off"):
            raise ValueError(f"Guards.escape={self.escape!r}: allowed 'stop', 'warn' or 'off'")
        if self.escape_margin is not None and not (math.isfinite(self.escape_margin) and self.escape_margin >= 0):
            raise ValueError(f"Guards.escape_margin={self.escape_margin!r}: allowed a length >= 0 [m] or None")


def first_nonfinite(*arrays) -> int | None:
    """Index of the first row that is not finite in any of the (N, ...) arrays, or None."""
    bad = None
    for a in arrays:
        a = np.asarray(a)
        if a.size == 0:
            continue
        ok = np.isfinite(a.reshape(a.shape[0], -1)).all(axis=1)
        if not ok.all():
            i = int(np.flatnonzero(~ok)[0])
            bad = i if bad is None else min(bad, i)
    return bad


def boundary_box(boundaries):
    """(lo, hi) [m] of the boundaries' mesh entities at their present
    displacement, or None when there are none (planes only)."""
    if len(boundaries.points) == 0:
        return None
    disp = boundaries.displacement()
    lo = np.full(boundaries.dim, np.inf)
    hi = np.full(boundaries.dim, -np.inf)
    for g in range(len(boundaries.groups)):
        nodes = np.unique(boundaries.entity_nodes[boundaries.entity_group == g])
        nodes = nodes[nodes >= 0]
        if nodes.size:
            p = boundaries.points[nodes] + disp[g]
            lo, hi = np.minimum(lo, p.min(axis=0)), np.maximum(hi, p.max(axis=0))
    if not np.all(np.isfinite(lo)):
        return None
    return lo, hi


def escaped_grains(grains, boundaries, margin: float | None = None, box=None) -> tuple[np.ndarray, str]:
    """Free grains that left a dry scene (or the fluid mesh's box ``box``):

    - the centre beyond a wall plane by more than the grain's radius (it went
      through the wall);
    - the centre further than ``margin`` [m] out of ``box`` or, without one, the
      bounding box of the boundaries' mesh entities (see :class:`Guards`).

    Returns (indices, a short description of the first one's way out)."""
    gr = grains
    free = np.flatnonzero(~gr.fixed)
    if free.size == 0:
        return np.zeros(0, dtype=np.int64), ""
    x, r = gr.x[free], gr.r[free]
    out = np.zeros(free.size, dtype=bool)
    why = ""
    bd = boundaries
    if bd is not None and len(bd.plane_group):
        disp = bd.displacement()
        p = bd.plane_point + disp[bd.plane_group]
        s = np.einsum("kpd,pd->kp", x[:, None, :] - p[None], bd.plane_normal)  # signed distances
        through = s < -r[:, None]
        if through.any():
            k, j = np.argwhere(through)[0]
            why = f"through wall plane {bd.groups[bd.plane_group[j]].name!r}"
            out |= through.any(axis=1)
    if box is None and bd is not None:
        box = boundary_box(bd)
        if box is not None and margin is None:
            margin = 0.25 * float(np.max(box[1] - box[0])) + 2.0 * float(gr.r.max())
    if box is not None:
        lo, hi = np.asarray(box[0], float), np.asarray(box[1], float)
        m = 0.0 if margin is None else float(margin)
        beyond = np.any((x < lo - m) | (x > hi + m), axis=1)
        if beyond.any() and not why:
            why = f"out of the domain's box [{lo.tolist()}, {hi.tolist()}] by more than {m:.3g} m"
        out |= beyond
    return free[out], why


def outside_mesh(coupling) -> np.ndarray:
    """Grains (all ranks' view, collective) whose centre is in no cell of the
    coupling's fluid mesh at their present position, without touching the
    coupling's location cache (:meth:`~gransuspension.coupling.Coupling.outside`)."""
    gr = coupling.grains.grains
    guess = coupling.cell if coupling.cell.shape[0] == gr.n else None
    return coupling.outside(gr.x, guess)


class WarningCounter:
    """Counts suspicious events per kind; says when to report one (1st, 10th, 100th...)."""

    def __init__(self):
        self.counts: dict[str, int] = {}

    def hit(self, kind: str) -> int | None:
        """Count one event of ``kind``; its count when it should be reported, else None."""
        c = self.counts.get(kind, 0) + 1
        self.counts[kind] = c
        return c if (c == 1 or math.log10(c).is_integer()) else None
