"""A user's own DG in the microgrid: an FMU from any tool behind the terminal contract.

A ``[[dg]]`` of a microgrid file (:mod:`orchestrator.microgrid.feeder`) may give ``fmu =
"path.fmu"`` (relative to the file) instead of, or beside, a ``kind``::

    [[dg]]
    name = "IG1"
    bus = "Bus 7"
    s_rated_mva = 3.0
    fmu = "my_inverter.fmu"
    kind = "IG"                   # the FFC design models it as the built-in IG, or:
    # role = "IG"                 # without kind: SG or IG, with its power response
    # response = { num = [1.0], den = [0.03, 1.0], droop = 0.1 }
    variables = { I_re = "Iout_re", I_im = "Iout_im" }   # optional: contract -> FMU names
    parameters = { T_E = 0.05 }   # optional: parameters of that FMU

:func:`read` checks the FMU against the contract (:data:`CONTRACT`) when the file is read,
and the builder and the FFC design take the unit through the few functions below.  The
contract, what each variable means and what the design needs are written in
``docs/feeders.md`` ("A DG of your own").
"""

from __future__ import annotations

import math
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

from orchestrator.cosim.cache import ContentCache, file_digest, source_digest
from orchestrator.cosim.units import describe

__all__ = [
    "CONTRACT",
    "FIELDS",
    "UserDG",
    "UserDGError",
    "read",
    "note",
    "terminal",
    "unit_start",
    "norton",
    "mapped_record",
    "result_columns",
    "response",
]

#: the [[dg]] fields of a user's DG (beside name, bus, s_rated_mva, kind, parameters)
FIELDS = {"fmu", "variables", "role", "response"}
_ROLES = ("SG", "IG")
_INPUTS = ("V_re", "V_im", "dFR")


@dataclass(frozen=True)
class Term:
    """One variable of the terminal contract."""

    causality: tuple[str, ...]
    #: the roles that need it (empty: every DG)
    roles: tuple[str, ...] = ()
    #: False: recorded if the FMU has it
    required: bool = True


_PARAMETER = ("parameter",)
_NORTON = ("calculatedParameter", "parameter")
#: contract name -> what it must be; every one a Real (FMI 3.0 Float64) scalar
CONTRACT: dict[str, Term] = {
    "V_re": Term(("input",)),
    "V_im": Term(("input",)),
    "dFR": Term(("input",)),
    "I_re": Term(("output",)),
    "I_im": Term(("output",)),
    "S_rated": Term(_PARAMETER),
    "S_base": Term(_PARAMETER),
    "P0": Term(_PARAMETER),
    "Q0": Term(_PARAMETER),
    "V0": Term(_PARAMETER),
    "theta0": Term(_PARAMETER),
    "f0": Term(_PARAMETER),
    "G_N": Term(_NORTON),
    "B_N": Term(_NORTON),
    "omega": Term(("output",), ("SG",)),
    "P_m": Term(("output",), ("SG",), required=False),
    "P_e": Term(("output",), ("SG",), required=False),
    "Q_e": Term(("output",), ("SG",), required=False),
    "P_IG": Term(("output",), ("IG",), required=False),
    "Q_IG": Term(("output",), ("IG",), required=False),
    "f_meas": Term(("output",), ("IG",), required=False),
}
#: the contract's parameters the builder sets (from the feeder and the operating point)
BUILDER_SET = ("S_rated", "S_base", "P0", "Q0", "V0", "theta0", "f0")


class UserDGError(ValueError):
    """A user's DG that does not meet the contract: ``ELEMENT: PROBLEM (WHAT TO DO)``."""


def _fail(element: str, problem: str, todo: str) -> UserDGError:
    return UserDGError(f"{element}: {problem} ({todo})")


@dataclass(frozen=True)
class UserDG:
    """A user's DG FMU that meets the contract, as the microgrid's DG carries it."""

    #: the .fmu file (absolute)
    path: str
    #: SHA-256 of the file: the content every cached set-up result of it depends on
    digest: str
    #: ``SG`` or ``IG``: how the Supervisor and the FFC design treat it
    role: str
    #: True when the file gives a kind: the FFC design models the unit as that kind
    kind_model: bool
    #: (contract name, the FMU's element name) of every contract variable the FMU has
    names: tuple[tuple[str, str], ...]
    #: the FMU's parameter names (the builder sets only those it declares)
    declared: tuple[str, ...]
    #: without a kind: the power response from dFR to the DG's output power (num, den in
    #: descending powers of s) and its PFC droop (None: not given)
    response: tuple[tuple[float, ...], tuple[float, ...]] | None = None
    droop: float | None = None
    #: the FMU takes the phasor extrapolation of V_re, V_im within a step
    #: (FMI 2.0 canInterpolateInputs; FMI 3.0 Intermediate Update of both)
    rotating: bool = False

    def name(self, var: str) -> str:
        """The FMU's name of the contract variable ``var`` (``var`` itself if unmapped)."""
        return dict(self.names).get(var, var)

    def has(self, var: str) -> bool:
        """Whether the FMU has the contract variable ``var``."""
        return var in dict(self.names)


def read(d: dict, base_dir: Path, where: str) -> UserDG:
    """Check a ``[[dg]]`` table's user FMU against the contract.

    Parameters
    ----------
    d : dict
        The table (``fmu``, ``kind`` or ``role`` and ``response``, optional ``variables``).
    base_dir : Path
        The microgrid file's folder (``fmu`` is relative to it).
    where : str
        The table as messages name it (``3rd [[dg]] (IG1)``).

    Raises
    ------
    UserDGError
        One line naming the field, the FMU and the variable.
    """
    label = str(d["fmu"])
    path = (Path(base_dir) / label).resolve()
    w = f"{where} fmu"
    if not path.is_file():
        raise _fail(
            w, f"{label} does not exist ({path})", "give the .fmu file's path relative to this file"
        )
    try:
        info = describe(str(path))
    except ValueError as exc:
        why = str(exc).removeprefix(f"{path} is not a valid FMU: ")
        raise _fail(
            w, f"{label} is not an FMU: {why}", "export it as an FMI 2.0 or 3.0 FMU"
        ) from exc
    if info.fmi_version not in (2, 3) or info.md.coSimulation is None:
        raise _fail(
            w,
            f"{label} is not an FMI 2.0 or 3.0 Co-Simulation FMU",
            "export it with a Co-Simulation interface",
        )
    clocks = [v.name for v in info.md.modelVariables if v.type == "Clock"]
    if clocks:
        raise _fail(w, f"{label} has clocks ({clocks[0]})", "export it without clocks")
    role, kind_model = _role(d, where)
    mapping = _mapping(d, info, label, where)
    names = _check_contract(info, mapping, role, label, w)
    resp, droop = (None, None) if kind_model else _response(d, where)
    v_re, v_im = (info.elements[dict(names)[v]] for v in ("V_re", "V_im"))
    if info.fmi_version == 2:
        rotating = info.caps.interpolate_inputs
    else:
        rotating = info.caps.intermediate_update and v_re.intermediate_update
        rotating = rotating and v_im.intermediate_update
    declared = tuple(n for n, e in info.elements.items() if e.causality == "parameter")
    return UserDG(
        str(path), file_digest(path), role, kind_model, names, declared, resp, droop, rotating
    )


def _role(d: dict, where: str) -> tuple[str, bool]:
    if "kind" in d:
        if "role" in d or "response" in d:
            raise _fail(
                where,
                "give kind, or role and response, not both",
                "kind: the FFC design models the FMU as that kind; role and response: as "
                "its own power response",
            )
        return str(d["kind"]), True  # (the feeder checks the kind's name)
    if "role" not in d or "response" not in d:
        raise _fail(
            where,
            "a DG with an fmu and no kind needs role and response",
            'kind = "IG" for the built-in IG\'s model in the FFC design, or role = "IG" and '
            "response = { num = [...], den = [...] }, its power response to dFR",
        )
    role = d["role"]
    if role not in _ROLES:
        raise _fail(f"{where} role", f"{role!r} is not a role", "SG or IG")
    return str(role), False


def _mapping(d: dict, info, label: str, where: str) -> dict[str, str]:
    m = d.get("variables", {})
    if not isinstance(m, dict):
        raise _fail(f"{where} variables", "must be a table", 'variables = { I_re = "<name>" }')
    for key, val in m.items():
        w = f"{where} variables.{key}"
        if key not in CONTRACT:
            raise _fail(w, "is not a variable of the contract", f"known: {', '.join(CONTRACT)}")
        if not isinstance(val, str) or not (val in info.elements or val in info.aliases):
            raise _fail(w, f"{label} has no variable {val!r}", "give the FMU's name of it")
    return {str(k): str(v) for k, v in m.items()}


def _check_contract(info, mapping: dict, role: str, label: str, w: str):
    names = []
    for var, term in CONTRACT.items():
        if term.roles and role not in term.roles:
            continue
        own = mapping.get(var, var)
        el = info.elements.get(own) or info.aliases.get(own)
        also = f" (the contract's {var})" if own != var else ""
        if el is None:
            if not term.required:
                continue
            raise _fail(
                w,
                f"{label} has no variable {own}{also}",
                f"a DG FMU needs {var}, a Real {' or '.join(term.causality)}: name it so, or "
                f'map it with variables.{var} = "<its name>"; see docs/feeders.md',
            )
        if el.kind != "Real":
            raise _fail(
                w,
                f"{label}: {own}{also} is {el.type}",
                f"the contract's {var} is a Real, an FMI 3.0 Float64",
            )
        if el.size != 1:
            raise _fail(w, f"{label}: {own}{also} is an array", f"the contract's {var} is a scalar")
        if el.causality not in term.causality:
            raise _fail(
                w,
                f"{label}: {own}{also} has causality {el.causality}",
                f"the contract's {var} is {' or '.join(term.causality)}",
            )
        names.append((var, el.name))
    got = dict(names)
    inputs = {got[v] for v in _INPUTS}
    for var in ("I_re", "I_im"):
        deps = info.depends_on(got[var])
        if deps is None or deps & inputs:
            which = "every input (no dependencies given)" if deps is None else sorted(deps)[0]
            raise _fail(
                w,
                f"{label}: {got[var]} depends directly on {which}",
                "the Norton current comes from the states only, V drives the admittance G_N, "
                'B_N: declare dependencies="" for it in the ModelStructure',
            )
    return tuple(names)


def _numbers(value, w: str, what: str) -> tuple[float, ...]:
    ok = isinstance(value, list) and len(value) > 0
    ok = ok and all(isinstance(c, int | float) and not isinstance(c, bool) for c in value)
    if not ok or not all(math.isfinite(c) for c in value):
        raise _fail(w, f"{value!r} is not a list of numbers", what)
    return tuple(float(c) for c in value)


def _response(d: dict, where: str):
    r = d["response"]
    w = f"{where} response"
    if not isinstance(r, dict):
        raise _fail(w, "must be a table", "response = { num = [1.0], den = [0.03, 1.0] }")
    extra = sorted(set(r) - {"num", "den", "droop"})
    if extra:
        raise _fail(w, f"unknown field {extra[0]!r}", "known: den, droop, num")
    for key in ("num", "den"):
        if key not in r:
            raise _fail(w, f"{key} is missing", "num and den: coefficients in descending powers")
    num = _numbers(r["num"], f"{w}.num", "coefficients in descending powers of s")
    den = _numbers(r["den"], f"{w}.den", "coefficients in descending powers of s")
    while len(num) > 1 and num[0] == 0.0:
        num = num[1:]
    if den[0] == 0.0 or len(num) > len(den):
        raise _fail(
            w,
            f"num {list(num)} / den {list(den)} is not a proper transfer function",
            "a leading den coefficient that is not 0, and no more num than den coefficients",
        )
    droop = r.get("droop")
    if droop is not None:
        ok = isinstance(droop, int | float) and not isinstance(droop, bool)
        if not ok or not math.isfinite(droop) or not droop > 0:
            raise _fail(f"{w}.droop", f"{droop!r} is not a positive number", "its PFC droop")
        droop = float(droop)
    return (num, den), droop


def note(name: str, unit: UserDG) -> str:
    """What the microgrid's notes say of a user's DG."""
    design = (
        f"the FFC design models it as the built-in {unit.role}"
        if unit.kind_model
        else "the FFC design takes its response"
    )
    held = "" if unit.rotating else "; no input extrapolation: its inputs are held over a step"
    return f"{name} runs its own FMU {Path(unit.path).name} as an {unit.role} ({design}{held})"


# ---------------------------------------------------------------- the builder's side


def terminal(dg, var: str) -> str:
    """The name of contract variable ``var`` on DG ``dg``'s unit (a network ``DG``)."""
    return dg.fmu.name(var) if dg.fmu is not None else var


def unit_start(dg, start: dict) -> dict:
    """The start values of a user's DG unit from the builder's (contract names): those the
    FMU declares (the contract's parameters and inputs; with a kind, the kind's parameters
    it has) and the file's ``parameters``, by the FMU's names."""
    u = dg.fmu
    known = set(u.declared) | {u.name(v) for v in _INPUTS}
    out = {u.name(k): v for k, v in start.items() if u.name(k) in known}
    return out | dict(dg.parameters)


def norton(unit: UserDG, start: dict) -> tuple[float, float]:
    """G_N, B_N (system pu) of a user's DG: read from its FMU after initialization with its
    start values (:func:`unit_start`); cached by the file's content, those values and the
    code of this module."""
    parts = ("user-dg norton", source_digest(sys.modules[__name__]), unit, sorted(start.items()))
    g, b = _NORTON_CACHE.get_or_compute(parts, lambda: _read_norton(unit, start))
    return g, b


def _read_norton(unit: UserDG, start: dict) -> list[float]:
    from fmpy import extract, instantiate_fmu, read_model_description

    md = read_model_description(unit.path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzip = extract(unit.path)
    fmu = instantiate_fmu(unzip, md, fmi_type="CoSimulation")
    real = [v for k, v in start.items() if not isinstance(v, bool)]
    refs = [vr[k] for k, v in start.items() if not isinstance(v, bool)]
    out_refs = [vr[unit.name("G_N")], vr[unit.name("B_N")]]
    try:
        if md.fmiVersion.startswith("2"):
            fmu.setupExperiment(startTime=0.0)
            fmu.setReal(refs, real)
            fmu.enterInitializationMode()
            fmu.exitInitializationMode()
            g, b = fmu.getReal(out_refs)
        else:
            fmu.enterInitializationMode(startTime=0.0)
            fmu.setFloat64(refs, real)
            fmu.exitInitializationMode()
            g, b = fmu.getFloat64(out_refs)
    finally:
        fmu.terminate()
        fmu.freeInstance()
        shutil.rmtree(unzip, ignore_errors=True)
    if not (math.isfinite(g) and math.isfinite(b)):
        raise ValueError(f"{unit.path}: G_N, B_N = {g}, {b} are not finite")
    return [float(g), float(b)]


def _norton_from_plain(d) -> tuple[float, float]:
    if not (isinstance(d, list) and len(d) == 2 and all(isinstance(x, float) for x in d)):
        raise ValueError(f"a Norton admittance must be two floats, got {d!r}")
    return d[0], d[1]


_NORTON_CACHE = ContentCache("user-dg-norton", encode=list, decode=_norton_from_plain)


def mapped_record(record: list, units: dict, keep_missing: bool) -> list:
    """``record`` ((component, contract name) pairs) by the FMUs' names for the user DGs in
    ``units`` (component -> UserDG); a variable such a unit lacks is left out unless
    ``keep_missing`` (a record the scenario asks for: the master names it)."""
    out = []
    for comp, var in record:
        u = units.get(comp)
        if u is not None and u.has(var):
            out.append((comp, u.name(var)))
        elif u is None or keep_missing:
            out.append((comp, var))
    return out


def result_columns(units: dict) -> dict[str, str]:
    """Result column renames: ``comp.<FMU name>`` -> ``comp.<contract name>``."""
    return {
        f"{comp}.{own}": f"{comp}.{var}"
        for comp, u in units.items()
        for var, own in u.names
        if own != var
    }


def response(dg, s, error: float = 0.0):
    """The power response of a DG given by coefficients, as the FFC designer believes it:
    num(s') / den(s') with s' = s (1 + e), the model error ``e`` stretching its time axis as
    it stretches T_1g and T_Ei of the built-in kinds; None for any other DG.  ``s`` is the
    Laplace variable (a python-control ``tf("s")``)."""
    if dg.fmu is None or dg.fmu.response is None:
        return None
    num, den = dg.fmu.response
    x = s * (1.0 + error)

    def poly(c):
        out = c[0]
        for a in c[1:]:
            out = out * x + a
        return out

    return poly(num) / poly(den)
