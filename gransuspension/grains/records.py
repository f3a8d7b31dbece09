"""What a grain step reports: :class:`StepReport` (its counts) and
:class:`ContactSet` (its contacts, as flat arrays; SI units)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["StepReport", "ContactSet", "empty_contacts"]


@dataclass
class StepReport:
    """What one :meth:`GrainSolver.step` did.

    Attributes
    ----------
    time: simulated time at the end of the step [s].
    contacts: potential contacts (within the alert distance) of the last part.
    active: contacts with a positive normal impulse.
    solves: single-contact solves over the whole step.
    sweeps: solves per contact (``solves / contacts``) of the last part.
    converged: every part's queue emptied.
    splits: deepest splitting level used (0: none).
    substeps: parts the step was cut into before any splitting.
    max_overlap: largest interpenetration after the step [m] (0: none).
    """

    time: float
    contacts: int
    active: int
    solves: int
    sweeps: float
    converged: bool
    splits: int
    substeps: int
    max_overlap: float

    def __str__(self) -> str:
        state = "converged" if self.converged else "NOT converged"
        return (
            f"t={self.time:.6g} s  contacts={self.contacts} (active {self.active})  solves={self.solves} "
            f"({self.sweeps:.1f} sweeps)  {state}  splits={self.splits}  substeps={self.substeps}  "
            f"max overlap={self.max_overlap:.3g} m"
        )


@dataclass
class ContactSet:
    """The contacts of the last part of a step, as flat arrays.

    ``a`` grain index; ``code`` partner code (``< n_grains``: grain ``b``;
    else a boundary entity or plane); ``kind`` (0 grain, 1 plane, 2 segment,
    3 vertex, 4 triangle); ``group`` boundary group (-1: grain); ``normal``
    (M, dim) unit vector from ``a`` to its partner; ``gap`` [m] at the start
    of the part; ``pn``, ``pt`` normal (scalar) and tangential (vector)
    impulses [N s] on the partner (the grain ``a`` gets the opposite);
    ``h`` the part's length [s].
    """

    a: np.ndarray
    code: np.ndarray
    kind: np.ndarray
    group: np.ndarray
    normal: np.ndarray
    gap: np.ndarray
    pn: np.ndarray
    pt: np.ndarray
    h: float
    n_grains: int

    @property
    def impulse(self) -> np.ndarray:
        """(M, dim) total contact impulse on the partner [N s]."""
        return self.pn[:, None] * self.normal + self.pt

    @property
    def force(self) -> np.ndarray:
        """(M, dim) mean contact force on the partner over the part [N]."""
        return self.impulse / self.h

    def grain_forces(self, n: int) -> np.ndarray:
        """(n, dim) the mean contact force [N] (2D: N/m) on each of the ``n``
        grains over the part: minus its contacts' forces as grain ``a``, plus
        them as partner. Zeros when the set was made for another number of
        grains (grains added or removed since)."""
        dim = self.normal.shape[1]
        out = np.zeros((n, dim))
        if len(self) == 0 or self.n_grains != n:
            return out
        f = self.force  # on the partner
        grain = self.code < self.n_grains
        for k in range(dim):
            out[:, k] -= np.bincount(self.a, weights=f[:, k], minlength=n)
            out[:, k] += np.bincount(self.code[grain], weights=f[grain, k], minlength=n)
        return out

    def __len__(self) -> int:
        return len(self.a)


def empty_contacts(dim: int, n_grains: int) -> ContactSet:
    """No contact: the empty :class:`ContactSet` of ``dim`` dimensions among ``n_grains`` grains."""
    i = np.zeros(0, dtype=np.int64)
    return ContactSet(i, i, i, i, np.zeros((0, dim)), np.zeros(0), np.zeros(0), np.zeros((0, dim)), 1.0, n_grains)
