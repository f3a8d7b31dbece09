"""UFL forms of gransuspension (pure UFL: no mesh or PETSc imports).

Installed as :mod:`gransuspension.forms` (setuptools ``package-dir``).
"""

from .vans import Outlet, VANSForms, schur_approximation, split_velocity_pressure, stabilisation, vans_step

__all__ = ["Outlet", "VANSForms", "schur_approximation", "split_velocity_pressure", "stabilisation", "vans_step"]
