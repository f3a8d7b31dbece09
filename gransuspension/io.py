"""Output that ParaView opens: VTK XML files (.vtu) gathered in a .pvd time series.

:class:`GrainWriter` writes, every call, two unstructured grids:

* ``grains_NNNNNN.vtu``: one vertex per grain with ``radius`` [m],
  ``velocity`` [m/s], ``omega`` [rad/s], ``fixed`` (0/1) — in ParaView, a
  *Glyph* filter with a sphere source scaled by ``radius`` shows the grains;
* ``contacts_NNNNNN.vtu``: one line per active grain-grain contact, between
  the two centres, with the contact ``force`` vector [N] (2D: N/m) and its
  norm ``force_norm`` — the contact network of the paper's Fig. 4;

and keeps ``grains.pvd`` and ``contacts.pvd`` up to date after each write, so
a run stopped at any time leaves a readable series. Files are written to a
temporary name and renamed, so no half-written file is ever referenced.
Data are raw little-endian binary in an appended section (compact, exact).

:class:`RunOutputs` holds the writers of one run (grains, and the fluid's VTX
files) and what a restart needs to go on with their series;
:func:`progress_line` is the line a run prints every few steps.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

__all__ = ["write_vtu", "PVDSeries", "GrainWriter", "RunOutputs", "progress_line"]

_VTK_VERTEX, _VTK_LINE = 1, 3


def _as3(points: np.ndarray) -> np.ndarray:
    p = np.zeros((len(points), 3))
    p[:, : points.shape[1]] = points
    return p


def write_vtu(path, points, cells, cell_type, point_data=None, cell_data=None) -> None:
    """Write an unstructured grid (one cell type) as VTK XML with appended raw data.

    points: (n, 2|3) coordinates [m]; cells: (m, k) point indices;
    point_data / cell_data: dicts name -> (n,) or (n, c) arrays (2-component
    vectors are padded to 3 so ParaView treats them as vectors).
    """
    path = Path(path)
    pts = _as3(np.asarray(points, dtype=float))
    cells = np.asarray(cells, dtype=np.int64)
    cells = cells.reshape(-1, 1) if cells.ndim == 1 else cells
    blocks: list[bytes] = []
    offset = 0

    def add(arr: np.ndarray, name: str, vtype: str, ncomp: int) -> str:
        nonlocal offset
        raw = np.ascontiguousarray(arr).astype("<" + arr.dtype.str[1:], copy=False).tobytes()
        blocks.append(np.uint64(len(raw)).tobytes() + raw)
        tag = (
            f'<DataArray type="{vtype}" Name="{name}" NumberOfComponents="{ncomp}" '
            f'format="appended" offset="{offset}"/>'
        )
        offset += 8 + len(raw)
        return tag

    def data_section(data, tag):
        if not data:
            return ""
        parts = []
        for name, arr in data.items():
            a = np.asarray(arr)
            if a.dtype == bool:
                a = a.astype(np.uint8)
            if a.ndim == 2 and a.shape[1] == 2:
                a = _as3(a)
            ncomp = 1 if a.ndim == 1 else a.shape[1]
            vtype = {"f": "Float64", "i": "Int64", "u": "UInt8"}[a.dtype.kind]
            a = a.astype({"f": np.float64, "i": np.int64, "u": np.uint8}[a.dtype.kind])
            parts.append(add(a, name, vtype, ncomp))
        return f"<{tag}>" + "".join(parts) + f"</{tag}>"

    pd = data_section(point_data, "PointData")
    cd = data_section(cell_data, "CellData")
    ptag = add(pts, "Points", "Float64", 3)
    conn = add(cells.ravel(), "connectivity", "Int64", 1)
    offs = add(np.arange(1, len(cells) + 1, dtype=np.int64) * cells.shape[1], "offsets", "Int64", 1)
    types = add(np.full(len(cells), cell_type, dtype=np.uint8), "types", "UInt8", 1)
    xml = (
        '<?xml version="1.0"?>\n'
        '<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian" header_type="UInt64">\n'
        f'<UnstructuredGrid><Piece NumberOfPoints="{len(pts)}" NumberOfCells="{len(cells)}">'
        f"{pd}{cd}<Points>{ptag}</Points><Cells>{conn}{offs}{types}</Cells></Piece></UnstructuredGrid>\n"
        '<AppendedData encoding="raw">_'
    )
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(xml.encode())
        for b in blocks:
            f.write(b)
        f.write(b"\n</AppendedData>\n</VTKFile>\n")
    os.replace(tmp, path)


class PVDSeries:
    """A ParaView collection (.pvd) listing files by time; rewritten atomically."""

    def __init__(self, path):
        self.path = Path(path)
        self.entries: list[tuple[float, str]] = []

    def add(self, time: float, filename: str) -> None:
        self.entries.append((float(time), filename))
        body = "".join(f'<DataSet timestep="{t:.12g}" part="0" file="{f}"/>\n' for t, f in self.entries)
        text = (
            '<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n'
            f"<Collection>\n{body}</Collection>\n</VTKFile>\n"
        )
        tmp = self.path.with_name(self.path.name + ".tmp")
        tmp.write_text(text)
        os.replace(tmp, self.path)


class GrainWriter:
    """Write the grains and their contact network every call (see module docstring).

    Parameters
    ----------
    directory: output folder (created).
    prefix: file name prefix (``grains``/``contacts`` by default).
    """

    def __init__(self, directory, prefix: str = ""):
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.prefix = prefix
        self.grains_series = PVDSeries(self.directory / f"{prefix}grains.pvd")
        self.contacts_series = PVDSeries(self.directory / f"{prefix}contacts.pvd")
        self.count = 0

    def write(self, solver) -> None:
        """Write the state of ``solver`` (a GrainSolver) at its current time."""
        g = solver.grains
        name = f"{self.prefix}grains_{self.count:06d}.vtu"
        omega = g.omega if g.dim == 3 else g.omega.reshape(-1, 1)
        write_vtu(
            self.directory / name,
            g.x,
            np.arange(g.n).reshape(-1, 1),
            _VTK_VERTEX,
            point_data={"radius": g.r, "velocity": g.u, "omega": omega, "fixed": g.fixed},
        )
        self.grains_series.add(solver.time, name)
        a, b, f = solver.contact_forces()
        cname = f"{self.prefix}contacts_{self.count:06d}.vtu"
        pts = np.concatenate([g.x[a], g.x[b]]) if len(a) else np.zeros((0, g.dim))
        lines = np.column_stack([np.arange(len(a)), len(a) + np.arange(len(a))])
        write_vtu(
            self.directory / cname,
            pts,
            lines,
            _VTK_LINE,
            cell_data={"force": f, "force_norm": np.linalg.norm(f, axis=1)},
        )
        self.contacts_series.add(solver.time, cname)
        self.count += 1

    def state_dict(self) -> dict:
        """The series so far (``count``, the ``grains`` and ``contacts`` entries)."""
        return {"count": self.count, "grains": list(self.grains_series.entries),
                "contacts": list(self.contacts_series.entries)}  # fmt: skip

    def load_state_dict(self, state: dict) -> None:
        """Go on with the series of a :meth:`state_dict` (the next file numbers after it)."""
        self.count = state["count"]
        self.grains_series.entries = list(state["grains"])
        self.contacts_series.entries = list(state["contacts"])


class RunOutputs:
    """The output files of a run in ``directory``: the grains and contacts
    (:class:`GrainWriter`, on rank 0) and the fluid (its VTX ``.bp`` files,
    :meth:`~gransuspension.fluid.FluidSolver.output`), opened at the first
    :meth:`write`. After a restart (:meth:`load_state_dict`) the grain series
    goes on where it was and the fluid's files get a ``_from_<step>`` suffix
    (a VTX file cannot be appended to).
    """

    def __init__(self, directory, rank: int = 0):
        self.directory = Path(directory)
        self.rank = rank
        self._grains: GrainWriter | None = None
        self._fluid = None
        self._open = False
        self._restored: dict | None = None

    def write(self, grain_solver, fluid, time: float, step: int) -> None:
        """Write the present state: ``grain_solver``'s grains and contacts, and
        ``fluid`` (or None) at ``time`` [s]; ``step``: the step count (the
        suffix of a restarted fluid series)."""
        if not self._open:
            restored = self._restored or {}
            if self.rank == 0:
                self._grains = GrainWriter(self.directory)
                if restored.get("grain_writer"):
                    self._grains.load_state_dict(restored["grain_writer"])
            if fluid is not None:
                suffix = f"_from_{step:06d}" if restored.get("written") else ""
                self._fluid = fluid.output(self.directory, suffix=suffix) if suffix else fluid.output(self.directory)
            self._open = True
        view = grain_solver.output_view()  # collective when the grains are distributed (gathered at output only)
        if self._grains is not None:
            self._grains.write(view)
        if self._fluid is not None:
            self._fluid.write(time)

    def close(self) -> None:
        """Close the files (a later :meth:`write` opens new ones, going on with the series)."""
        if self._fluid is not None:
            self._fluid.close()
        if self._open:
            self._restored = self.state_dict()
        self._grains = self._fluid = None
        self._open = False

    def state_dict(self) -> dict:
        """``grain_writer`` (the grain series, or None) and ``written`` (whether anything was written)."""
        if self._grains is not None:
            return {"grain_writer": self._grains.state_dict(), "written": True}
        restored = self._restored or {}
        return {"grain_writer": restored.get("grain_writer"), "written": self._open or bool(restored.get("written"))}

    def load_state_dict(self, state: dict) -> None:
        """Go on with the series of a :meth:`state_dict` at the next :meth:`write`."""
        self.close()
        self._restored = dict(state)


def progress_line(info, k: int, n: int, elapsed: float) -> str:
    """The progress line of step ``k`` of ``n`` of a run (a
    :class:`~gransuspension.simulation.StepInfo`), ``elapsed`` [s] since its
    start: the time, the share done, the time left, the contact solve (and the
    fluid's iterations and lowest porosity)."""
    r = info.grains
    left = elapsed / k * (n - k)
    eta = f"~{left:.0f} s left"
    if left >= 120:
        eta = f"~{int(left // 3600)}h{int(left % 3600 // 60):02d}m left ({left:.0f} s)"
    line = (
        f"step {info.step} t={info.time:.4g} s [{k}/{n} {100 * k / n:.0f}%, {elapsed:.1f} s, {eta}]  "
        f"contacts {r.contacts} active {r.active} sweeps {r.sweeps:.1f}"
        f"{'' if r.converged else ' NOT CONVERGED'} overlap {r.max_overlap:.2e} m"
    )
    if info.fluid is not None:
        line += f"  fluid its {info.fluid.iterations} phi_min {info.coupling.min_porosity:.3f}"
    return line


def print_progress(line: str, log=None) -> None:
    """Print a progress line to ``log``: a ``logging.Logger`` (at level INFO),
    a text stream, or None (standard output). The caller prints on one rank."""
    import logging
    import sys

    if isinstance(log, logging.Logger):
        log.info(line)
    else:
        print(line, file=log or sys.stdout, flush=True)
