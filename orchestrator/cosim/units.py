"""The units of a system as data, for every engine: FMI 2.0 and 3.0 model descriptions read
once, their variables as scalar elements, their types and what each unit can do.

Element names
-------------
Connections, start values, records and events address *scalar elements*.  An FMI 2.0
variable is one element under its own name.  An FMI 3.0 array variable ``x`` of shape
(n_1, ..., n_d) has the elements ``x[1]`` ... ``x[N]``, N = n_1 ... n_d, numbered from 1 in
row-major order (the order of ``fmi3GetFloat64``'s values); a scalar FMI 3.0 variable is one
element under its name.  So ``net.I_re[1]`` means the same in both versions when the FMI 2.0
unit has scalars named ``I_re[1]``, ``I_re[2]``, ... and the FMI 3.0 unit one array ``I_re``.
An element of an array with d > 1 dimensions may also be named by its indices,
``x[i_1,...,i_d]`` (1-based, the FMI 2.0 scalars' names of the project's units): the same
element as ``x[k]``, k = the row-major position.
An FMI 3.0 call sets or gets whole arrays: an engine gathers the elements of one array into
one call and keeps the elements it does not change at their last values.

Types
-----
Each element has its FMI type (``Real``, ``Integer``, ``Boolean``, ``String``,
``Enumeration`` in FMI 2.0; ``Float64``, ``Int32``, ``Boolean``, ... in FMI 3.0) and a
*kind*: ``Real`` for FMI 2.0 Real and FMI 3.0 Float64, ``Integer`` for FMI 2.0 Integer and
FMI 3.0 Int32, ``Boolean`` for both Booleans.  Connections join elements of one kind; the
other types (Float32, Int8 ... UInt64, Enumeration, String, Binary, Clock) take no part in
connections or records (:data:`CONNECTABLE`).

Dependencies
------------
:meth:`UnitInfo.depends_on` gives the input elements an output element depends on directly
(``<ModelStructure>``): for an FMI 3.0 array output, every element depends on every element
of each input variable listed (the element-wise dependencies of ``fmi3GetVariable
Dependencies`` are not used).  No ``dependencies`` attribute means all inputs.

Refused here, with the unit and the feature named (:class:`UnsupportedUnit`): units without a
Co-Simulation interface (Model Exchange or Scheduled Execution only) and units with clocks.

Examples
--------
>>> from orchestrator.cosim.fmus import fmu_path
>>> info = unit_info("sg", fmu_path("SynchronousGenerator"))
>>> info.fmi_version, info.element("sg", "omega").kind
(2, 'Real')
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math
import os
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from fmpy import extract, read_model_description

__all__ = [
    "CONNECTABLE",
    "KINDS",
    "Element",
    "Capabilities",
    "UnitInfo",
    "UnsupportedUnit",
    "unit_info",
    "describe",
    "forget",
    "feedthrough_inputs",
    "physical_unit",
]

#: the kind of each FMI type that takes part in connections and records
KINDS = {
    "Real": "Real",
    "Float64": "Real",
    "Integer": "Integer",
    "Int32": "Integer",
    "Boolean": "Boolean",
}
#: the kinds a connection may carry
CONNECTABLE = ("Real", "Integer", "Boolean")


class UnsupportedUnit(ValueError):
    """A unit uses a feature no engine of this package supports (named in the message)."""


@dataclass(frozen=True)
class Element:
    """One scalar element of a unit's variable."""

    #: ``x`` for a scalar, ``x[k]`` (k 1-based, row-major) for an element of an FMI 3.0 array
    name: str
    #: the fmpy ``ModelVariable``
    variable: object
    vr: int
    #: 0-based position in the variable's values
    index: int
    #: number of elements of the variable
    size: int
    #: the FMI type name (``Real``, ``Float64``, ``Int32``, ...)
    type: str
    #: ``Real``, ``Integer``, ``Boolean`` (:data:`KINDS`) or the type name for the others
    kind: str
    causality: str
    variability: str
    unit: str | None
    #: FMI 3.0 ``intermediateUpdate="true"``: may be set inside a step
    intermediate_update: bool = False


@dataclass(frozen=True)
class Capabilities:
    """What a unit's Co-Simulation interface says it can do."""

    #: FMI 3.0 ``hasEventMode``
    event_mode: bool = False
    #: FMI 3.0 ``providesIntermediateUpdate``
    intermediate_update: bool = False
    #: ``canGetAndSetFMUstate`` (2.0) / ``canGetAndSetFMUState`` (3.0)
    fmu_state: bool = False
    #: FMI 2.0 ``canInterpolateInputs``
    interpolate_inputs: bool = False
    #: ``canHandleVariableCommunicationStepSize``
    variable_step: bool = False


@dataclass(frozen=True)
class UnitInfo:
    """An FMU read once per process: its model description, the folder it was extracted to,
    its variables by name and its elements by element name."""

    path: str
    md: object
    unzip: str
    #: variable name -> fmpy ModelVariable
    variables: dict
    fmi_version: int = 2
    #: element name -> Element, in declaration order
    elements: dict = field(default_factory=dict)
    caps: Capabilities = field(default_factory=Capabilities)
    #: ``x[i,j,...]`` -> the Element ``x[k]`` of an FMI 3.0 array of several dimensions
    aliases: dict = field(default_factory=dict)

    def var(self, component: str, name: str):
        """The model variable ``name``; ValueError naming the component if there is none."""
        try:
            return self.variables[name]
        except KeyError:
            raise ValueError(f"component {component} has no variable {name!r}") from None

    def element(self, component: str, name: str) -> Element:
        """The element ``name`` (``x`` or ``x[k]``); ValueError naming the component if there
        is none."""
        try:
            return self.elements[name]
        except KeyError:
            if name in self.aliases:
                return self.aliases[name]
            hint = ""
            base = name.split("[", 1)[0]
            if base in self.variables and self.fmi_version == 3:
                n = math.prod(self.variables[base].shape) if self.variables[base].shape else 1
                hint = f" ({base} is an array: {base}[1] ... {base}[{n}])"
            raise ValueError(f"component {component} has no variable {name!r}{hint}") from None

    def elements_of(self, causality: str) -> list[str]:
        """Element names of one causality, in declaration order."""
        return [n for n, e in self.elements.items() if e.causality == causality]

    def depends_on(self, name: str) -> set[str] | None:
        """Input elements the output element ``name`` depends on directly; None means all of
        them (no ``dependencies`` given, or an element that is not an output)."""
        el = self.elements.get(name)
        if el is None:
            return None
        for unknown in self.md.outputs:
            if unknown.variable is el.variable:
                if unknown.dependencies is None:
                    return None
                return {
                    e.name
                    for d in unknown.dependencies
                    if d.causality == "input"
                    for e in self._elements_by_variable.get(id(d), ())
                }
        return None

    @functools.cached_property
    def _elements_by_variable(self) -> dict:
        out: dict[int, list[Element]] = {}
        for e in self.elements.values():
            out.setdefault(id(e.variable), []).append(e)
        return out


def physical_unit(v) -> str | None:
    """The unit of a model variable: its own ``unit`` or its declared type's."""
    unit = getattr(v, "unit", None)
    if not unit and getattr(v, "declaredType", None) is not None:
        unit = getattr(v.declaredType, "unit", None)
    return unit or None


def _aliases(elements: dict[str, Element]) -> dict[str, Element]:
    """``x[i,j,...]`` (1-based indices, row-major) for each element of an array of several
    dimensions."""
    out: dict[str, Element] = {}
    for el in elements.values():
        shape = tuple(getattr(el.variable, "shape", ()) or ())
        if len(shape) > 1 and el.index == 0:
            for k, idx in enumerate(itertools.product(*(range(1, n + 1) for n in shape))):
                out[f"{el.variable.name}[{','.join(map(str, idx))}]"] = elements[
                    f"{el.variable.name}[{k + 1}]"
                ]
    return out


def _intermediate_update_names(path: str) -> set[str]:
    """Names of FMI 3.0 variables with ``intermediateUpdate="true"`` (fmpy 0.3 does not
    read the attribute)."""
    with zipfile.ZipFile(path) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    mv = root.find("ModelVariables")
    if mv is None:
        return set()
    return {el.get("name") for el in mv if (el.get("intermediateUpdate") or "").lower() == "true"}


def _elements(md, version: int, iu: set[str]) -> dict[str, Element]:
    out: dict[str, Element] = {}
    for v in md.modelVariables:
        shape = tuple(getattr(v, "shape", ()) or ())
        n = math.prod(shape) if shape else 1
        names = [v.name] if not shape else [f"{v.name}[{k + 1}]" for k in range(n)]
        for k, name in enumerate(names):
            out[name] = Element(
                name=name,
                variable=v,
                vr=v.valueReference,
                index=k,
                size=n,
                type=v.type,
                kind=KINDS.get(v.type, v.type),
                causality=v.causality or "local",
                variability=v.variability or ("continuous" if v.type in KINDS else "discrete"),
                unit=physical_unit(v),
                intermediate_update=v.name in iu,
            )
    return out


def _capabilities(md) -> Capabilities:
    cs = md.coSimulation
    return Capabilities(
        event_mode=bool(getattr(cs, "hasEventMode", False)),
        intermediate_update=bool(getattr(cs, "providesIntermediateUpdate", False)),
        fmu_state=bool(getattr(cs, "canGetAndSetFMUstate", False)),
        interpolate_inputs=bool(getattr(cs, "canInterpolateInputs", False)),
        variable_step=bool(getattr(cs, "canHandleVariableCommunicationStepSize", False)),
    )


_INFO: dict[tuple, UnitInfo] = {}


def unit_info(component: str, fmu: str | os.PathLike, workdir: str | os.PathLike | None = None):
    """Read and extract an FMU (cached by path, size and modification time).

    Parameters
    ----------
    component : str
        The component's name, for the error messages.
    fmu : path-like
        The .fmu file.
    workdir : path-like, optional
        The folder to extract it under (default: a new temporary folder); see :func:`forget`.

    Returns
    -------
    UnitInfo

    Raises
    ------
    ValueError
        If the file does not exist or is not an FMU.
    UnsupportedUnit
        If it has no Co-Simulation interface, or has clocks.
    """
    path = str(fmu)
    if not Path(path).is_file():
        raise ValueError(f"component {component}: FMU file {path} does not exist")
    st = os.stat(path)
    key = (path, st.st_size, st.st_mtime_ns)
    if key not in _INFO:
        try:
            info = describe(path)
        except ValueError as exc:
            raise ValueError(f"component {component}: {exc}") from exc
        md = info.md
        if info.fmi_version not in (2, 3):
            raise UnsupportedUnit(
                f"component {component}: {path} is an FMI {md.fmiVersion} FMU "
                "(FMI 2.0 and 3.0 are supported)"
            )
        if md.coSimulation is None:
            kinds = [
                k
                for k, x in (("Model Exchange", md.modelExchange),)
                + (("Scheduled Execution", getattr(md, "scheduledExecution", None)),)
                if x is not None
            ]
            raise UnsupportedUnit(
                f"component {component}: {path} has no Co-Simulation interface "
                f"({' and '.join(kinds) or 'no interface'} only): not supported"
            )
        clocks = [v.name for v in md.modelVariables if v.type == "Clock"]
        if clocks:
            raise UnsupportedUnit(
                f"component {component}: {path} has clocks ({', '.join(clocks[:3])}): "
                "clocked FMI 3.0 units are not supported"
            )
        if workdir is not None:
            root = Path(workdir).resolve()
            target = root / f"{component}-{Path(path).stem}"
            n = 1
            while target.exists():
                n += 1
                target = root / f"{component}-{Path(path).stem}-{n}"
            unzip = extract(path, unzipdir=str(target))
        else:
            unzip = extract(path)
        # absolute: fmpy changes into the binary's folder to load it
        _INFO[key] = dataclasses.replace(info, unzip=str(Path(unzip).resolve()))
    return _INFO[key]


def describe(path: str) -> UnitInfo:
    """The elements and capabilities of an FMU without extracting it (``unzip`` is empty).

    Raises
    ------
    ValueError
        If the file is not an FMU.
    """
    try:
        md = read_model_description(path)
    except Exception as exc:  # fmpy raises several kinds, some with several lines
        raise ValueError(f"{path} is not a valid FMU: {' '.join(str(exc).split())}") from exc
    try:
        version = int(str(md.fmiVersion).split(".")[0])
    except ValueError:
        raise ValueError(f"{path}: fmiVersion {md.fmiVersion!r}") from None
    iu = _intermediate_update_names(path) if version == 3 else set()
    elements = _elements(md, version, iu)
    return UnitInfo(
        path,
        md,
        "",
        {v.name: v for v in md.modelVariables},
        fmi_version=version,
        elements=elements,
        caps=_capabilities(md) if md.coSimulation is not None else Capabilities(),
        aliases=_aliases(elements) if version == 3 else {},
    )


def forget(workdir: str | os.PathLike) -> None:
    """Drop the cached units extracted under ``workdir`` (before the folder is removed)."""
    root = str(Path(workdir).resolve())
    for key in [k for k, v in _INFO.items() if v.unzip.startswith(root)]:
        del _INFO[key]


def feedthrough_inputs(md, output: str) -> set[str] | None:
    """Inputs an FMI 2.0 output depends on directly (``<ModelStructure><Outputs>``), by
    variable name; None means all of them (no dependencies given, or a variable that is not
    an output).  :meth:`UnitInfo.depends_on` is the same by element, for both versions."""
    for unknown in md.outputs:
        if unknown.variable.name == output:
            if unknown.dependencies is None:
                return None
            return {d.name for d in unknown.dependencies if d.causality == "input"}
    return None  # a local or parameter read for recording: treat as feedthrough
