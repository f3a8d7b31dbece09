r"""The drag law of the coupling (Eq. 19): one grain's drag coefficient in a packing.

:math:`\gamma = \phi^{-1.8} A \frac{\rho_f}{2}(0.63\sqrt{|U|} +
4.8\sqrt{\eta/(\rho_f d\phi)})^2` with :math:`U = u - v/\phi` the slip, d the
diameter and A the frontal area: :math:`\pi d^2/4` in 3D; in 2D a disk is a
cylinder of unit depth, A = d per metre (MigFlow 1.4's convention, checked
against it: the drag then is N per metre).
"""

from __future__ import annotations

import numpy as np

__all__ = ["drag_coefficient"]


def drag_coefficient(d, slip, phi, rho, eta, dim: int) -> np.ndarray:
    r"""Drag coefficient gamma of Eq. 19 (Dallavalle with the porosity correction).

    Parameters
    ----------
    d
        grain diameters [m] (N,).
    slip
        norms of the slip velocity :math:`|u - v/\phi|` [m/s] (N,).
    phi
        porosity at the grains (-) (N,).
    rho
        fluid density [kg/m^3].
    eta
        dynamic viscosity [Pa s].
    dim
        2 (disks: frontal area d per metre of depth) or 3 (spheres: pi d^2/4).

    Returns
    -------
        gamma (N,) [kg/s] (2D: kg/(s m)): the drag force is gamma times the slip.
    """
    d = np.asarray(d, dtype=float)
    area = np.pi * d**2 / 4.0 if dim == 3 else d
    root = 0.63 * np.sqrt(slip) + 4.8 * np.sqrt(eta / (rho * d * phi))
    return phi**-1.8 * area * 0.5 * rho * root**2
