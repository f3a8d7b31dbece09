"""The simulation driver: one object that runs a scene, dry or immersed.

One job: the time loop. It owns no physics: each step it calls the
:class:`~gransuspension.coupling.Coupling` (porosity, G, F), the
:class:`~gransuspension.fluid.FluidSolver`, the coupling again (the fluid force
on each grain) and the :class:`~gransuspension.grains.GrainSolver`; a dry scene
(``fluid=None``) builds no fluid and only steps the grains. It writes outputs
every ``output_every`` steps (ParaView series of grains and contacts; VTX files
of the fluid), prints a progress line, stops on NaN or a failed contact solve
with a message, and leaves what it wrote readable.

A step of an immersed scene (Eq. 20-23)::

    porosity phi^n from x^n, G and F from the Patankar prediction
    fluid:  v^{n+1}, p^{n+1}
    grains: f = -V grad p^{n+1} - gamma' (u_hat - v^{n+1}/phi), then NSCD over dt
            (in ``grain_substeps`` parts, each sub-stepped further by the grain
            solver when grains would move more than its max_displacement)
"""

from __future__ import annotations

import math
import sys
import time
import typing
from collections.abc import Callable
from pathlib import Path

import numpy as np

from gransuspension.grains import GrainSolver, StepReport

__all__ = ["Simulation", "SimulationError", "StepInfo"]


class SimulationError(RuntimeError):
    """A run stopped because its numbers went wrong (the message says what,
    when and where); the outputs written so far are kept."""


class StepInfo(typing.NamedTuple):
    """One step of :class:`Simulation`.

    Attributes:
        step: step number (1 for the first); time: time at its end [s].
        grains: the grain solver's report of its last part.
        fluid: the fluid step's info (None when dry); coupling: the coupling's
            info (None when dry).
        seconds: wall time of the step [s].
    """

    step: int
    time: float
    grains: StepReport
    fluid: typing.Any
    coupling: typing.Any
    seconds: float


class Simulation:
    """Run grains (and a fluid) through time.

    Args:
        grains: the :class:`~gransuspension.grains.GrainSolver`.
        fluid: a :class:`~gransuspension.fluid.FluidSolver` (built with
            ``varying_porosity=True, interaction=True``) or ``None`` for a dry scene.
        output: directory of the outputs, or ``None`` for none.
        output_every: write outputs every this many steps (0: only at the end of
            :meth:`run`).
        progress_every: print a progress line every this many steps (0: never);
            under MPI only rank 0 prints.
        grain_substeps: grain parts per fluid step (>= 1).
        extra_forces: optional ``f(simulation) -> (N, dim)`` [N] (2D: N/m)
            forces on the grains besides gravity and the fluid, called each step.
        min_porosity: passed to the :class:`~gransuspension.coupling.Coupling`.
        log: where progress lines go (default: standard output).
    """

    def __init__(
        self,
        grains: GrainSolver,
        fluid=None,
        *,
        output=None,
        output_every: int = 0,
        progress_every: int = 0,
        grain_substeps: int = 1,
        extra_forces: Callable | None = None,
        min_porosity: float = 0.05,
        log: typing.TextIO | None = None,
    ):
        if not isinstance(grains, GrainSolver):
            raise TypeError(f"grains must be a GrainSolver, got {type(grains).__name__}")
        for name, value, low in (("output_every", output_every, 0), ("progress_every", progress_every, 0),
                                 ("grain_substeps", grain_substeps, 1)):  # fmt: skip
            if not (isinstance(value, (int, np.integer)) and value >= low):
                raise ValueError(f"{name}={value!r}: allowed an integer >= {low}")
        self.grains = grains
        self.fluid = fluid
        self.coupling = None
        self.comm = None
        if fluid is not None:
            from gransuspension.coupling import Coupling

            self.coupling = Coupling(grains, fluid, min_porosity=min_porosity)
            self.comm = fluid.comm
            if abs(fluid.t - grains.time) > 1e-12 * max(1.0, abs(grains.time)):
                raise ValueError(f"fluid time {fluid.t!r} s and grain time {grains.time!r} s differ")
        self.rank = 0 if self.comm is None else self.comm.rank
        self.output = None if output is None else Path(output)
        self.output_every = int(output_every)
        self.progress_every = int(progress_every)
        self.grain_substeps = int(grain_substeps)
        self.extra_forces = extra_forces
        self.log = log
        self.step_count = 0
        self.last: StepInfo | None = None
        self._writers = None

    @property
    def time(self) -> float:
        """Present time [s]."""
        return self.grains.time

    # ----------------------------------------------------------------- steps
    def step(self, dt: float) -> StepInfo:
        """Advance the scene by ``dt`` [s] > 0 (one fluid step)."""
        if not (isinstance(dt, (int, float, np.floating)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt={dt!r}: allowed a finite number > 0 [s]")
        tic = time.perf_counter()
        gs = self.grains
        n, dim = gs.grains.n, gs.dim
        extra = None
        if self.extra_forces is not None:
            extra = np.asarray(self.extra_forces(self), dtype=float)
            if extra.shape != (n, dim):
                raise ValueError(f"extra_forces returned shape {extra.shape}: allowed ({n}, {dim}) [N]")
        fluid_info = coupling_info = None
        forces = extra
        if self.fluid is not None:
            coupling_info = self.coupling.prepare(dt, extra)
            fluid_info = self.fluid.step(dt)
            f = self.coupling.grain_forces()
            forces = f if extra is None else f + extra
        if forces is not None and not np.all(np.isfinite(forces)):
            bad = int(np.flatnonzero(~np.isfinite(forces).all(axis=1))[0])
            raise SimulationError(
                f"non-finite force on grain {bad} at x={gs.grains.x[bad].tolist()} at t={gs.time:.6g} s "
                f"(step {self.step_count + 1})"
            )
        h = dt / self.grain_substeps
        report = None
        u_before = gs.grains.u.copy() if self.fluid is not None else None
        for _ in range(self.grain_substeps):
            report = gs.step(h, forces)
        if self.fluid is not None:
            self.coupling.record_step(dt, u_before, forces)
            # the grain solver's time is the reference: keep the fluid on it
            self.fluid.t = gs.time
        if not (np.all(np.isfinite(gs.grains.x)) and np.all(np.isfinite(gs.grains.u))):
            raise SimulationError(f"grain positions or velocities became non-finite at t={gs.time:.6g} s")
        self.step_count += 1
        info = StepInfo(self.step_count, gs.time, report, fluid_info, coupling_info, time.perf_counter() - tic)
        self.last = info
        return info

    def run(self, t_end: float, dt: float, callback: Callable | None = None) -> StepInfo | None:
        """Step until ``t_end`` [s] with steps ``dt`` [s] (the last one shortened
        to land on t_end); ``callback(simulation, info)`` after every step.
        Writes outputs every ``output_every`` steps and at the end."""
        if not (math.isfinite(t_end) and t_end > self.time):
            raise ValueError(f"t_end={t_end!r}: allowed a time after the present one ({self.time:g} s)")
        if not (isinstance(dt, (int, float, np.floating)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt={dt!r}: allowed a finite number > 0 [s]")
        n_steps = int(math.ceil((t_end - self.time) / dt - 1e-9))
        start = time.perf_counter()
        if self.output is not None and self.step_count == 0:
            self.write()
        info = None
        try:
            for k in range(1, n_steps + 1):
                h = min(dt, t_end - self.time) if k == n_steps else dt
                info = self.step(h)
                if callback is not None:
                    callback(self, info)
                if self.output is not None and self.output_every and self.step_count % self.output_every == 0:
                    self.write()
                if self.progress_every and (k % self.progress_every == 0 or k == n_steps):
                    self._progress(info, k, n_steps, time.perf_counter() - start)
        finally:
            if self.output is not None and info is not None and not (
                self.output_every and self.step_count % self.output_every == 0
            ):
                self.write()
        return info

    # --------------------------------------------------------------- outputs
    def write(self) -> None:
        """Write the present state to the output directory (grains and
        contacts as ``.pvd`` series, the fluid as VTX ``.bp``)."""
        if self.output is None:
            return
        if self._writers is None:
            from gransuspension.io import GrainWriter

            grain_writer = GrainWriter(self.output) if self.rank == 0 else None
            fluid_writer = self.fluid.output(self.output) if self.fluid is not None else None
            self._writers = (grain_writer, fluid_writer)
        grain_writer, fluid_writer = self._writers
        if grain_writer is not None:
            grain_writer.write(self.grains)
        if fluid_writer is not None:
            fluid_writer.write(self.time)

    def close(self) -> None:
        """Close the output files."""
        if self._writers is not None and self._writers[1] is not None:
            self._writers[1].close()
        self._writers = None

    def _progress(self, info: StepInfo, k: int, n: int, elapsed: float) -> None:
        if self.rank != 0:
            return
        r = info.grains
        left = elapsed / k * (n - k)
        line = (
            f"step {info.step} t={info.time:.4g} s [{k}/{n}, {elapsed:.1f} s, ~{left:.0f} s left]  "
            f"contacts {r.contacts} active {r.active} sweeps {r.sweeps:.1f}"
            f"{'' if r.converged else ' NOT CONVERGED'} overlap {r.max_overlap:.2e} m"
        )
        if info.fluid is not None:
            line += f"  fluid its {info.fluid.iterations} phi_min {info.coupling.min_porosity:.3f}"
        print(line, file=self.log or sys.stdout, flush=True)
