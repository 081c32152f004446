"""FMUs of the project's kinds with other structural sizes, compiled on demand and cached.

An FMU kind's sizes (the Network's nodes, switches, DGs, ...; the Supervisor's generators)
are compile-time dimensions of its variable table (``[dims]`` in ``fmus/<Kind>/model.toml``):
the modelDescription.xml lists one variable per element, so another feeder needs another
FMU.  :func:`build_variant` renders the variable table with ``fmus/codegen.py --dim``,
compiles the bundled C sources with the platform's C compiler (``$CC``, default ``cc``)
with the project's warning flags, packs a source-code FMU (optionally with resource files,
e.g. the Network's ``network.txt``) and caches it by content: the key is a hash of the kind,
the sizes, the resource files and every source file, so an edited source or another feeder
never gets a stale FMU.

Why compiled, not sized at instantiation: FMI 2.0 fixes the variables in modelDescription.xml,
and an importer (fmpy, libcosim, an SSP tool) must see every node's ``Vmag[n]`` and every
switch's ``sw[s]``; a build takes about a second and is cached.  A size may be 0 where the
kind's ``[dims_min]`` allows it (the Network without switches, PV sites or load areas, the
Supervisor without IGs): its arrays then have no variables.  Either FMI version is built
(``fmi_version``; the FMI 2.0 one by default).

Examples
--------
>>> from orchestrator.cosim import fmubuild
>>> sorted(fmubuild.default_dims("Network"))
['N_AREA', 'N_DG', 'N_NODE', 'N_PV', 'N_SW']
>>> fmubuild.smallest_dims("Network")["N_PV"], fmubuild.smallest_dims("Network")["N_NODE"]
(0, 1)
"""

from __future__ import annotations

import functools
import hashlib
import os
import platform
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Mapping
from pathlib import Path

from orchestrator.cosim import cache
from orchestrator.cosim.files import read_toml, zip_folder

__all__ = [
    "BuildError",
    "source_dir",
    "cache_dir",
    "default_dims",
    "smallest_dims",
    "build_variant",
]

#: compiler flags of the FMU build (fmus/CMakeLists.txt uses the same)
CFLAGS = (
    "-O2", "-std=c99", "-fPIC", "-shared", "-fvisibility=hidden",
    "-Wall", "-Wextra", "-Wpedantic", "-Werror",
)  # fmt: skip


class BuildError(RuntimeError):
    """Code generation or compilation of an FMU variant failed (the message has the output)."""


def source_dir() -> Path:
    """The FMU sources: installed beside the built FMUs, or ``fmus/`` of a source checkout."""
    here = Path(__file__).resolve().parents[1]
    for p in (here / "_built" / "src", here.parent / "fmus"):
        if (p / "codegen.py").is_file():
            return p
    raise BuildError(f"no FMU sources under {here / '_built' / 'src'} or {here.parent / 'fmus'}")


def cache_dir() -> Path:
    """Where built variants are kept: ``fmus/`` in the set-up cache's folder
    (:func:`orchestrator.cosim.cache.cache_dir`); with ``MGCOSIM_CACHE=off``, a temporary
    folder of this process (an FMU must be a file, so the build needs a place)."""
    base = cache.cache_dir()
    return (base if base is not None else _process_folder()) / "fmus"


@functools.cache
def _process_folder() -> Path:
    return Path(tempfile.mkdtemp(prefix="mgcosim-fmus-"))


def default_dims(kind: str) -> dict[str, int]:
    """The structural sizes of the shipped FMU of ``kind`` (``[dims]`` of its model.toml)."""
    path = source_dir() / kind / "model.toml"
    if not path.is_file():
        raise BuildError(f"{path} does not exist: unknown FMU kind {kind!r}")
    return dict(read_toml(path, BuildError, "FMU description").get("dims", {}))


def smallest_dims(kind: str) -> dict[str, int]:
    """The smallest value of each structural size of ``kind``: 0 where ``[dims_min]`` of its
    model.toml allows an empty array, else 1."""
    path = source_dir() / kind / "model.toml"
    lowest = read_toml(path, BuildError, "FMU description").get("dims_min", {})
    return {k: int(lowest.get(k, 1)) for k in default_dims(kind)}


def _platform() -> str:
    m = platform.machine().lower()
    if m in ("x86_64", "amd64"):
        return "linux64"
    if m in ("aarch64", "arm64"):
        return "aarch64-linux"
    return f"{m}-linux"


def _sources(kind: str, fmi_version: int = 2) -> list[Path]:
    src = source_dir()
    common = src / "common"
    files = [src / "codegen.py", src / kind / "model.toml"]
    files += sorted((src / kind).glob("*.[ch]"))
    files += [common / f for f in ("runtime.c", "runtime.h", "runtime_types.h")]
    files += [common / f"fmi{fmi_version}Functions.c"]
    files += sorted((common / f"fmi{fmi_version}").glob("*.h"))
    return files


def _key(
    kind: str, dims: Mapping[str, int], resources: Mapping[str, bytes], fmi_version: int = 2
) -> str:
    """The build's content: kind, sizes, platform, FMI version, resources and every source
    file."""
    return cache.digest(
        (
            kind,
            dict(dims),
            _platform(),
            fmi_version,
            {name: hashlib.sha256(data).hexdigest() for name, data in resources.items()},
            {
                str(f.relative_to(source_dir())): cache.file_digest(f)
                for f in _sources(kind, fmi_version)
            },
        )
    )


def _run(cmd: list[str], what: str) -> None:
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise BuildError(f"{what} failed ({' '.join(cmd[:3])} ...):\n{res.stdout}{res.stderr}")


def build_variant(
    kind: str,
    dims: Mapping[str, int],
    resources: Mapping[str, bytes] | None = None,
    fmi_version: int = 2,
) -> Path:
    """The FMU of ``kind`` with the structural sizes ``dims``, built once and cached.

    Parameters
    ----------
    kind : str
        An FMU kind with a folder under :func:`source_dir` (``Network``, ``Supervisor``, ...).
    dims : mapping of str to int
        Sizes that differ from :func:`default_dims` (the others keep their values); each at
        least its :func:`smallest_dims` (0 or 1).
    resources : mapping of str to bytes, optional
        Files for the FMU's ``resources/`` folder (they replace the kind's own).
    fmi_version : {2, 3}
        The FMI version of the build.

    Returns
    -------
    Path
        The cached ``.fmu``.

    Raises
    ------
    BuildError
        For an unknown size name, a size below its smallest, another FMI version, or a
        failed code generation or compilation.
    """
    base = default_dims(kind)
    lowest = smallest_dims(kind)
    for name, value in dims.items():
        if name not in base:
            raise BuildError(f"{kind}: unknown size {name!r} (known: {', '.join(sorted(base))})")
        if isinstance(value, bool) or not isinstance(value, int) or value < lowest[name]:
            raise BuildError(
                f"{kind}: size {name} = {value!r} must be an integer >= {lowest[name]}"
            )
    if fmi_version not in (2, 3):
        raise BuildError(f"{kind}: fmi_version = {fmi_version!r} must be 2 or 3")
    full = {**base, **dims}
    src = source_dir()
    res = dict(resources) if resources is not None else {
        p.name: p.read_bytes() for p in sorted((src / kind / "resources").glob("*"))
    }  # fmt: skip
    key = _key(kind, full, res, fmi_version)
    out = cache_dir() / f"{kind}-{key[:20]}" / f"{kind}.fmu"
    if out.is_file():
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    v3 = fmi_version == 3
    with tempfile.TemporaryDirectory(dir=out.parent) as tmp:
        tmp = Path(tmp)
        gen, stage = tmp / "gen", tmp / "stage"
        dim_args = [a for k, v in sorted(full.items()) for a in ("--dim", f"{k}={v}")]
        _run([sys.executable, str(src / "codegen.py"), str(src / kind / "model.toml"), str(gen),
              *dim_args], f"code generation of {kind}")  # fmt: skip
        common = [src / "common" / f for f in ("runtime.c", f"fmi{fmi_version}Functions.c")]
        c_files = sorted((src / kind).glob("*.c")) + common
        # FMI 3.0 names the platform by architecture and OS (x86_64-linux)
        plat = _platform().replace("linux64", "x86_64-linux") if v3 else _platform()
        binary = stage / "binaries" / plat / f"{kind}.so"
        binary.parent.mkdir(parents=True)
        layer = src / "common" / f"fmi{fmi_version}"
        inc = [f"-I{d}" for d in (gen, src / kind, src / "common", layer)]
        cc = os.environ.get("CC", "cc")
        _run([cc, *CFLAGS, *inc, *map(str, c_files), "-o", str(binary), "-lm"],
             f"compilation of {kind}")  # fmt: skip
        (stage / "sources").mkdir()
        generated = [gen / "model_vars.h"]
        generated += [gen / "model_vars3.h", gen / "fmi3" / "buildDescription.xml"] if v3 else []
        for f in _sources(kind, fmi_version)[2:] + generated:
            shutil.copy(f, stage / "sources" / f.name)
        (stage / "documentation").mkdir()
        shutil.copy(gen / f"{kind}.md", stage / "documentation" / f"{kind}.md")
        xml = gen / "fmi3" / "modelDescription.xml" if v3 else gen / "modelDescription.xml"
        shutil.copy(xml, stage / "modelDescription.xml")
        if res:
            (stage / "resources").mkdir()
            for name, data in res.items():
                (stage / "resources" / name).write_bytes(data)
        zip_folder(stage, out)  # atomic: concurrent builders of one key never see half a file
    return out
