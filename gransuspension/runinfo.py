"""What a :class:`~gransuspension.simulation.Simulation` reports: a step (:class:`StepInfo`), a restart
(:class:`RestartInfo`).

Plain records (named tuples); :func:`step_info_to_plain` and
:func:`step_info_from_plain` turn a step's record into the plain data of a
checkpoint (dicts of numbers) and back.
"""

from __future__ import annotations

import typing
from pathlib import Path

from gransuspension.checkpoint import plain_record
from gransuspension.grains import StepReport

__all__ = ["RestartInfo", "StepInfo", "step_info_from_plain", "step_info_to_plain"]


class StepInfo(typing.NamedTuple):
    """One step of :class:`~gransuspension.simulation.Simulation`.

    Attributes
    ----------
    step
        step number (1 for the first); time: time at its end [s].
    grains
        the grain solver's report of its last part.
    fluid
        the fluid step's info (None when dry); coupling: the coupling's
        info (None when dry).
    seconds
        wall time of the step [s].
    """

    step: int
    time: float
    grains: StepReport
    fluid: typing.Any
    coupling: typing.Any
    seconds: float


class RestartInfo(typing.NamedTuple):
    """What :meth:`~gransuspension.simulation.Simulation.restart` loaded: the checkpoint's ``path``, its
    ``step`` and ``time`` [s], and the parameters that ``changed`` since it
    was written (``"name: old -> new"``)."""

    path: Path
    step: int
    time: float
    changed: list


def step_info_to_plain(info: StepInfo | None) -> dict | None:
    """A :class:`StepInfo` as plain data (its reports as dicts), for a checkpoint; None stays None."""
    if info is None:
        return None
    return {"step": int(info.step), "time": float(info.time),
            "grains": plain_record(info.grains), "fluid": plain_record(info.fluid),
            "coupling": plain_record(info.coupling), "seconds": float(info.seconds)}  # fmt: skip


def step_info_from_plain(d: dict | None) -> StepInfo | None:
    """The :class:`StepInfo` of :func:`step_info_to_plain`'s data (TypeError on another layout)."""
    if d is None:
        return None
    from gransuspension.coupling import CouplingInfo
    from gransuspension.fluid.solver import FluidStepInfo

    return StepInfo(d["step"], d["time"], None if d["grains"] is None else StepReport(**d["grains"]),
                    None if d["fluid"] is None else FluidStepInfo(**d["fluid"]),
                    None if d["coupling"] is None else CouplingInfo(**d["coupling"]), d["seconds"])  # fmt: skip
