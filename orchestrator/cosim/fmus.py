"""Where the built FMUs are, and what they say about themselves.

The FMUs are compiled from ``fmus/`` when the package is installed and shipped in
``orchestrator/_built/``: each kind as FMI 2.0 (``<Kind>.fmu``, the default) and as FMI 3.0
(``fmi3/<Kind>.fmu``), from the same sources.  ``MGCOSIM_FMU_DIR`` points elsewhere (for
example at a build with sanitizers, laid out the same way).

An element of an FMI 3.0 array variable is named as the FMI 2.0 scalar of the same element:
``name[k]`` (``name[i,j]`` for more dimensions), 1-based, row-major.  :func:`start_values`
gives both versions' start values under those names; :func:`array_start_values` and
:func:`element_columns` translate to and from fmpy's whole-array values.

Examples
--------
>>> from orchestrator.cosim.fmus import fmu_path, KINDS
>>> fmu_path("SynchronousGenerator").name
'SynchronousGenerator.fmu'
>>> fmu_path("Network", fmi_version=3).parent.name
'fmi3'
>>> "Network" in KINDS
True
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np
from fmpy import read_model_description

__all__ = [
    "KINDS",
    "FMI_VERSIONS",
    "FmuInfo",
    "fmu_dir",
    "fmu_path",
    "available",
    "info",
    "start_values",
    "element_names",
    "intermediate_update_inputs",
    "array_start_values",
    "element_columns",
    "export",
]

#: The FMU kinds of the project: the DGs, the Network, the Supervisor (fmus/README.md).
KINDS = ("SynchronousGenerator", "InverterGenerator", "Network", "Supervisor")

#: The FMI versions each kind is built for; 2 is the default everywhere.
FMI_VERSIONS = (2, 3)


class FmuNotBuiltError(FileNotFoundError):
    """The FMU file is not where the package expects it."""


def _version(fmi_version: int) -> int:
    if fmi_version not in FMI_VERSIONS:
        raise ValueError(f"fmi_version = {fmi_version!r}: the FMUs are built for FMI 2 and 3")
    return fmi_version


def fmu_dir(fmi_version: int = 2) -> Path:
    """Return the folder that holds the built ``.fmu`` files of one FMI version."""
    env = os.environ.get("MGCOSIM_FMU_DIR")
    base = Path(env) if env else Path(__file__).parents[1] / "_built"
    return base if _version(fmi_version) == 2 else base / "fmi3"


def fmu_path(kind: str, fmi_version: int = 2) -> Path:
    """Return the path of the built FMU of one kind.

    Parameters
    ----------
    kind : str
        One of :data:`KINDS`.
    fmi_version : {2, 3}
        The FMI version of the build.

    Raises
    ------
    ValueError
        If ``kind`` is not an FMU kind of the project, or the version is not 2 or 3.
    FmuNotBuiltError
        If the file is missing (the package was not installed with ``pip install .``).
    """
    if kind not in KINDS:
        raise ValueError(f"unknown FMU kind {kind!r}; the kinds are {', '.join(KINDS)}")
    path = fmu_dir(fmi_version) / f"{kind}.fmu"
    if not path.is_file():
        raise FmuNotBuiltError(
            f"{path} does not exist: the FMUs are built by 'pip install .' "
            "(or set MGCOSIM_FMU_DIR to a folder with built .fmu files)"
        )
    return path


def available(fmi_version: int = 2) -> list[str]:
    """Return the kinds whose FMU of ``fmi_version`` is built, in :data:`KINDS` order."""
    return [k for k in KINDS if (fmu_dir(fmi_version) / f"{k}.fmu").is_file()]


@dataclass(frozen=True)
class FmuInfo:
    """What ``mgcosim fmus list`` prints of one FMU."""

    kind: str
    path: Path
    fmi_version: str
    guid: str
    interfaces: tuple[str, ...]
    n_variables: int
    n_states: int


@cache
def _model_description(path: Path):
    return read_model_description(str(path))


def info(kind: str, fmi_version: int = 2) -> FmuInfo:
    """Describe one built FMU (FMI version, GUID or instantiation token, interfaces, sizes;
    ``n_variables`` counts the variables of its modelDescription.xml, an FMI 3.0 array as one)."""
    path = fmu_path(kind, fmi_version)
    md = _model_description(path)
    interfaces = tuple(
        name for name, x in (("CS", md.coSimulation), ("ME", md.modelExchange)) if x is not None
    )
    return FmuInfo(
        kind=kind,
        path=path,
        fmi_version=md.fmiVersion,
        guid=md.guid,
        interfaces=interfaces,
        n_variables=len(md.modelVariables),
        n_states=md.numberOfContinuousStates,
    )


def element_names(variable) -> list[str]:
    """The element names of an fmpy model variable: ``[name]`` for a scalar, ``name[k]``
    (``name[i,j]``), 1-based and row-major, for an FMI 3.0 array (``der(x[k])`` for the
    derivative array ``der(x)``, as FMI 2.0 names it)."""
    if not variable.shape:
        return [variable.name]
    idx = np.indices(variable.shape).reshape(len(variable.shape), -1).T + 1
    subs = [",".join(map(str, i)) for i in idx]
    name = variable.name
    if name.startswith("der(") and name.endswith(")"):
        return [f"der({name[4:-1]}[{s}])" for s in subs]
    return [f"{name}[{s}]" for s in subs]


def _elements(variable) -> dict:
    """``{element name: start}`` of one variable: floats for Real/Float64, the XML's text for
    the others (as fmpy gives an FMI 2.0 scalar's)."""
    if variable.start is None:
        return {}
    real = variable.type in ("Real", "Float64")
    if not variable.shape:
        return {variable.name: float(variable.start) if real else variable.start}
    tokens = str(variable.start).split()
    names = element_names(variable)
    if len(tokens) == 1:
        tokens = tokens * len(names)
    return {n: float(x) if real else x for n, x in zip(names, tokens, strict=True)}


@cache
def _intermediate_update(path: Path) -> tuple[str, ...]:
    import xml.etree.ElementTree as ET
    import zipfile

    with zipfile.ZipFile(path) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    variables = root.find("ModelVariables")
    found = [] if variables is None else variables
    return tuple(v.get("name") for v in found if v.get("intermediateUpdate") == "true")


def intermediate_update_inputs(fmu: str | os.PathLike) -> tuple[str, ...]:
    """The inputs of an FMI 3.0 FMU (a kind's build, or a path) declared
    ``intermediateUpdate="true"`` (read from its modelDescription.xml: fmpy 0.3.32 does not
    read that attribute).

    An importer that passes an intermediate-update callback sets them there to their value at
    the callback's time; one that does not holds them over each step.

    Examples
    --------
    >>> intermediate_update_inputs("SynchronousGenerator")
    ('V_re', 'V_im', 'dFR')
    >>> intermediate_update_inputs("Network")
    ()
    """
    return _intermediate_update(fmu_path(fmu, 3) if fmu in KINDS else Path(fmu))


def start_values(kind: str, causality: str | None = None, fmi_version: int = 2) -> dict:
    """Return the start values of an FMU's variables (the Table II defaults live there), by
    element name (the same keys for both FMI versions).

    Parameters
    ----------
    kind : str
        FMU kind.
    causality : str, optional
        Keep only variables of this causality (``"parameter"``, ``"input"``, ...).
    fmi_version : {2, 3}
        Which build to read.
    """
    md = _model_description(fmu_path(kind, fmi_version))
    out = {}
    for v in md.modelVariables:
        if causality and v.causality != causality:
            continue
        out.update(_elements(v))
    return out


def array_start_values(path, values: dict) -> dict:
    """Start values by element name -> fmpy's ``start_values`` of the FMU at ``path``.

    For an FMI 3.0 FMU the elements given of an array are merged into the array's start
    values (the others keep their modelDescription.xml start); for FMI 2.0 nothing changes.

    Raises
    ------
    KeyError
        For a name that is neither a variable nor an element of one.
    """
    md = _model_description(Path(path))
    if md.fmiVersion == "2.0":
        return dict(values)
    of_element = {e: v for v in md.modelVariables if v.shape for e in element_names(v)}
    out: dict = {}
    arrays: dict = {}
    scalars = {v.name for v in md.modelVariables if not v.shape}
    for name, value in values.items():
        if name in scalars:
            out[name] = value
        elif name in of_element:
            v = of_element[name]
            if v.name not in arrays:
                arrays[v.name] = dict(_elements(v)) or dict.fromkeys(element_names(v), 0)
            arrays[v.name][name] = value
        else:
            raise KeyError(f"{Path(path).name}: no variable or array element {name!r}")
    for name, elements in arrays.items():
        out[name] = [_python(x) for x in elements.values()]
    return out


def _python(x):
    if isinstance(x, str) and x in ("true", "false"):
        return x == "true"
    return x


def element_columns(result) -> dict[str, np.ndarray]:
    """An fmpy result (structured array) as ``{element name: 1-D array}``: an FMI 3.0 array
    column ``V`` of shape (n, 8) becomes ``V[1]`` ... ``V[8]``."""
    out = {}
    for name in result.dtype.names:
        col = np.asarray(result[name])
        if col.ndim == 1:
            out[name] = col
            continue
        flat = col.reshape(col.shape[0], -1)
        idx = np.indices(col.shape[1:]).reshape(col.ndim - 1, -1).T + 1
        for j, i in enumerate(idx):
            out[f"{name}[{','.join(map(str, i))}]"] = flat[:, j]
    return out


def export(
    dest: str | os.PathLike, kinds: list[str] | None = None, fmi_version: int = 2
) -> list[Path]:
    """Copy the built FMUs of ``fmi_version`` to ``dest`` and return the new paths."""
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    out = []
    for kind in kinds or available(fmi_version):
        target = dest / f"{kind}.fmu"
        shutil.copyfile(fmu_path(kind, fmi_version), target)
        out.append(target)
    return out
