"""VTK output: the files hold exactly the arrays written (read back here)."""

import re
import xml.etree.ElementTree as ET

import numpy as np

from gransuspension import GrainSolver, Grains
from gransuspension.io import GrainWriter


def read_appended(path):
    """A minimal reader of our appended-raw VTU files: name -> array."""
    raw = path.read_bytes()
    head, _, tail = raw.partition(b'<AppendedData encoding="raw">_')
    root = ET.fromstring(head.decode().rsplit("\n", 1)[0] + "</VTKFile>")
    out = {}
    for da in root.iter("DataArray"):
        off = int(da.get("offset"))
        n = int(np.frombuffer(tail[off : off + 8], dtype="<u8")[0])
        dtype = {"Float64": "<f8", "Int64": "<i8", "UInt8": "u1"}[da.get("type")]
        arr = np.frombuffer(tail[off + 8 : off + 8 + n], dtype=dtype)
        out[da.get("Name")] = arr.reshape(-1, int(da.get("NumberOfComponents")))
    return out


def test_grain_and_contact_files_round_trip(tmp_path):
    g = Grains(2)
    g.add([[0.0, 0.0], [2.0e-3, 0.0]], [1e-3, 1e-3], 2500, [[0.3, 0.0], [0.0, 0.0]])
    s = GrainSolver(g, tolerance=1e-12)
    dt = 2e-4  # one part: no sub-steps
    assert s.step(dt).substeps == 1
    w = GrainWriter(tmp_path)
    w.write(s)
    grains = read_appended(tmp_path / "grains_000000.vtu")
    np.testing.assert_array_equal(grains["radius"][:, 0], g.r)
    np.testing.assert_array_equal(grains["Points"][:, :2], g.x)
    np.testing.assert_array_equal(grains["velocity"][:, :2], g.u)
    contacts = read_appended(tmp_path / "contacts_000000.vtu")
    a, b, f = s.contact_forces()
    assert len(a) == 1
    # the force of the inelastic impact: reduced mass x approach velocity / dt
    m_red = g.m[0] / 2
    np.testing.assert_allclose(contacts["force"][0, :2], [m_red * 0.3 / dt, 0.0], rtol=1e-12, atol=1e-12)
    assert re.search(r'file="grains_000000.vtu"', (tmp_path / "grains.pvd").read_text())
