"""Rebuild an FMU from its own ``sources/`` with AddressSanitizer and UBSan, and run
Python scripts against it in a subprocess with the sanitizer runtime preloaded.

The sanitized binary is compiled from the sources shipped inside the built FMU, so the
check covers exactly what users receive.  ``run_sanitized`` fails on any sanitizer report.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

from orchestrator.cosim.fmus import fmu_path

SANITIZE_FLAGS = [
    "-fsanitize=address,undefined",
    "-fno-sanitize-recover=all",
    "-fno-omit-frame-pointer",
    "-g",
    "-O1",
]


def _runtime_library(name: str) -> str:
    out = subprocess.run(
        ["gcc", f"-print-file-name={name}"], capture_output=True, text=True, check=True
    ).stdout.strip()
    if not os.path.isabs(out):
        raise RuntimeError(f"gcc does not know {name}; install the compiler's sanitizer runtime")
    return out


def sanitized_fmu(kind: str, tmp_path: Path) -> Path:
    """Build ``kind`` with ASan + UBSan from the FMU's ``sources/``; return the .fmu's folder."""
    src = fmu_path(kind)
    unzip = tmp_path / f"{kind}_unzipped"
    with zipfile.ZipFile(src) as zf:
        zf.extractall(unzip)
    binaries = [p for p in (unzip / "binaries").rglob(f"{kind}.so")]
    if len(binaries) != 1:
        raise RuntimeError(f"{src} holds {len(binaries)} binaries named {kind}.so")
    sources = sorted((unzip / "sources").glob("*.c"))
    subprocess.run(
        [
            "gcc",
            "-shared",
            "-fPIC",
            "-fvisibility=hidden",
            *SANITIZE_FLAGS,
            "-I",
            str(unzip / "sources"),
            *map(str, sources),
            "-o",
            str(binaries[0]),
            "-lm",
        ],
        check=True,
        capture_output=True,
    )
    out_dir = tmp_path / "sanitized"
    out_dir.mkdir(exist_ok=True)
    target = out_dir / f"{kind}.fmu"
    with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as zf:
        for p in sorted(unzip.rglob("*")):
            if p.is_file():
                zf.write(p, p.relative_to(unzip).as_posix())
    shutil.rmtree(unzip)
    return out_dir


def run_sanitized(script: str, fmu_dir: Path, timeout: float = 600) -> subprocess.CompletedProcess:
    """Run ``script`` in a Python subprocess under the sanitizers; raise on any report.

    The script sees ``MGCOSIM_FMU_DIR=fmu_dir`` so :func:`orchestrator.cosim.fmus.fmu_path` finds
    the sanitized FMUs.  It must exit with status 0.
    """
    env = dict(os.environ)
    env["MGCOSIM_FMU_DIR"] = str(fmu_dir)
    env["LD_PRELOAD"] = _runtime_library("libasan.so")
    # CPython itself is not leak-clean, so leak checking would only report the interpreter
    env["ASAN_OPTIONS"] = "detect_leaks=0:halt_on_error=1:abort_on_error=0:exitcode=99"
    env["UBSAN_OPTIONS"] = "halt_on_error=1:print_stacktrace=1:exitcode=98"
    res = subprocess.run(
        [sys.executable, "-c", script],
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=fmu_dir,  # not the source tree: "-c" puts the working folder first on sys.path
    )
    reports = [
        line
        for line in res.stderr.splitlines()
        if "AddressSanitizer" in line or "runtime error:" in line or "UndefinedBehavior" in line
    ]
    if res.returncode != 0 or reports:
        raise AssertionError(
            f"sanitized run failed (exit {res.returncode}):\n"
            f"--- stdout\n{res.stdout[-4000:]}\n--- stderr\n{res.stderr[-8000:]}"
        )
    return res


def assert_abuse_clean(kind: str, tmp_path: Path, bad_parameters: dict | None = None) -> None:
    """Run :func:`fmi_abuse.abuse` on a sanitized build of ``kind`` in a subprocess."""
    import json

    fmu_dir = sanitized_fmu(kind, tmp_path)
    here = str(Path(__file__).parent)
    script = (
        f"import sys, json; sys.path.insert(0, {here!r})\n"
        "from fmi_abuse import abuse\n"
        f"p = abuse({kind!r}, json.loads({json.dumps(bad_parameters or {})!r}))\n"
        "assert p == [], p\n"
    )
    run_sanitized(script, fmu_dir)
