"""Which code and which input made a result: the version of everything and a scenario's hash.

:func:`version_info` names the package version, a digest of the installed package's files
(its Python code, data and shipped scenarios), each built FMU with its FMI version and
digest, and the compiled core's build (the library's digest, its sources' digest and the
compiler that built it); ``mgcosim --version`` prints it (:func:`version_text`) and every
result folder's metadata holds it (``metrics.json``, ``report.json``, a sweep's
``summary.json``).  :func:`scenario_digest` is the hash of a scenario as loaded, the
content of the microgrid file it names included, so a result can be traced to its input.

Examples
--------
>>> from orchestrator.microgrid.scenario import Scenario
>>> len(scenario_digest(Scenario()))
64
>>> scenario_digest(Scenario(stop_time=1.0)) == scenario_digest(Scenario(stop_time=2.0))
False
"""

from __future__ import annotations

import dataclasses
import hashlib
import platform
import re
from functools import cache
from importlib import metadata
from pathlib import Path

from orchestrator.cosim.cache import digest, file_digest
from orchestrator.cosim.files import read_toml
from orchestrator.microgrid.scenario import Scenario, ScenarioError

__all__ = ["version_info", "version_text", "scenario_digest", "short"]

_PACKAGE = Path(__file__).resolve().parents[1]

#: what a compiler writes into an ELF library's .comment section
_COMPILER = re.compile(
    rb"(GCC: \([^\x00]*?\) [^\x00]+|(?:Apple |Ubuntu |Debian )?clang version [^\x00]+)"
)


def short(sha: str | None, n: int = 12) -> str:
    """The first ``n`` hex digits of a digest (how reports print one)."""
    return "-" if not sha else sha[:n]


def _package_version() -> str:
    try:
        return metadata.version("mgcosim")
    except metadata.PackageNotFoundError:  # a source tree on sys.path, not installed
        return "not installed"


def _code_digest() -> str:
    """SHA-256 over the package's files (name and bytes), the built FMUs and caches left out."""
    h = hashlib.sha256()
    for p in sorted(_PACKAGE.rglob("*")):
        rel = p.relative_to(_PACKAGE)
        if not p.is_file() or rel.parts[0] == "_built" or "__pycache__" in rel.parts:
            continue
        h.update(str(rel.as_posix()).encode() + b"\0" + file_digest(p).encode() + b"\0")
    return h.hexdigest()


def _built_fmus() -> list[dict]:
    """Every built FMU as :mod:`orchestrator.cosim.fmus` reports it: kind, FMI version, digest.

    A build that has FMUs for several FMI versions lists them in ``fmus.FMI_VERSIONS``
    (``available`` and ``info`` then take the version); one that has not builds FMI 2.0 only.
    """
    from orchestrator.cosim import fmus

    versions = getattr(fmus, "FMI_VERSIONS", None)
    infos = (
        [fmus.info(k, v) for v in versions for k in fmus.available(v)]
        if versions
        else [fmus.info(k) for k in fmus.available()]
    )
    return [
        {"kind": i.kind, "fmi_version": i.fmi_version, "sha256": file_digest(i.path)} for i in infos
    ]


def _compiler(library: Path) -> str:
    """The compiler named in the library's ``.comment`` section (ELF), else "unknown"."""
    found = _COMPILER.findall(library.read_bytes())
    names = list(dict.fromkeys(x.decode(errors="replace").strip() for x in found))
    return "; ".join(names) if names else "unknown"


def _core_build() -> dict:
    """The compiled core: its library's digest, its C sources' digest and the compiler."""
    # imported when asked for: a sweep's worker imports this module but never needs them
    from orchestrator.cosim import core, fmus

    try:
        lib = core.library_path()
    except fmus.FmuNotBuiltError:
        return {"library": core.LIBRARY, "built": False}
    out = {"library": lib.name, "built": True, "sha256": file_digest(lib)}
    try:
        src = core.sources_dir()
        files = sorted(p for p in src.iterdir() if p.is_file())
        out["sources_sha256"] = digest([(p.name, file_digest(p)) for p in files])
    except fmus.FmuNotBuiltError:
        out["sources_sha256"] = None
    out["compiler"] = _compiler(lib)
    return out


@cache
def version_info() -> dict:
    """What identifies the code of a result (read once per process).

    Returns
    -------
    dict
        ``version`` (the package's), ``code_sha256`` (its installed files), ``fmus`` (per
        built FMU: ``kind``, ``fmi_version``, ``sha256``), ``core`` (``library``, ``built``,
        ``sha256``, ``sources_sha256``, ``compiler``) and ``python``.
    """
    return {
        "version": _package_version(),
        "code_sha256": _code_digest(),
        "fmus": _built_fmus(),
        "core": _core_build(),
        "python": platform.python_version(),
    }


def version_text() -> str:
    """``mgcosim --version``: the package, the FMUs by FMI version, the core, Python.

    Returns
    -------
    str
        Lines ``mgcosim 0.1.0 (code 1a2b3c4d5e6f)``, one ``FMI 2.0: Kind, ...`` per FMI
        version built, ``core: mgcore.so 9f8e..., sources 0123..., GCC: (...) 12.2.0`` and
        ``Python 3.11.7``.
    """
    v = version_info()
    lines = [f"mgcosim {v['version']} (code {short(v['code_sha256'])})"]
    by_version: dict[str, list[str]] = {}
    for f in v["fmus"]:
        by_version.setdefault(f["fmi_version"], []).append(f["kind"])
    lines += [f"FMI {fmi}: {', '.join(kinds)}" for fmi, kinds in by_version.items()]
    if not by_version:
        lines.append("FMUs: none built (install with 'pip install .')")
    c = v["core"]
    if c["built"]:
        lines.append(
            f"core: {c['library']} {short(c['sha256'])}, sources {short(c['sources_sha256'])}, "
            f"{c['compiler']}"
        )
    else:
        lines.append(f"core: {c['library']} not built")
    lines.append(f"Python {v['python']}")
    return "\n".join(lines)


def _microgrid_files(path: str) -> list[tuple[str, str]]:
    """(name, SHA-256) of a microgrid file and of the pandapower JSON file it names."""
    p = Path(path)
    out = [(p.name, file_digest(p))]
    data = read_toml(p, ScenarioError, "microgrid file")
    net = data.get("network", {})
    if isinstance(net, dict) and isinstance(net.get("file"), str):
        out.append((net["file"], file_digest(p.parent / net["file"])))
    return out


def scenario_digest(scn: Scenario) -> str:
    """SHA-256 of a scenario as loaded: every field, and for the microgrid file it names the
    content of that file (and of the pandapower JSON file it names), not its path.

    Parameters
    ----------
    scn : Scenario

    Returns
    -------
    str
        64 hex digits.

    Raises
    ------
    OSError
        If the microgrid file (or its network file) cannot be read.
    """
    files = _microgrid_files(scn.microgrid) if scn.microgrid else []
    return digest((dataclasses.replace(scn, microgrid=""), files))
