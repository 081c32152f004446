"""Units built by another toolchain at test time: pythonfmu (FMI 2.0 CS) and pythonfmu3
(FMI 3.0 CS) from PyPI, each a first-order lag (tests/third_party_fmus/pylag2.py, pylag3.py).

References: the lag's closed form y(t) = u + (y0 - u) exp(-t / T) for a constant input, the
lag's recurrence for an input held over each step (written here from the unit's equation),
and fmpy's ``simulate_fmu`` of the same FMU; <= 1e-9 relative; the compiled engine against
the Python engine, to the last bit.  The compiled core hosts the pythonfmu (FMI 2.0) and
pythonfmu3 (FMI 3.0) units only because libpython is loaded in this process: their binaries
leave libpython's symbols undefined, so a system FMU, which any importer loads without
Python, refuses them.
"""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from fmpy import simulate_fmu

from orchestrator.cosim.master import Component, Connection, Master
from orchestrator.cosim.system_fmu import write_system_fmu

HERE = Path(__file__).resolve().parents[1] / "third_party_fmus"


@pytest.fixture(scope="module")
def py_fmus(tmp_path_factory):
    from pythonfmu.builder import FmuBuilder as Builder2
    from pythonfmu3.builder import FmuBuilder as Builder3

    dest = tmp_path_factory.mktemp("pythonfmu")
    return {
        2: Builder2.build_FMU(HERE / "pylag2.py", dest=dest),
        3: Builder3.build_FMU(HERE / "pylag3.py", dest=dest),
    }


def rel(a, b) -> float:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


@pytest.mark.parametrize("version", [2, 3])
def test_pythonfmu_lag_against_its_closed_form_and_fmpy(py_fmus, version):
    T, u, h = 0.25, 2.0, 0.01
    fmu = py_fmus[version]
    r = Master([Component("lag", fmu, {"T": T, "u": u})], [], step=h, engine="python",
               record=[("lag", "y")]).run(1.0)  # fmt: skip
    assert r.ok, r.error
    t = r.data.index.to_numpy()
    e_closed = rel(r.data["lag.y"], u * (1 - np.exp(-t / T)))
    ref = simulate_fmu(str(fmu), stop_time=1.0, step_size=h, output_interval=h,
                       start_values={"T": T, "u": u}, output=["y"])  # fmt: skip
    e_fmpy = rel(r.data["lag.y"], ref["y"])
    print(f"pythonfmu{'' if version == 2 else '3'} lag: max relative difference to the closed "
          f"form {e_closed:.3g}, to fmpy.simulate_fmu {e_fmpy:.3g}")  # fmt: skip
    assert e_closed <= 1e-9 and e_fmpy <= 1e-9
    np.testing.assert_allclose(np.asarray(ref["time"]), t, rtol=1e-12, atol=0)


def test_pythonfmu_units_in_a_mixed_system(py_fmus, tp_fmus):
    """Our FMI 3.0 gain -> pythonfmu lag (FMI 2.0) -> pythonfmu3 lag (FMI 3.0)."""
    T2, T3, h = 0.2, 0.1, 0.01
    comps = [
        Component("g", tp_fmus[("Gain", 3)], {"k": 1.5, "u": 1.0}),
        Component("lag2", py_fmus[2], {"T": T2}),
        Component("lag3", py_fmus[3], {"T": T3}),
    ]
    conns = [Connection("g", "y", "lag2", "u"), Connection("lag2", "y", "lag3", "u")]
    runs = {e: Master(comps, conns, step=h, engine=e,
                      record=[("lag2", "y"), ("lag3", "y")]).run(1.0)
            for e in ("python", "compiled")}  # fmt: skip
    r = runs["python"]
    assert r.ok, r.error
    pd.testing.assert_frame_equal(runs["compiled"].data, r.data, check_exact=True)
    n = len(r.data)
    y2, y3 = np.zeros(n), np.zeros(n)
    a2, a3 = math.exp(-h / T2), math.exp(-h / T3)
    for k in range(n - 1):  # each lag's input held at its value at t_k
        y2[k + 1] = 1.5 + (y2[k] - 1.5) * a2
        y3[k + 1] = y2[k] + (y3[k] - y2[k]) * a3
    assert rel(r.data["lag2.y"], y2) <= 1e-9 and rel(r.data["lag3.y"], y3) <= 1e-9


@pytest.mark.parametrize("version", [2, 3])
def test_the_core_hosts_the_pythonfmu_unit_only_inside_python(py_fmus, tmp_path, version):
    comps = [Component("lag", py_fmus[version], {"T": 0.25, "u": 2.0})]
    runs = {e: Master(comps, [], step=0.01, engine=e, record=[("lag", "y")]).run(0.5)
            for e in ("python", "compiled")}  # fmt: skip
    assert runs["compiled"].ok, runs["compiled"].error
    np.testing.assert_array_equal(runs["compiled"].data.to_numpy(), runs["python"].data.to_numpy())
    # its binary needs libpython's symbols from the process that loads it
    subprocess.run(["unzip", "-q", str(py_fmus[version]), "-d", str(tmp_path)], check=True)
    (lib,) = (tmp_path / "binaries").rglob("*.so")
    undefined = subprocess.run(["nm", "-D", "--undefined-only", str(lib)], capture_output=True,
                               text=True, check=True).stdout  # fmt: skip
    assert "_Py_NoneStruct" in undefined and "Py_Initialize" in undefined
    # so a system FMU, loaded by importers without Python, refuses it, naming the unit
    for fmi in (2, 3):
        with pytest.raises(ValueError, match=r"component lag: the binary of .* leaves "
                           r"libpython's symbols undefined \(.*Py.*\): it runs in a Python "
                           r"process"):  # fmt: skip
            write_system_fmu(tmp_path / "sys.fmu", comps, [], 0.01, outputs=[("lag", "y")],
                             fmi_version=fmi)  # fmt: skip
    assert not (tmp_path / "sys.fmu").exists()
