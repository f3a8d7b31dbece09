"""The DFG cylinder benchmarks: definitions, reference values and the quantities
measured from a run, shared by both codes' runners (numpy only).

Schaefer & Turek, "Benchmark computations of laminar flow around a cylinder",
Notes Numer. Fluid Mech. 52 (1996) 547-566: rho = 1 kg/m^3, nu = 1e-3 m^2/s,
cylinder D = 0.1 m, parabolic inflow of maximum U_m, do-nothing outflow;
C_D = 2 F_x / (rho U^2 D [H in 3D]), C_L the same with F_y, U the mean inflow
velocity (2 U_m / 3 in 2D, 4 U_m / 9 in 3D), Delta p = p(x_a) - p(x_e).

- "DFG 2D-1" (steady, U_m = 0.3, Re = 20): reference values of John & Matthies
  (Int. J. Numer. Meth. Fluids 37, 2001, the finest Q2/P1disc results):
  C_D = 5.57953523384, C_L = 0.010618937712, Delta p = 0.11752016697.
- "DFG 2D-2" (periodic, U_m = 1.5, Re = 100): the ranges of Schaefer & Turek,
  C_D,max in [3.22, 3.24], C_L,max in [0.99, 1.01], St = f D / U in [0.295, 0.305];
  the reference is the middle of each range.
- "DFG 2D-3" (time-dependent inflow U_m(t) = 1.5 sin(pi t / 8) m/s on
  t in [0, 8] s from rest, Re = U D / nu up to 100 at t = 4 s; C_D, C_L with the
  largest mean inflow velocity, U = 1 m/s): the reference values of V. John,
  "Reference values for drag and lift of a two-dimensional time-dependent flow
  around a cylinder", Int. J. Numer. Meth. Fluids 44 (2004) 777-788,
  doi:10.1002/fld.679, eqs. 8-10: C_D,max = 2.950921575 (at t = 3.93625 s,
  error < 5e-7), C_L,max = 0.47795 (at t = 5.693125 s, error <= 1e-4),
  Delta p(8 s) = -0.1116 Pa (error < 1e-4).
- "DFG 3D-1Z" (steady, U_m = 0.45, Re = 20): the ranges of Schaefer & Turek,
  C_D in [6.05, 6.25], C_L in [0.008, 0.010], Delta p in [0.165, 0.175]; the
  reference is the middle of each range.
"""

from __future__ import annotations

import numpy as np

RHO, NU, D, H = 1.0, 1e-3, 0.1, 0.41

CASES = {
    "DFG 2D-1": dict(dim=2, u_max=0.3, steady=True, points=((0.15, 0.2), (0.25, 0.2)),
                     reference={"C_D": 5.57953523384, "C_L": 0.010618937712, "Delta p": 0.11752016697}),
    "DFG 2D-2": dict(dim=2, u_max=1.5, steady=False, points=((0.15, 0.2), (0.25, 0.2)),
                     reference={"C_D,max": 3.23, "C_L,max": 1.00, "St": 0.300},
                     ranges={"C_D,max": (3.22, 3.24), "C_L,max": (0.99, 1.01), "St": (0.295, 0.305)}),
    "DFG 2D-3": dict(dim=2, u_max=1.5, steady=False, inflow_half_period=8.0, points=((0.15, 0.2), (0.25, 0.2)),
                     reference={"C_D,max": 2.950921575, "C_L,max": 0.47795, "Delta p(8 s)": -0.1116}),
    "DFG 3D-1Z": dict(dim=3, u_max=0.45, steady=True, points=((0.45, 0.2, 0.205), (0.55, 0.2, 0.205)),
                      reference={"C_D": 6.15, "C_L": 0.009, "Delta p": 0.170},
                      ranges={"C_D": (6.05, 6.25), "C_L": (0.008, 0.010), "Delta p": (0.165, 0.175)}),
}  # fmt: skip


def inflow_factor(case: str, t: float) -> float:
    """The inflow's time factor at ``t`` [s]: sin(pi t / T) on the cases with an
    ``inflow_half_period`` T [s] (DFG 2D-3), 1 otherwise."""
    period = CASES[case].get("inflow_half_period")
    return 1.0 if period is None else float(np.sin(np.pi * t / period))


def inflow(case: str):
    """The inflow's x velocity [m/s], ``u(x, t)``: points x (3, N) or (N, 3) given
    as rows, time t [s] (:func:`inflow_factor`)."""
    c = CASES[case]
    um, dim = c["u_max"], c["dim"]

    def u(x, t: float = 0.0):
        y = x[1]
        if dim == 2:
            return inflow_factor(case, t) * 4.0 * um * y * (H - y) / H**2
        z = x[2]
        return inflow_factor(case, t) * 16.0 * um * y * z * (H - y) * (H - z) / H**4

    return u


def mean_velocity(case: str) -> float:
    c = CASES[case]
    return c["u_max"] * (2.0 / 3.0 if c["dim"] == 2 else 4.0 / 9.0)


def coefficients(case: str, force: np.ndarray) -> tuple[float, float]:
    """(C_D, C_L) of a force [N] (2D: N/m)."""
    u = mean_velocity(case)
    scale = 2.0 / (RHO * u**2 * D * (H if CASES[case]["dim"] == 3 else 1.0))
    return float(scale * force[0]), float(scale * force[1])


def periodic_values(case: str, t: np.ndarray, cd: np.ndarray, cl: np.ndarray, periods: int = 2) -> dict:
    """C_D,max, C_L,max over the last ``periods`` lift periods and the Strouhal
    number f D / U from the mean period between the lift's upward zero crossings
    (linear interpolation); None values when fewer than periods + 1 crossings."""
    t, cd, cl = map(np.asarray, (t, cd, cl))
    late = cl[int(0.6 * len(cl)) :]  # the lift's middle line from the last 40 % (after the start)
    s = cl - 0.5 * (late.max() + late.min()) if len(late) else cl
    up = np.nonzero((s[:-1] < 0) & (s[1:] >= 0))[0]
    if len(up) < periods + 1:
        return {"C_D,max": None, "C_L,max": None, "St": None}
    tc = t[up] - s[up] * (t[up + 1] - t[up]) / (s[up + 1] - s[up])
    last = tc[-(periods + 1) :]
    window = (t >= last[0]) & (t <= last[-1])
    period = float(np.mean(np.diff(last)))
    return {"C_D,max": float(cd[window].max()), "C_L,max": float(cl[window].max()),
            "St": D / (period * mean_velocity(case))}  # fmt: skip


def peak(t: np.ndarray, f: np.ndarray) -> float:
    """The largest value of the samples f(t), refined by the parabola through the
    discrete maximum and its two neighbours (the discrete maximum at an end)."""
    i = int(np.argmax(f))
    if i == 0 or i == len(f) - 1:
        return float(f[i])
    (t0, t1, t2), (f0, f1, f2) = t[i - 1 : i + 2], f[i - 1 : i + 2]
    a = np.polyfit([t0 - t1, 0.0, t2 - t1], [f0, f1, f2], 2)
    return float(f1 if a[0] >= 0 else a[2] - a[1] ** 2 / (4 * a[0]))


def transient_values(case: str, t: np.ndarray, cd: np.ndarray, cl: np.ndarray, dp: np.ndarray) -> dict:
    """DFG 2D-3's quantities: C_D,max and C_L,max over the run (:func:`peak`) and
    Delta p at the end of the inflow's half period T (8 s; None when the run
    stopped before it)."""
    end = CASES[case]["inflow_half_period"]
    done = abs(t[-1] - end) <= 1e-9 * end
    return {"C_D,max": peak(t, cd), "C_L,max": peak(t, cl), "Delta p(8 s)": float(dp[-1]) if done else None}


def summarise(case: str, series: list[tuple]) -> dict:
    """The benchmark's quantities from a run's (t, C_D, C_L, Delta p) per step:
    the last step's values (steady), :func:`transient_values` (a time-dependent
    inflow) or :func:`periodic_values`; None when missing."""
    t, cd, cl, dp = map(np.array, zip(*series))
    if CASES[case]["steady"]:
        values = {"C_D": cd[-1], "C_L": cl[-1], "Delta p": dp[-1]}
    elif "inflow_half_period" in CASES[case]:
        values = transient_values(case, t, cd, cl, dp)
    else:
        values = periodic_values(case, t, cd, cl)
    return {k: (None if v is None else float(v)) for k, v in values.items()}
