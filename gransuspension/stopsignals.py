"""Stop a run cleanly on SIGTERM or SIGINT: the flag a signal sets, agreed over the ranks.

One job: while a :meth:`~gransuspension.simulation.Simulation.run` with
checkpoints is in progress, SIGTERM and SIGINT (a batch system's time limit,
Ctrl-C) only set a flag; the driver reads it after each step
(:meth:`StopSignals.requested`, a max-allreduce, so that a signal that reached
one rank stops all of them after the same step), checkpoints and returns. A
second signal stops at once (``KeyboardInterrupt``). Handlers are installed
from the main thread only, and the previous ones put back at the end.
"""

from __future__ import annotations

import signal
import threading

__all__ = ["StopSignals"]


class StopSignals:
    """The stop flag of a run (module docstring).

    Attributes
    ----------
    signum
        the number of the signal received (on any rank, once :meth:`requested`
        has run), or None.
    """

    def __init__(self):
        self.signum: int | None = None
        self._old: dict | None = None

    def install(self) -> None:
        """Catch SIGTERM and SIGINT until :meth:`restore` (nothing outside the main thread)."""
        self.signum = None
        self._old = None
        if threading.current_thread() is not threading.main_thread():
            return

        def handler(signum, frame):
            if self.signum is not None:  # a second signal: stop now
                raise KeyboardInterrupt(f"second {signal.Signals(signum).name}")
            self.signum = signum

        self._old = {}
        for s in (signal.SIGTERM, signal.SIGINT):
            try:
                self._old[s] = signal.signal(s, handler)
            except (ValueError, OSError):  # pragma: no cover
                pass

    def restore(self) -> None:
        """Put the handlers that were there before :meth:`install` back."""
        if self._old:
            for s, h in self._old.items():
                signal.signal(s, h)
        self._old = None

    def requested(self, comm=None) -> bool:
        """Whether a signal asked to stop, on this rank or (``comm``, collective) on any."""
        if comm is not None and comm.size > 1:
            from mpi4py import MPI

            got = comm.allreduce(int(self.signum or 0), op=MPI.MAX)
            if got and self.signum is None:
                self.signum = got
            return bool(got)
        return self.signum is not None

    @property
    def name(self) -> str:
        """The received signal's name ("SIGTERM"), or "signal"."""
        return signal.Signals(self.signum).name if self.signum else "signal"
