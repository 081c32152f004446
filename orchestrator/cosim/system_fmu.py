"""A whole co-simulation system as one FMI 2.0 or FMI 3.0 Co-Simulation FMU (a *system FMU*).

The FMU holds the unit FMUs (FMI 2.0 or 3.0, in any mix) unpacked in
``resources/units/<name>/``, the system description of the compiled core
(:mod:`orchestrator.cosim.core`) in ``resources/system.txt`` and the time signals in
``resources/signals.bin``; its binary is the core library itself (which has both API
layers) and its sources are the core's C sources (a source-code FMU: ``fmpy compile``
rebuilds the binary, from ``SourceFiles`` in FMI 2.0 and ``sources/buildDescription.xml`` in
FMI 3.0).  An importer that only calls ``fmi2DoStep`` / ``fmi3DoStep`` at its own step gets
the master's algorithm inside: the orderings, the input extrapolation, the per-connection
delays and the events at their exact times, on the internal step h.

A unit whose binary needs libpython (a pythonfmu FMU: it leaves libpython's symbols
undefined) cannot be inside: an importer loads the system FMU without Python.  The compiled
engine hosts such a unit, in a Python process.

Variables of a system FMU (value references from 1, in this order; FMI 3.0 adds ``time``,
the independent variable, with value reference 0):

- outputs: Real outputs of the units, named ``unit.variable`` (``unit.x[k]`` for an element
  of an FMI 3.0 array; ``unit.x[i,j]`` when the name given was that);
- inputs: unit inputs, forwarded to the unit (when they change) at the next communication
  point; outputs do not depend on them directly (they change with the next ``fmi2DoStep``);
- parameters: unit parameters, forwarded likewise (tunable ones during the run too);
- ``schedule`` (Boolean, fixed, default true): apply the system's events and deliveries;
  false leaves them to the importer (through the inputs and parameters);
- ``link_delay`` (Real, tunable, s): the delay of the deliveries (an FFC link's dT_d);
- ``delay[k]`` (Real, tunable, s): the delay of connection k (a multiple of h; it can change
  between zero and non-zero only before initialization, since that changes the call order).
  A change applies to the values sent after it; each value keeps the delay it was sent with.

The importer's step H must be a multiple of h (it may change from step to step:
``canHandleVariableCommunicationStepSize="true"``); another H is refused with fmi2Error /
fmi3Error, and so is a step past the stop time (``fmi2SetupExperiment``'s or
``fmi3EnterInitializationMode``'s, else the description's), whose last step may be shorter.
fmus/core/README.md defines the FMU's time, delays and FMI 3.0 state machine.

Examples
--------
>>> from orchestrator.cosim.fmus import fmu_path
>>> from orchestrator.cosim.system import Component
>>> import tempfile, pathlib
>>> out = pathlib.Path(tempfile.mkdtemp()) / "one.fmu"
>>> write_system_fmu(out, [Component("sg", fmu_path("SynchronousGenerator"))], [], 1e-3,
...                  outputs=[("sg", "omega")]).name
'one.fmu'
"""

from __future__ import annotations

import hashlib
import os
import shutil
import struct
import tempfile
import uuid
import zipfile
from collections.abc import Sequence
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

from orchestrator.cosim import core
from orchestrator.cosim.files import markdown_table, zip_folder
from orchestrator.cosim.fmi import _parse_start
from orchestrator.cosim.system import (
    Component,
    Connection,
    Delivery,
    Event,
    ExtrapolatedInput,
    RotatingInput,
    Signal,
    time_grid,
    unit_info,
)

__all__ = ["write_system_fmu", "PLATFORM", "PLATFORM3", "FMI_VERSIONS"]

_X86 = os.uname().machine in ("x86_64", "AMD64")
#: the FMI 2.0 platform folder of the binary
PLATFORM = "linux64" if _X86 else "aarch64-linux"
#: the FMI 3.0 platform folder of the binary
PLATFORM3 = "x86_64-linux" if _X86 else "aarch64-linux"
#: the API versions a system FMU can have
FMI_VERSIONS = (2, 3)
#: the XML type of a kind, per FMI version
_XML_TYPES = {2: {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean"},
              3: {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}}  # fmt: skip


def _start(info, component: Component, el, kind: str):
    """The start value of a unit's element: the component's (by the element's name or the
    name given), else the unit's own."""
    given = {info.element(component.name, k).name: v for k, v in component.start.items()}
    value = given[el.name] if el.name in given else _parse_start(el)[el.index].item()
    if kind == "Boolean":
        if isinstance(value, str):
            return value.strip().lower() in ("true", "1")
        return bool(value)
    if kind == "Integer":
        return int(float(value))
    return float(value)


def _xml_value(kind: str, value) -> str:
    if kind == "Boolean":
        return "true" if value else "false"
    if kind == "Integer":
        return str(int(value))
    return repr(float(value))


def _undefined_python_symbols(binary: Path) -> list[str]:
    """The libpython symbols (``Py...``, ``_Py...``) an ELF shared library leaves undefined
    (its dynamic symbol table); [] for a file that is not a 64-bit little-endian ELF."""
    data = binary.read_bytes()
    if data[:4] != b"\x7fELF" or data[4] != 2 or data[5] != 1:
        return []
    (shoff,) = struct.unpack_from("<Q", data, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", data, 0x3A)
    sections = [struct.unpack_from("<IIQQQQIIQQ", data, shoff + k * shentsize)
                for k in range(shnum)]  # fmt: skip
    out = []
    for _name, kind, _flags, _addr, off, size, link, _info, _align, entsize in sections:
        if kind != 11 or not entsize:  # SHT_DYNSYM
            continue
        strtab = sections[link][4]
        for k in range(size // entsize):
            st_name, _st_info, _other, shndx = struct.unpack_from("<IBBH", data, off + k * entsize)
            end = data.index(b"\0", strtab + st_name)
            name = data[strtab + st_name : end].decode(errors="replace")
            if shndx == 0 and name.lstrip("_").startswith("Py"):
                out.append(name)
    return out


def write_system_fmu(
    out: str | os.PathLike,
    components: Sequence[Component],
    connections: Sequence[Connection],
    step: float,
    *,
    ordering: str = "feedthrough",
    record: Sequence[tuple[str, str]] | None = None,
    events: Sequence[Event] = (),
    deliveries: Sequence[Delivery] = (),
    signals: Sequence[Signal] = (),
    rotating_inputs: Sequence[RotatingInput] = (),
    extrapolation: str = "rotation",
    extrapolated_inputs: Sequence[ExtrapolatedInput] = (),
    event_substeps: int = 1,
    outputs: Sequence[tuple[str, str]] = (),
    inputs: Sequence[tuple[str, str]] = (),
    parameters: Sequence[tuple[str, str]] = (),
    link_delay: float | None = None,
    start_time: float = 0.0,
    stop_time: float | None = None,
    name: str = "system",
    model_identifier: str = "mgcosim_system",
    description: str = "",
    fmi_version: int = 2,
) -> Path:
    """Write a system FMU.

    Parameters
    ----------
    out : path-like
        The ``.fmu`` file to write.
    components, connections, step, ordering, record, events, signals, rotating_inputs
        The system, as for :class:`~orchestrator.cosim.master.Master` (``record`` only says
        which variables each communication point reads, as a run of the master would).
    extrapolation, extrapolated_inputs, event_substeps
        The input extrapolation and the split of the steps that start at an event point,
        as for :class:`~orchestrator.cosim.master.Master`.
    deliveries : sequence of Delivery
        Events sent over a link; they move with the ``link_delay`` parameter.
    outputs, inputs, parameters : sequence of (component, variable)
        The units' variables the FMU exposes (named ``component.variable``).
    link_delay : float, optional
        The deliveries' delay (default: their link's).
    start_time, stop_time : float
        The default experiment; the time signals are tabulated on the communication points
        of [start_time, stop_time] (required when there are signals), and hold their last
        value after it.
    name, model_identifier, description : str
    fmi_version : {2, 3}
        The system FMU's API: FMI 2.0 (``modelDescription.xml`` with ``SourceFiles``) or
        FMI 3.0 (``instantiationToken``, Float64/Int32/Boolean variables and ``time``,
        ``sources/buildDescription.xml``).  The units inside keep their own versions.

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    ValueError
        For an unknown component or variable, a bad causality or type, a unit that needs
        libpython, or a description the core refuses (its message names the field).
    """
    if fmi_version not in FMI_VERSIONS:
        raise ValueError(f"fmi_version = {fmi_version!r} must be one of {FMI_VERSIONS}")
    out = Path(out)
    comps = {c.name: c for c in components}
    infos = {c.name: unit_info(c.name, c.fmu) for c in components}
    exposed: list[core.Exposed] = []
    xml_vars: list[str] = []
    vr = 1

    def unit_element(comp: str, var: str, what: str):
        if comp not in comps:
            raise ValueError(f"{what} {comp}.{var}: unknown component {comp!r}")
        el = infos[comp].element(comp, var)
        return el, core._kind(infos[comp], el)

    def add_xml(name, causality, variability, kind, desc, start=None, initial=None, ref=None):
        vtype = _XML_TYPES[fmi_version][kind]
        attrs = f'name={quoteattr(name)} valueReference="{vr if ref is None else ref}"'
        if desc:
            attrs += f" description={quoteattr(desc)}"
        attrs += f' causality="{causality}" variability="{variability}"'
        if initial:
            attrs += f' initial="{initial}"'
        value = "" if start is None else f' start="{_xml_value(kind, start)}"'
        if fmi_version == 3:
            xml_vars.append(f"    <{vtype} {attrs}{value}/>")
        else:
            xml_vars.append(
                f"    <ScalarVariable {attrs}>\n      <{vtype}{value}/>\n    </ScalarVariable>"
            )

    if fmi_version == 3:  # FMI 3.0 requires the independent variable
        exposed.append(core.Exposed(0, "time", "time"))
        add_xml("time", "independent", "continuous", "Real", "simulation time [s]", ref=0)
    for comp, var in outputs:
        el, kind = unit_element(comp, var, "output")
        if kind != "Real":
            raise ValueError(f"output {comp}.{var} is not a Real")
        exposed.append(core.Exposed(vr, f"{comp}.{var}", "output", comp, var))
        add_xml(f"{comp}.{var}", "output", "continuous", "Real", el.variable.description)
        vr += 1
    output_index = list(range(1, vr))
    for what, items in (("input", inputs), ("parameter", parameters)):
        for comp, var in items:
            el, kind = unit_element(comp, var, what)
            if what == "input" and el.causality != "input":
                raise ValueError(f"input {comp}.{var} is not an input of its unit")
            if what == "parameter" and el.causality != "parameter":
                raise ValueError(f"parameter {comp}.{var} is not a parameter of its unit")
            if kind not in _XML_TYPES[2]:
                raise ValueError(f"{what} {comp}.{var} is a {el.type}: not Real, Integer, Boolean")
            start = _start(infos[comp], comps[comp], el, kind)
            exposed.append(core.Exposed(vr, f"{comp}.{var}", what, comp, var, start))
            desc = el.variable.description
            if what == "input":
                varia = "continuous" if kind == "Real" else "discrete"
                add_xml(f"{comp}.{var}", "input", varia, kind, desc, start)
            else:
                varia = "tunable" if el.variability == "tunable" else "fixed"
                add_xml(f"{comp}.{var}", "parameter", varia, kind, desc, start, "exact")
            vr += 1
    exposed.append(core.Exposed(vr, "schedule", "schedule"))
    add_xml(
        "schedule",
        "parameter",
        "fixed",
        "Boolean",
        "apply the system's events and deliveries at their times (false: the importer sets "
        "the inputs and parameters)",
        True,
        "exact",
    )
    vr += 1
    if deliveries:
        delay = deliveries[0].link.delay if link_delay is None else link_delay
        exposed.append(core.Exposed(vr, "link_delay", "link_delay"))
        add_xml(
            "link_delay",
            "parameter",
            "tunable",
            "Real",
            "delay of the deliveries over the communication link [s]",
            delay,
            "exact",
        )
        vr += 1
    for k, c in enumerate(connections, start=1):
        exposed.append(core.Exposed(vr, f"delay[{k}]", "delay", connection=k))
        add_xml(
            f"delay[{k}]",
            "parameter",
            "tunable",
            "Real",
            f"delay of {c.src}.{c.src_var} -> {c.dst}.{c.dst_var} [s] (a multiple of h)",
            c.link.delay,
            "exact",
        )
        vr += 1

    # the units, unpacked once per FMU file; none may need libpython
    for c in components:
        platform = PLATFORM3 if infos[c.name].fmi_version == 3 else PLATFORM
        ident = infos[c.name].md.coSimulation.modelIdentifier
        binary = Path(infos[c.name].unzip) / "binaries" / platform / f"{ident}.so"
        needs = _undefined_python_symbols(binary) if binary.is_file() else []
        if needs:
            raise ValueError(
                f"component {c.name}: the binary of {Path(c.fmu).name} leaves libpython's "
                f"symbols undefined ({', '.join(sorted(needs)[:3])}, ...): it runs in a Python "
                "process (the compiled engine hosts it there), not inside a system FMU, which "
                "an importer loads without Python"
            )
    folders: dict[str, str] = {}
    unit_dirs: dict[str, str] = {}
    for c in components:
        path = str(Path(c.fmu).resolve())
        if path not in folders:
            stem = Path(c.fmu).stem
            while stem in folders.values():
                stem += "_"
            folders[path] = stem
        unit_dirs[c.name] = f"units/{folders[path]}"
    tables = []
    if signals:
        if stop_time is None:
            raise ValueError("a system FMU with time signals needs stop_time (their horizon)")
        times = [e.time for e in events] + [d.arrival for d in deliveries]
        grid = time_grid(start_time, stop_time, step, times)
        tables = [(s, grid, core._signal_values(s, grid)) for s in signals]
    common = dict(
        components=components,
        connections=connections,
        step=step,
        ordering=ordering,
        record=record,
        signals=tables,
        rotating_inputs=rotating_inputs,
        extrapolation=extrapolation,
        extrapolated_inputs=extrapolated_inputs,
        event_substeps=event_substeps,
        events=events,
        start_time=start_time,
        deliveries=deliveries,
        exposed=exposed,
        name=name,
        link_delay=link_delay,
        unit_dirs=unit_dirs,
        infos=infos,
    )
    text, blob = core.describe(**common)
    guid = "{" + str(_uuid(text, blob)) + "}"
    text, blob = core.describe(guid=guid, **common)

    with tempfile.TemporaryDirectory() as tmp:
        stage = Path(tmp) / "fmu"
        res = stage / "resources"
        (res / "units").mkdir(parents=True)
        for path, stem in folders.items():
            with zipfile.ZipFile(path) as zf:
                zf.extractall(res / "units" / stem)
        (res / "system.txt").write_text(text)
        if blob:
            (res / "signals.bin").write_bytes(blob)
        # the core checks the description the way an importer's instantiation will
        with core.CoreSystem(text, blob, base_dir=res) as cs:
            cs.plan()
        binaries = stage / "binaries" / (PLATFORM3 if fmi_version == 3 else PLATFORM)
        binaries.mkdir(parents=True)
        shutil.copyfile(core.library_path(), binaries / f"{model_identifier}.so")
        sources = stage / "sources"
        sources.mkdir()
        for f in sorted(core.sources_dir().iterdir()):
            if f.suffix in (".c", ".h"):
                shutil.copyfile(f, sources / f.name)
        if fmi_version == 3:
            (sources / "buildDescription.xml").write_text(
                _build_description(model_identifier, core.source_files())
            )
        doc = stage / "documentation"
        doc.mkdir()
        shutil.copyfile(core.sources_dir() / "README.md", doc / "core.md")
        (doc / "system.md").write_text(_system_md(name, description, step, exposed, components))
        experiment = f'startTime="{start_time!r}"'
        if stop_time is not None:
            experiment += f' stopTime="{float(stop_time)!r}"'
        experiment += f' stepSize="{float(step)!r}"'
        description = description or f"the co-simulation system {name} as one FMU"
        render = _model_description3 if fmi_version == 3 else _model_description2
        xml = render(name, guid, description, model_identifier, experiment, xml_vars,
                     output_index)  # fmt: skip
        (stage / "modelDescription.xml").write_text(xml)
        zip_folder(stage, out)
    return out


_LOG_CATEGORIES = """  <LogCategories>
    <Category name="logStatusError" description="Errors (always logged)"/>
    <Category name="logAll" description="Everything the units log"/>
  </LogCategories>"""


def _model_description2(name, guid, description, model_identifier, experiment, xml_vars,
                        output_index) -> str:  # fmt: skip
    """The FMI 2.0 modelDescription.xml; the core library's sources are what fmpy compile
    builds."""
    structure = "\n".join(f'      <Unknown index="{i}" dependencies=""/>' for i in output_index)
    initial = "\n".join(f'      <Unknown index="{i}"/>' for i in output_index)
    sources_xml = "\n".join(f'      <File name="{f}"/>' for f in core.source_files())
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName={quoteattr(name)}
  guid="{guid}"
  description={quoteattr(description)}
  generationTool="mgcosim orchestrator.cosim.system_fmu"
  variableNamingConvention="structured"
  numberOfEventIndicators="0">

  <CoSimulation
    modelIdentifier="{escape(model_identifier)}"
    needsExecutionTool="false"
    canHandleVariableCommunicationStepSize="true"
    canInterpolateInputs="false"
    maxOutputDerivativeOrder="0"
    canRunAsynchronuously="false"
    canBeInstantiatedOnlyOncePerProcess="false"
    canNotUseMemoryManagementFunctions="true"
    canGetAndSetFMUstate="false"
    canSerializeFMUstate="false"
    providesDirectionalDerivative="false">
    <SourceFiles>
{sources_xml}
    </SourceFiles>
  </CoSimulation>

{_LOG_CATEGORIES}

  <DefaultExperiment {experiment}/>

  <ModelVariables>
{chr(10).join(xml_vars)}
  </ModelVariables>

  <ModelStructure>
    <Outputs>
{structure}
    </Outputs>
    <InitialUnknowns>
{initial}
    </InitialUnknowns>
  </ModelStructure>

</fmiModelDescription>
"""


def _model_description3(name, guid, description, model_identifier, experiment, xml_vars,
                        output_index) -> str:  # fmt: skip
    """The FMI 3.0 modelDescription.xml: no Event Mode, no Intermediate Update, no FMU state;
    the outputs depend on no input (they change with the next fmi3DoStep)."""
    outputs = "\n".join(f'    <Output valueReference="{i}" dependencies=""/>' for i in output_index)
    initial = "\n".join(
        f'    <InitialUnknown valueReference="{i}" dependencies=""/>' for i in output_index
    )
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="3.0"
  modelName={quoteattr(name)}
  instantiationToken="{guid}"
  description={quoteattr(description)}
  generationTool="mgcosim orchestrator.cosim.system_fmu"
  variableNamingConvention="structured">

  <CoSimulation
    modelIdentifier="{escape(model_identifier)}"
    needsExecutionTool="false"
    canBeInstantiatedOnlyOncePerProcess="false"
    canGetAndSetFMUState="false"
    canSerializeFMUState="false"
    providesDirectionalDerivatives="false"
    providesAdjointDerivatives="false"
    providesPerElementDependencies="false"
    canHandleVariableCommunicationStepSize="true"
    maxOutputDerivativeOrder="0"
    providesIntermediateUpdate="false"
    canReturnEarlyAfterIntermediateUpdate="false"
    hasEventMode="false"
    providesEvaluateDiscreteStates="false"/>

{_LOG_CATEGORIES}

  <DefaultExperiment {experiment}/>

  <ModelVariables>
{chr(10).join(xml_vars)}
  </ModelVariables>

  <ModelStructure>
{outputs}
{initial}
  </ModelStructure>

</fmiModelDescription>
"""


def _build_description(model_identifier: str, files) -> str:
    """sources/buildDescription.xml of an FMI 3.0 system FMU: the core library's sources."""
    sources = "\n".join(f'      <SourceFile name="{f}"/>' for f in files)
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiBuildDescription fmiVersion="3.0">
  <BuildConfiguration modelIdentifier="{escape(model_identifier)}">
    <SourceFileSet language="C99">
{sources}
    </SourceFileSet>
  </BuildConfiguration>
</fmiBuildDescription>
"""


def _uuid(text: str, blob: bytes) -> uuid.UUID:
    """A GUID from the content: it changes when the description or the signals change."""
    h = hashlib.sha256(text.encode() + blob).digest()
    return uuid.UUID(bytes=h[:16], version=4)


def _system_md(name, description, step, exposed, components) -> str:
    units = markdown_table(["units"], [[f"{c.name}: {Path(c.fmu).name}"] for c in components])
    variables = markdown_table(
        ["value reference", "variable", "kind"], [[x.vr, x.name, x.kind] for x in exposed]
    )
    head = [f"# {name}", "", description, "", f"Internal step h = {step!r} s.", ""]
    return "\n".join([*head, units, "", variables]) + "\n"
