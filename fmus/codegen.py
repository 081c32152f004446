#!/usr/bin/env python3
"""Generate modelDescription.xml, the C variable table and the docs of one FMU kind.

Each FMU kind is defined once, in ``fmus/<Kind>/model.toml``.  This script renders from
that single definition

* ``modelDescription.xml`` (FMI 2.0, Co-Simulation and Model Exchange),
* ``model_vars.h``: value references, the variable table used by the shared runtime
  (names, types, causality, variability, start, min/max, flags) and index macros,
* ``<Kind>.md``: the variable table as Markdown for the docs,

so the three cannot drift.  It uses the standard library only, because it runs at build
time (CMake calls it) where nothing else may be installed.

Usage::

    python codegen.py fmus/SynchronousGenerator/model.toml OUTDIR [--dim G=4 ...]

The definition format is documented in ``fmus/README.md``.
"""

from __future__ import annotations

import argparse
import hashlib
import re
import sys
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import escape

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: tomli (a build requirement there) is the same parser
    import tomli as tomllib

CAUSALITIES = {"parameter", "calculatedParameter", "input", "output", "local"}
VARIABILITIES = {"constant", "fixed", "tunable", "discrete", "continuous"}
TYPES = {"Real", "Integer", "Boolean"}
NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")

# single-letter codes shared with fmus/common/runtime.h
C_TYPE = {"Real": "VT_REAL", "Integer": "VT_INTEGER", "Boolean": "VT_BOOLEAN"}
C_CAUS = {
    "parameter": "CA_PARAMETER",
    "calculatedParameter": "CA_CALCULATED_PARAMETER",
    "input": "CA_INPUT",
    "output": "CA_OUTPUT",
    "local": "CA_LOCAL",
}
C_VARI = {
    "constant": "VA_CONSTANT",
    "fixed": "VA_FIXED",
    "tunable": "VA_TUNABLE",
    "discrete": "VA_DISCRETE",
    "continuous": "VA_CONTINUOUS",
}


# FMI 2.0 (section 2.2.7, the tables of causality x variability and of initial): the legal
# combinations and, for each, the values ``initial`` may take, the default first (cases A-E of
# the standard).  ``()``: no initial attribute at all (inputs, case D).
INITIAL = {
    ("output", "constant"): ("exact",),  # A
    ("local", "constant"): ("exact",),  # A
    ("parameter", "fixed"): ("exact", "approx"),  # B
    ("parameter", "tunable"): ("exact", "approx"),  # B
    ("calculatedParameter", "fixed"): ("calculated", "approx"),  # C
    ("calculatedParameter", "tunable"): ("calculated", "approx"),  # C
    ("local", "fixed"): ("calculated", "approx"),  # C
    ("local", "tunable"): ("calculated", "approx"),  # C
    ("input", "discrete"): (),  # D
    ("input", "continuous"): (),  # D
    ("output", "discrete"): ("calculated", "exact", "approx"),  # E
    ("output", "continuous"): ("calculated", "exact", "approx"),  # E
    ("local", "discrete"): ("calculated", "exact", "approx"),  # E
    ("local", "continuous"): ("calculated", "exact", "approx"),  # E
}

# the shared runtime and the API layer of each FMI version (fmus/common/), compiled with the
# model folder's C files
COMMON_SOURCES = {2: ("runtime.c", "fmi2Functions.c"), 3: ("runtime.c", "fmi3Functions.c")}

# the smallest normal positive double: ``positive`` (x > 0) is rendered as this inclusive min
POSITIVE_MIN = sys.float_info.min
# the GUID is the hash of the generated files with this in place of the GUID itself
GUID_PLACEHOLDER = "{00000000-0000-0000-0000-000000000000}"


class DefinitionError(ValueError):
    """A model.toml that does not describe a valid FMU."""


def check_combination(
    path: Path, where: str, vtype: str, caus: str, vari: str, initial: str | None, start
) -> str | None:
    """Check causality, variability, initial and start against the FMI 2.0 tables.

    Parameters
    ----------
    path : Path
        The definition (for the message).
    where : str
        Which variable (for the message).
    vtype, caus, vari : str
        Type, causality and variability.
    initial : str or None
        The ``initial`` given in model.toml (None: the default of the combination, which for
        an output or local is ``exact`` when a start value is given, else ``calculated``).
    start
        The start value given, or None.

    Returns
    -------
    str or None
        The initial the variable takes (None for inputs, which have no initial attribute).

    Raises
    ------
    DefinitionError
        For a combination the standard does not allow, naming the variable and the values.
    """
    combo = f"causality={caus!r}, variability={vari!r}"
    if vari == "continuous" and vtype != "Real":
        raise _err(path, where, f"variability='continuous' is for Real variables only, not {vtype}")
    if (caus, vari) not in INITIAL:
        raise _err(path, where, f"{combo} is not a legal combination in FMI 2.0")
    allowed = INITIAL[(caus, vari)]
    if not allowed:
        if initial is not None:
            raise _err(path, where, f"{combo} takes no initial attribute, got {initial!r}")
        if start is None:
            raise _err(path, where, f"an input needs a start value ({combo})")
        return None
    if initial is None:
        if "exact" in allowed and ("calculated" not in allowed or start is not None):
            initial = "exact"
        else:
            initial = allowed[0]
    if initial not in allowed:
        raise _err(path, where, f"initial={initial!r} is not allowed for {combo} ({allowed})")
    if initial == "calculated" and start is not None:
        raise _err(path, where, f"initial='calculated' takes no start value ({combo})")
    if initial in ("exact", "approx") and start is None:
        raise _err(path, where, f"initial={initial!r} needs a start value ({combo})")
    return initial


@dataclass
class Var:
    """One scalar variable of the FMU (arrays are expanded to scalars)."""

    name: str  # FMI name, e.g. ``alpha[2]`` or ``der(delta)``
    base: str  # C base name, e.g. ``alpha`` or ``der_delta``
    element: int  # 0-based element in an array, 0 for scalars
    type: str
    causality: str
    variability: str
    initial: str | None
    start: float | int | bool | None
    unit: str | None
    description: str
    minimum: float | None = None
    maximum: float | None = None
    positive: bool = False
    state: bool = False
    derivative_of: str | None = None  # FMI name of the state
    depends: list[str] | None = None  # None: depends on everything
    shape: tuple[int, ...] = ()  # array shape (FMI 3.0 renders one array variable)
    intermediate_update: bool = False  # FMI 3.0: settable in the intermediate-update callback
    vr: int = -1
    index: int = -1  # position in the per-type storage array


@dataclass
class Model:
    """The whole definition after array expansion."""

    name: str
    description: str
    dims: dict[str, int]
    step: float
    stop: float
    guid: str
    variables: list[Var] = field(default_factory=list)
    #: arrays with a size of 0 (no variables): (C base name, type, value reference and
    #: storage index they would start at) for the C macros the model code refers to
    empty: list[tuple[str, str, int, int]] = field(default_factory=list)
    token: str = GUID_PLACEHOLDER  # FMI 3.0 instantiationToken
    log_categories: list[tuple[str, str]] = field(default_factory=list)
    needs_resources: bool = False
    sources: list[str] = field(default_factory=list)  # the model folder's C files

    def by_name(self, name: str) -> Var:
        for v in self.variables:
            if v.name == name:
                return v
        raise DefinitionError(f"unknown variable {name!r}")


def _err(path: Path, where: str, msg: str) -> DefinitionError:
    return DefinitionError(f"{path}: {where}: {msg}")


def load(path: Path, dim_overrides: dict[str, int] | None = None) -> Model:
    """Read and check ``model.toml``; expand arrays; assign value references.

    Parameters
    ----------
    path : Path
        The definition file.
    dim_overrides : dict, optional
        Structural sizes that replace those of the ``[dims]`` table (set at build time).

    Returns
    -------
    Model
    """
    raw_text = path.read_bytes()
    try:
        data = tomllib.loads(raw_text.decode())
    except tomllib.TOMLDecodeError as exc:
        raise _err(path, "toml", str(exc)) from exc
    meta = data.get("model", {})
    name = meta.get("name")
    if not name or not NAME_RE.match(name):
        raise _err(path, "[model] name", f"invalid model identifier {name!r}")
    dims = {k: int(v) for k, v in data.get("dims", {}).items()}
    for k, v in (dim_overrides or {}).items():
        if k not in dims:
            raise _err(path, "--dim", f"unknown dimension {k!r} (known: {sorted(dims)})")
        dims[k] = int(v)
    # a size may be 0 where [dims_min] says so (its arrays then have no variables)
    lowest = {k: int(v) for k, v in data.get("dims_min", {}).items()}
    for k, v in lowest.items():
        if k not in dims or v not in (0, 1):
            raise _err(path, f"[dims_min] {k}", "must name a size of [dims] and be 0 or 1")
    for k, v in dims.items():
        if v < lowest.get(k, 1):
            raise _err(path, f"[dims] {k}", f"must be >= {lowest.get(k, 1)}, got {v}")

    # the GUID is set by render_all from the generated files
    guid = GUID_PLACEHOLDER

    model = Model(
        name=name,
        description=meta.get("description", ""),
        dims=dims,
        step=float(meta.get("step", 1e-3)),
        stop=float(meta.get("stop", 10.0)),
        guid=guid,
        needs_resources=bool(meta.get("needs_resources", False)),
        sources=sorted(p.name for p in path.parent.glob("*.c")),
    )
    if "model.c" not in model.sources:
        raise _err(path, "sources", "the model folder has no model.c")
    model.log_categories = [
        ("logEvents", "Events and discrete updates"),
        ("logStatusWarning", "Warnings"),
        ("logStatusError", "Errors"),
        ("logAll", "Everything, including every FMI call"),
    ]

    specs = list(data.get("var", []))
    # every kind has the Co-Simulation sub-step; the runtime integrates with it
    specs.append(
        {
            "name": "h_int",
            "causality": "parameter",
            "variability": "fixed",
            "start": float(meta.get("substep", 1e-4)),
            "unit": "s",
            "positive": True,
            "min": 1e-9,  # a floor: a step of 1 s is 1e9 sub-steps at most
            "description": meta.get(
                "substep_description",
                "internal fixed RK4 sub-step of Co-Simulation doStep (the step is cut "
                "into equal sub-steps no longer than this, and at time events)",
            ),
        }
    )
    # the states in order; a state array of size 0 as its base name (its derivatives' place)
    states: list[Var | str] = []
    empty_at: list[tuple[str, str, int]] = []  # (base, type, position in model.variables)
    for n, spec in enumerate(specs, start=1):
        where = f"var #{n} ({spec.get('name', '?')})"
        vname = spec.get("name", "")
        if not NAME_RE.match(vname):
            raise _err(path, where, f"invalid name {vname!r}")
        vtype = spec.get("type", "Real")
        if vtype not in TYPES:
            raise _err(path, where, f"type must be one of {sorted(TYPES)}")
        caus = spec.get("causality", "local")
        if caus not in CAUSALITIES:
            raise _err(path, where, f"causality must be one of {sorted(CAUSALITIES)}")
        is_state = bool(spec.get("state", False))
        default_var = {
            "parameter": "fixed",
            "calculatedParameter": "fixed",
            "input": "continuous" if vtype == "Real" else "discrete",
            "output": "continuous" if vtype == "Real" else "discrete",
            "local": "continuous" if vtype == "Real" else "discrete",
        }[caus]
        vari = spec.get("variability", default_var)
        if vari not in VARIABILITIES:
            raise _err(path, where, f"variability must be one of {sorted(VARIABILITIES)}")
        if is_state and (caus != "local" or vtype != "Real" or vari != "continuous"):
            raise _err(path, where, "a state must be a continuous local Real")
        if "description" not in spec:
            raise _err(path, where, "every variable needs a description")
        if vtype == "Real" and caus in {"parameter", "input", "output"} and "unit" not in spec:
            raise _err(
                path, where, "every Real parameter, input and output needs a unit ('1' if none)"
            )
        start = spec.get("start")
        if caus in {"parameter", "input"} and start is None:
            raise _err(path, where, f"a {caus} needs a start value")
        initial = check_combination(path, where, vtype, caus, vari, spec.get("initial"), start)
        iu = spec.get("intermediate_update", False)
        if not isinstance(iu, bool):
            raise _err(path, where, f"intermediate_update must be true or false, got {iu!r}")
        if iu and not (caus == "input" and vtype == "Real" and vari == "continuous"):
            raise _err(path, where, "intermediate_update is for continuous Real inputs only")
        dim = spec.get("dim")
        shape: list[int] = []
        for d in [] if dim is None else (dim if isinstance(dim, list) else [dim]):
            if isinstance(d, str):
                if d not in dims:
                    raise _err(path, where, f"dimension {d!r} is not in [dims]")
                shape.append(dims[d])
            else:
                shape.append(int(d))
        count = 1
        for d in shape:
            count *= d
        starts = start if isinstance(start, list) else [start] * count
        resized = dim_overrides and any(
            d in dim_overrides
            for d in ([] if dim is None else (dim if isinstance(dim, list) else [dim]))
        )
        if len(starts) != count and isinstance(start, list) and resized:
            # the lists describe the default sizes: a build with other sizes keeps the first
            # values and pads with zero (the importer sets what it needs)
            pad = False if vtype == "Boolean" else 0
            starts = (list(starts) + [pad] * count)[:count]
        if len(starts) != count:
            raise _err(path, where, f"{len(starts)} start values for {count} elements")
        if count == 0:
            empty_at.append((vname, vtype, len(model.variables)))
            if is_state:
                states.append(vname)
        for k in range(count):
            # row-major: element k of shape (a, b) is [k // b + 1, k % b + 1]
            idx, rest = [], k
            for d in reversed(shape):
                idx.append(rest % d + 1)
                rest //= d
            subscript = ",".join(str(i) for i in reversed(idx))
            fmi_name = f"{vname}[{subscript}]" if shape else vname
            v = Var(
                name=fmi_name,
                base=vname,
                element=k,
                type=vtype,
                causality=caus,
                variability=vari,
                initial=initial,
                start=starts[k],
                unit=spec.get("unit"),
                description=spec["description"],
                minimum=_effective_min(spec.get("min"), bool(spec.get("positive", False))),
                maximum=spec.get("max"),
                positive=bool(spec.get("positive", False)),
                state=is_state,
                depends=spec.get("depends"),
                shape=tuple(shape),
                intermediate_update=iu,
            )
            model.variables.append(v)
            if is_state:
                states.append(v)

    # one derivative variable per state, in state order
    for s in states:
        if isinstance(s, str):  # a state array of size 0: no derivatives either
            empty_at.append((f"der_{s}", "Real", len(model.variables)))
            continue
        unit = f"{s.unit}/s" if s.unit and s.unit != "1" else "1/s"
        model.variables.append(
            Var(
                name=f"der({s.name})",
                base=f"der_{s.base}",
                element=s.element,
                type="Real",
                causality="local",
                variability="continuous",
                initial="calculated",
                start=None,
                unit=unit,
                description=f"time derivative of {s.name}",
                derivative_of=s.name,
                shape=s.shape,
            )
        )

    seen: set[str] = set()
    counters = {t: 0 for t in TYPES}
    for vr in range(len(model.variables) + 1):
        for base, vtype, at in empty_at:
            if at == vr:
                model.empty.append((base, vtype, vr, counters[vtype]))
        if vr == len(model.variables):
            break
        v = model.variables[vr]
        if v.name in seen:
            raise _err(path, v.name, "duplicate variable name")
        seen.add(v.name)
        v.vr = vr
        v.index = counters[v.type]
        counters[v.type] += 1
    # dependencies name inputs (or the word "states"); check them now
    empty_bases = {e[0] for e in model.empty}
    for v in model.variables:
        for dep in v.depends or []:
            if dep == "states" or dep in empty_bases:
                continue
            targets = [w for w in model.variables if w.base == dep or w.name == dep]
            if not targets or any(t.causality != "input" for t in targets):
                raise _err(path, v.name, f"dependency {dep!r} is not an input")
    return model


def _effective_min(minimum, positive: bool):
    """The inclusive min that ``positive`` (x > 0) and ``min`` together amount to."""
    if not positive:
        return minimum
    return POSITIVE_MIN if minimum is None or minimum < POSITIVE_MIN else minimum


def _fmt(x) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, int):
        return str(x)
    return repr(float(x))


def render_xml(model: Model) -> str:
    """Render modelDescription.xml (FMI 2.0)."""
    states = [v for v in model.variables if v.state]
    units = sorted({v.unit for v in model.variables if v.type == "Real" and v.unit})
    sources = "\n".join(f'      <File name="{f}"/>' for f in [*COMMON_SOURCES[2], *model.sources])
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<fmiModelDescription",
        '  fmiVersion="2.0"',
        f'  modelName="{model.name}"',
        f'  guid="{model.guid}"',
        f'  description="{escape(model.description)}"',
        '  generationTool="mgcosim fmus/codegen.py"',
        '  variableNamingConvention="structured"',
        '  numberOfEventIndicators="0">',
        "",
        "  <ModelExchange",
        f'    modelIdentifier="{model.name}"',
        '    canGetAndSetFMUstate="true"',
        '    canSerializeFMUstate="true"',
        '    canNotUseMemoryManagementFunctions="true">',
        "    <SourceFiles>",
        sources,
        "    </SourceFiles>",
        "  </ModelExchange>",
        "",
        "  <CoSimulation",
        f'    modelIdentifier="{model.name}"',
        '    canHandleVariableCommunicationStepSize="true"',
        '    canInterpolateInputs="true"',
        '    canGetAndSetFMUstate="true"',
        '    canSerializeFMUstate="true"',
        '    canNotUseMemoryManagementFunctions="true">',
        "    <SourceFiles>",
        sources,
        "    </SourceFiles>",
        "  </CoSimulation>",
        "",
    ]
    if units:
        out.append("  <UnitDefinitions>")
        out += [f'    <Unit name="{escape(u)}"/>' for u in units]
        out.append("  </UnitDefinitions>")
        out.append("")
    out.append("  <LogCategories>")
    out += [
        f'    <Category name="{n}" description="{escape(d)}"/>' for n, d in model.log_categories
    ]
    out.append("  </LogCategories>")
    out.append("")
    out.append(
        f'  <DefaultExperiment startTime="0" stopTime="{_fmt(model.stop)}" '
        f'stepSize="{_fmt(model.step)}"/>'
    )
    out.append("")
    out.append("  <ModelVariables>")
    for v in model.variables:
        attrs = [
            f'name="{escape(v.name)}"',
            f'valueReference="{v.vr}"',
            f'description="{escape(v.description)}"',
            f'causality="{v.causality}"',
            f'variability="{v.variability}"',
        ]
        if v.initial and not (v.causality == "parameter" and v.initial == "exact"):
            attrs.append(f'initial="{v.initial}"')
        tattrs = []
        if v.type == "Real":
            if v.derivative_of:
                tattrs.append(f'derivative="{model.by_name(v.derivative_of).vr + 1}"')
            if v.unit:
                tattrs.append(f'unit="{escape(v.unit)}"')
            if v.minimum is not None:
                tattrs.append(f'min="{_fmt(v.minimum)}"')
            if v.maximum is not None:
                tattrs.append(f'max="{_fmt(v.maximum)}"')
        if v.start is not None and v.initial != "calculated":
            tattrs.append(f'start="{_fmt(v.start)}"')
        out.append(f"    <!-- {v.vr + 1} -->")
        out.append(f"    <ScalarVariable {' '.join(attrs)}>")
        out.append(f"      <{v.type} {' '.join(tattrs)}/>")
        out.append("    </ScalarVariable>")
    out.append("  </ModelVariables>")
    out.append("")

    def deps(v: Var) -> str:
        if v.depends is None:
            return ""
        idx: list[int] = []
        for d in v.depends:
            if d == "states":
                idx += [s.vr + 1 for s in states]
            else:
                idx += [w.vr + 1 for w in model.variables if w.base == d or w.name == d]
        return f' dependencies="{" ".join(str(i) for i in sorted(set(idx)))}"'

    out.append("  <ModelStructure>")
    outputs = [v for v in model.variables if v.causality == "output"]
    if outputs:
        out.append("    <Outputs>")
        out += [f'      <Unknown index="{v.vr + 1}"{deps(v)}/>' for v in outputs]
        out.append("    </Outputs>")
    ders = [v for v in model.variables if v.derivative_of]
    if ders:
        out.append("    <Derivatives>")
        out += [f'      <Unknown index="{v.vr + 1}"/>' for v in ders]
        out.append("    </Derivatives>")
    initial_unknowns = [
        v
        for v in model.variables
        if (v.causality == "output" and v.initial in {"approx", "calculated"})
        or v.causality == "calculatedParameter"
        or ((v.state or v.derivative_of) and v.initial in {"approx", "calculated"})
    ]
    if initial_unknowns:
        out.append("    <InitialUnknowns>")
        out += [f'      <Unknown index="{v.vr + 1}"/>' for v in initial_unknowns]
        out.append("    </InitialUnknowns>")
    out.append("  </ModelStructure>")
    out.append("")
    out.append("</fmiModelDescription>")
    return "\n".join(out) + "\n"


def _c_double(x) -> str:
    if x is None:
        return "0.0"
    if isinstance(x, bool):
        return "1.0" if x else "0.0"
    return repr(float(x))


def render_header(model: Model) -> str:
    """Render model_vars.h: sizes, index macros and the variable table."""
    n = {t: sum(1 for v in model.variables if v.type == t) for t in TYPES}
    states = [v for v in model.variables if v.state]
    ders = [v for v in model.variables if v.derivative_of]
    lines = [
        f"/* Generated by fmus/codegen.py from {model.name}/model.toml. Do not edit. */",
        "#ifndef MODEL_VARS_H",
        "#define MODEL_VARS_H",
        "",
        '#include "runtime_types.h"',
        "",
        f"#define MODEL_IDENTIFIER {model.name}",
        f'#define MODEL_NAME "{model.name}"',
        f'#define MODEL_GUID "{model.guid}"',
        f"#define MODEL_NEEDS_RESOURCES {1 if model.needs_resources else 0}",
        f"#define N_VARIABLES {len(model.variables)}",
        f"#define N_REALS {max(n['Real'], 1)}",
        f"#define N_INTEGERS {max(n['Integer'], 1)}",
        f"#define N_BOOLEANS {max(n['Boolean'], 1)}",
        f"#define N_STATES {len(states)}",
        f"#define DEFAULT_STEP {_c_double(model.step)}",
        "",
        "/* structural sizes */",
    ]
    lines += [f"#define DIM_{k} {v}" for k, v in model.dims.items()]
    lines.append("/* C array lengths of the sizes: at least 1 (C has no empty arrays) */")
    lines += [f"#define ALEN_{k} {max(v, 1)}" for k, v in model.dims.items()]
    lines.append("")
    lines.append("/* storage index of each variable (first element for arrays) */")
    done: set[str] = set()
    for v in model.variables:
        if v.base in done:
            continue
        done.add(v.base)
        prefix = {"Real": "IR", "Integer": "II", "Boolean": "IB"}[v.type]
        lines.append(f"#define {prefix}_{v.base} {v.index}")
    for base, vtype, _vr, index in model.empty:
        prefix = {"Real": "IR", "Integer": "II", "Boolean": "IB"}[vtype]
        lines.append(f"#define {prefix}_{base} {index} /* a size of 0: no elements */")
    lines.append("")
    lines.append("/* value reference of each variable (first element for arrays) */")
    done.clear()
    for v in model.variables:
        if v.base in done:
            continue
        done.add(v.base)
        lines.append(f"#define VR_{v.base} {v.vr}")
    for base, _vtype, vr, _index in model.empty:
        lines.append(f"#define VR_{base} {vr} /* a size of 0: no elements */")
    lines.append("")
    lines.append("static const VarInfo MODEL_VARIABLES[N_VARIABLES] = {")
    for v in model.variables:
        flags = []
        if v.positive:
            flags.append("VF_POSITIVE")
        if v.minimum is not None:
            flags.append("VF_MIN")
        if v.maximum is not None:
            flags.append("VF_MAX")
        if v.state:
            flags.append("VF_STATE")
        if v.derivative_of:
            flags.append("VF_DERIVATIVE")
        if v.initial == "exact" or v.causality == "input":
            flags.append("VF_EXACT")
        lines.append(
            f'    {{"{v.name}", {C_TYPE[v.type]}, {C_CAUS[v.causality]}, {C_VARI[v.variability]}, '
            f"{v.index}, {_c_double(v.start)}, {_c_double(v.minimum)}, {_c_double(v.maximum)}, "
            f"{' | '.join(flags) if flags else '0'}}},"
        )
    lines.append("};")
    lines.append("")
    real_inputs = [v for v in model.variables if v.type == "Real" and v.causality == "input"]
    lines.append(f"#define N_REAL_INPUTS {len(real_inputs)}")
    lines.append("/* storage index of every Real input (for input extrapolation) */")
    lines.append(f"static const int REAL_INPUT_INDEX[{max(len(real_inputs), 1)}] = {{")
    lines.append("    " + (", ".join(str(v.index) for v in real_inputs) or "0"))
    lines.append("};")
    lines.append("")
    if states:
        lines.append("static const int STATE_INDEX[N_STATES] = {")
        lines.append("    " + ", ".join(str(v.index) for v in states))
        lines.append("};")
        lines.append("static const int DERIVATIVE_INDEX[N_STATES] = {")
        lines.append("    " + ", ".join(str(v.index) for v in ders))
        lines.append("};")
    else:
        lines.append("static const int STATE_INDEX[1] = {0};")
        lines.append("static const int DERIVATIVE_INDEX[1] = {0};")
    lines.append("")
    lines.append("#endif /* MODEL_VARS_H */")
    return "\n".join(lines) + "\n"


def render_markdown(model: Model) -> str:
    """Render the variable table as Markdown."""
    rows = [
        f"# {model.name}",
        "",
        model.description,
        "",
        f"GUID `{model.guid}` (generated from `fmus/{model.name}/model.toml`; do not edit).",
        "",
    ]
    if model.dims:
        rows.append("Structural sizes: " + ", ".join(f"{k} = {v}" for k, v in model.dims.items()))
        rows.append("")
    rows += [
        "| vr | name | causality | variability | type | unit | start | description |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for v in model.variables:
        if v.derivative_of:
            continue
        start = "" if v.start is None or v.initial == "calculated" else _fmt(v.start)
        kind = "state" if v.state else v.causality
        rows.append(
            f"| {v.vr} | `{v.name}` | {kind} | {v.variability} | {v.type} | {v.unit or ''} | "
            f"{start} | {v.description} |"
        )
    return "\n".join(rows) + "\n"


# ---------------------------------------------------------------------------- FMI 3.0

FMI3_TYPE = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}


@dataclass
class Var3:
    """One FMI 3.0 variable: a scalar, or an array of the consecutive scalars of one name.

    Its value reference is that of its first element in FMI 2.0, so a scalar has the same
    value reference in both versions and element ``name[k]`` (row-major, 1-based) of an
    array has the FMI 2.0 value reference ``vr + k - 1``.
    """

    name: str
    elements: list[Var]

    @property
    def first(self) -> Var:
        return self.elements[0]

    @property
    def vr(self) -> int:
        return self.first.vr


def fmi3_variables(model: Model) -> list[Var3]:
    """The scalar variables grouped into FMI 3.0 variables (arrays by base name)."""
    out: list[Var3] = []
    for v in model.variables:
        if v.shape and v.element > 0:
            out[-1].elements.append(v)
            continue
        if v.shape:
            name = f"der({model.by_name(v.derivative_of).base})" if v.derivative_of else v.base
        else:
            name = v.name
        out.append(Var3(name=name, elements=[v]))
    return out


def _fmt3(values: list) -> str:
    return " ".join(_fmt(x) for x in values)


def render_xml3(model: Model) -> str:
    """Render modelDescription.xml (FMI 3.0): array variables, Float64/Int32/Boolean, the
    intermediate-update inputs."""
    vars3 = fmi3_variables(model)
    of_scalar = {e.name: w for w in vars3 for e in w.elements}
    states = [w for w in vars3 if w.first.state]
    units = sorted({v.unit for v in model.variables if v.type == "Real" and v.unit})
    iu = any(v.intermediate_update for v in model.variables)
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<fmiModelDescription",
        '  fmiVersion="3.0"',
        f'  modelName="{model.name}"',
        f'  instantiationToken="{model.token}"',
        f'  description="{escape(model.description)}"',
        '  generationTool="mgcosim fmus/codegen.py"',
        '  variableNamingConvention="structured">',
        "",
        "  <ModelExchange",
        f'    modelIdentifier="{model.name}"',
        '    canGetAndSetFMUState="true"',
        '    canSerializeFMUState="true"/>',
        "",
        "  <CoSimulation",
        f'    modelIdentifier="{model.name}"',
        '    canGetAndSetFMUState="true"',
        '    canSerializeFMUState="true"',
        '    canHandleVariableCommunicationStepSize="true"'
        + ('\n    providesIntermediateUpdate="true"/>' if iu else "/>"),
        "",
    ]
    if units:
        out.append("  <UnitDefinitions>")
        out += [f'    <Unit name="{escape(u)}"/>' for u in units]
        out.append("  </UnitDefinitions>")
        out.append("")
    out.append("  <LogCategories>")
    out += [
        f'    <Category name="{n}" description="{escape(d)}"/>' for n, d in model.log_categories
    ]
    out.append("  </LogCategories>")
    out.append("")
    out.append(
        f'  <DefaultExperiment startTime="0" stopTime="{_fmt(model.stop)}" '
        f'stepSize="{_fmt(model.step)}"/>'
    )
    out.append("")
    out.append("  <ModelVariables>")
    # FMI 3.0 wants exactly one independent variable; its value reference follows the last
    # scalar's, so every other keeps its FMI 2.0 value reference
    out.append(
        f'    <Float64 name="time" valueReference="{len(model.variables)}" '
        'description="simulation time" causality="independent" variability="continuous" '
        'unit="s"/>'
    )
    for w in vars3:
        v = w.first
        desc = f"time derivative of {model.by_name(v.derivative_of).base}" if (
            v.derivative_of and v.shape) else v.description  # fmt: skip
        attrs = [
            f'name="{escape(w.name)}"',
            f'valueReference="{w.vr}"',
            f'description="{escape(desc)}"',
            f'causality="{v.causality}"',
            f'variability="{v.variability}"',
        ]
        if v.initial and not (v.causality == "parameter" and v.initial == "exact"):
            attrs.append(f'initial="{v.initial}"')
        if v.intermediate_update:
            attrs.append('intermediateUpdate="true"')
        if v.type == "Real":
            if v.unit:
                attrs.append(f'unit="{escape(v.unit)}"')
            if v.minimum is not None:
                attrs.append(f'min="{_fmt(v.minimum)}"')
            if v.maximum is not None:
                attrs.append(f'max="{_fmt(v.maximum)}"')
        elif v.type == "Integer":
            if v.minimum is not None:
                attrs.append(f'min="{int(v.minimum)}"')
            if v.maximum is not None:
                attrs.append(f'max="{int(v.maximum)}"')
        if v.start is not None and v.initial != "calculated":
            attrs.append(f'start="{_fmt3([e.start for e in w.elements])}"')
        if v.derivative_of:
            attrs.append(f'derivative="{of_scalar[v.derivative_of].vr}"')
        tag = FMI3_TYPE[v.type]
        if v.shape:
            out.append(f"    <{tag} {' '.join(attrs)}>")
            out += [f'      <Dimension start="{d}"/>' for d in v.shape]
            out.append(f"    </{tag}>")
        else:
            out.append(f"    <{tag} {' '.join(attrs)}/>")
    out.append("  </ModelVariables>")
    out.append("")

    def deps(w: Var3) -> str:
        v = w.first
        if v.depends is None:
            return ""
        refs: set[int] = set()
        for d in v.depends:
            if d == "states":
                refs |= {s.vr for s in states}
            else:
                refs |= {of_scalar[x.name].vr for x in model.variables if d in (x.base, x.name)}
        return f' dependencies="{" ".join(str(i) for i in sorted(refs))}"'

    out.append("  <ModelStructure>")
    out += [f'    <Output valueReference="{w.vr}"{deps(w)}/>' for w in vars3
            if w.first.causality == "output"]  # fmt: skip
    out += [f'    <ContinuousStateDerivative valueReference="{w.vr}"/>' for w in vars3
            if w.first.derivative_of]  # fmt: skip
    out += [
        f'    <InitialUnknown valueReference="{w.vr}"/>'
        for w in vars3
        if (w.first.causality == "output" and w.first.initial in {"approx", "calculated"})
        or w.first.causality == "calculatedParameter"
        or (
            (w.first.state or w.first.derivative_of) and w.first.initial in {"approx", "calculated"}
        )
    ]
    out.append("  </ModelStructure>")
    out.append("")
    out.append("</fmiModelDescription>")
    return "\n".join(out) + "\n"


def render_build_description(model: Model) -> str:
    """Render sources/buildDescription.xml (FMI 3.0 source-code FMU): the files that build
    the FMI 3.0 binary, all in sources/."""
    files = "\n".join(
        f'      <SourceFile name="{f}"/>' for f in [*COMMON_SOURCES[3], *model.sources]
    )
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<fmiBuildDescription fmiVersion="3.0">\n'
        f'  <BuildConfiguration modelIdentifier="{model.name}">\n'
        '    <SourceFileSet language="C99">\n'
        f"{files}\n"
        "    </SourceFileSet>\n"
        "  </BuildConfiguration>\n"
        "</fmiBuildDescription>\n"
    )


def render_header3(model: Model) -> str:
    """Render model_vars3.h: the instantiation token and the FMI 3.0 variable table (each
    FMI 3.0 variable: its first scalar in MODEL_VARIABLES and its number of elements)."""
    vars3 = fmi3_variables(model)
    of_vr = [-1] * len(model.variables)
    for j, w in enumerate(vars3):
        of_vr[w.vr] = j
    lines = [
        f"/* Generated by fmus/codegen.py from {model.name}/model.toml. Do not edit. */",
        "#ifndef MODEL_VARS3_H",
        "#define MODEL_VARS3_H",
        "",
        '#include "model_vars.h"',
        "",
        f'#define MODEL_TOKEN "{model.token}"',
        f"#define N_VARIABLES3 {len(vars3)}",
        "#define VR_TIME N_VARIABLES /* the independent variable time */",
        f"#define N_INTERMEDIATE_INPUTS {sum(1 for v in model.variables if v.intermediate_update)}",
        "",
        "/* name, first scalar (its value reference in MODEL_VARIABLES), elements, flags */",
        "static const Var3Info MODEL_VARIABLES3[N_VARIABLES3] = {",
    ]
    for w in vars3:
        flag = "V3_INTERMEDIATE_UPDATE" if w.first.intermediate_update else "0"
        lines.append(f'    {{"{w.name}", {w.vr}, {len(w.elements)}, {flag}}},')
    lines += [
        "};",
        "",
        "/* index in MODEL_VARIABLES3 of the variable whose value reference is vr, -1 for the",
        " * inner elements of an array */",
        "static const int VAR3_OF_VR[N_VARIABLES] = {",
        "    " + ", ".join(str(i) for i in of_vr),
        "};",
        "",
        "#endif /* MODEL_VARS3_H */",
    ]
    return "\n".join(lines) + "\n"


def guid_of(xml: str, header: str) -> str:
    """The GUID of an FMU whose generated files are ``xml`` and ``header``.

    It is a hash of both with the GUID itself replaced by :data:`GUID_PLACEHOLDER`, so any
    change of the generated modelDescription.xml or C variable table (from model.toml, a
    structural size or codegen itself) gives a new GUID.
    """
    xml = re.sub(r'(guid|instantiationToken)="[^"]*"', rf'\1="{GUID_PLACEHOLDER}"', xml, count=1)
    header = re.sub(
        r'#define MODEL_(GUID|TOKEN) "[^"]*"', rf'#define MODEL_\1 "{GUID_PLACEHOLDER}"', header
    )
    digest = hashlib.sha256((xml + "\0" + header).encode()).hexdigest()
    return "{" + str(uuid.UUID(digest[:32])) + "}"


def render_all(model: Model) -> dict[str, str]:
    """Set ``model.guid`` and ``model.token`` from the generated files and render them:
    ``{file name: text}`` (the FMI 3.0 files in ``fmi3/``, and model_vars3.h)."""
    model.guid = GUID_PLACEHOLDER
    model.guid = guid_of(render_xml(model), render_header(model))
    header = render_header(model)
    model.token = GUID_PLACEHOLDER
    model.token = guid_of(render_xml3(model), header + "\0" + render_header3(model))
    return {
        "modelDescription.xml": render_xml(model),
        "model_vars.h": header,
        f"{model.name}.md": render_markdown(model),
        "model_vars3.h": render_header3(model),
        "fmi3/modelDescription.xml": render_xml3(model),
        "fmi3/buildDescription.xml": render_build_description(model),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("definition", type=Path)
    ap.add_argument("outdir", type=Path)
    ap.add_argument("--dim", action="append", default=[], help="NAME=VALUE structural size")
    args = ap.parse_args(argv)
    dims = {}
    for item in args.dim:
        key, _, value = item.partition("=")
        dims[key] = int(value)
    try:
        model = load(args.definition, dims)
    except DefinitionError as exc:
        print(f"codegen: {exc}", file=sys.stderr)
        return 1
    args.outdir.mkdir(parents=True, exist_ok=True)
    for fname, text in render_all(model).items():
        target = args.outdir / fname
        target.parent.mkdir(parents=True, exist_ok=True)
        # write only on change so that CMake does not rebuild needlessly
        if not target.exists() or target.read_text() != text:
            target.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
