"""Build the test units of this folder (units.c, Lag.xml, Link.xml) into FMUs with the
project's compiler flags (:data:`orchestrator.cosim.fmubuild.CFLAGS`) and the FMI 2.0
headers that fmpy ships.  Used by tests/cosim/test_coupling_order.py."""

from __future__ import annotations

import os
import platform
import subprocess
import zipfile
from pathlib import Path

import fmpy

from orchestrator.cosim import fmubuild

HERE = Path(__file__).resolve().parent
KINDS = ("Lag", "Link")


def _platform() -> str:
    m = platform.machine().lower()
    return {"x86_64": "linux64", "amd64": "linux64"}.get(m, f"{m}-linux")


def build(kind: str, out: Path) -> Path:
    """Compile and pack the unit ``kind`` ("Lag" or "Link") into ``out/<kind>.fmu``.

    Parameters
    ----------
    kind : str
    out : Path
        A folder (created).

    Returns
    -------
    Path
    """
    if kind not in KINDS:
        raise ValueError(f"kind = {kind!r} must be one of {KINDS}")
    out.mkdir(parents=True, exist_ok=True)
    so = out / f"{kind}.so"
    headers = Path(fmpy.__file__).parent / "c-code"
    cc = os.environ.get("CC", "cc")
    cmd = [cc, *fmubuild.CFLAGS, f"-DUNIT_{kind.upper()}", f"-I{headers}",
           str(HERE / "units.c"), "-o", str(so), "-lm"]  # fmt: skip
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"compiling {kind} failed:\n{res.stdout}{res.stderr}")
    fmu = out / f"{kind}.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.write(HERE / f"{kind}.xml", "modelDescription.xml")
        zf.write(so, f"binaries/{_platform()}/{kind}.so")
        zf.write(HERE / "units.c", "sources/units.c")
    return fmu
