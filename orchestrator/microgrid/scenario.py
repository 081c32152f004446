"""Scenarios: small TOML files that say what one co-simulation run does.

A scenario names the start topology, the switch operations with their times, which
operations carry FFCs, the case of Table IV, the communication link of the NR-initiating
signals and FFC coefficients, the disturbance inputs, the stop time, the step and what to
record.  Every field is checked; an unknown field or a bad value raises
:class:`ScenarioError` naming it.  See ``scenarios/README.md`` for the format.

Examples
--------
>>> s = Scenario.from_dict({"name": "x", "case": 2, "stop_time": 1.0})
>>> s.case, s.step, s.ordering
(2, 0.0025, 'feedthrough')
>>> Scenario.from_dict({"nmae": "x"})  # doctest: +ELLIPSIS, +IGNORE_EXCEPTION_DETAIL
Traceback (most recent call last):
...
ScenarioError: scenario: unknown field 'nmae' (known: ...)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from orchestrator.cosim.files import read_toml

__all__ = [
    "SCENARIO_DIR",
    "shipped",
    "Scenario",
    "Operation",
    "Link",
    "Disturbance",
    "FfcDesign",
    "ScenarioError",
    "load",
]

#: the default communication step (the convergence study in docs/convergence.md): the
#: largest whose COI-frequency error is below 1 mHz with the second-order coupling (the
#: step after each event in two halves) that divides the Supervisor's sample period
#: (0.5 s) and the 5 ms recording interval
DEFAULT_STEP = 2.5e-3
#: the default decimation: a record every 5 ms at the default step
DEFAULT_DECIMATION = 2
#: the scenario's ``extrapolation`` values (orchestrator.microgrid.builder.coupling)
EXTRAPOLATIONS = ("derotated", "phasor", "none")

#: the scenarios shipped with the package (installed from ``scenarios/`` of the source
#: tree; in a source checkout, that folder itself)
SCENARIO_DIR = next(
    (
        p
        for p in (Path(__file__).parents[1] / "scenarios", Path(__file__).parents[2] / "scenarios")
        if p.is_dir()
    ),
    Path(__file__).parents[1] / "scenarios",
)


def shipped(name: str) -> Scenario:
    """A scenario shipped with the package by name (``single_event``, ``restoration``, ...)."""
    return load(SCENARIO_DIR / f"{name}.toml")


class ScenarioError(ValueError):
    """A scenario field with a bad name or value; the message names it."""


def _check_keys(where: str, data: dict, cls) -> None:
    known = [f.name for f in fields(cls)]
    for key in data:
        if key not in known:
            raise ScenarioError(f"{where}: unknown field {key!r} (known: {', '.join(known)})")


def _number(where: str, value, minimum=None, maximum=None, integer=False):
    ok_type = isinstance(value, int) if integer else isinstance(value, (int, float))
    if isinstance(value, bool) or not ok_type or not math.isfinite(value):
        kind = "an integer" if integer else "a finite number"
        raise ScenarioError(f"{where} = {value!r} must be {kind}")
    if minimum is not None and value < minimum:
        raise ScenarioError(f"{where} = {value!r} must be >= {minimum}")
    if maximum is not None and value > maximum:
        raise ScenarioError(f"{where} = {value!r} must be <= {maximum}")
    return value


@dataclass(frozen=True)
class Operation:
    """One switch operation: at ``time`` the switch opens or closes."""

    time: float
    switch: str
    action: str
    ffc: bool = True  # the operation carries FFC coefficients (used in case 1)

    @classmethod
    def from_dict(cls, where: str, d: dict) -> Operation:
        _check_keys(where, d, cls)
        for key in ("time", "switch", "action"):
            if key not in d:
                raise ScenarioError(f"{where}: missing field {key!r}")
        if d["action"] not in ("open", "close"):
            raise ScenarioError(f"{where}.action = {d['action']!r} must be 'open' or 'close'")
        if not isinstance(d.get("ffc", True), bool):
            raise ScenarioError(f"{where}.ffc = {d['ffc']!r} must be true or false")
        return cls(
            time=float(_number(f"{where}.time", d["time"], minimum=0.0)),
            switch=str(d["switch"]),
            action=d["action"],
            ffc=d.get("ffc", True),
        )


@dataclass(frozen=True)
class Link:
    """The link that carries NR-initiating signals and FFC coefficients to the Supervisor."""

    delay: float = 0.0  # dT_d in seconds
    jitter: float = 0.0  # mean extra delay (exponential), seconds
    loss: float = 0.0  # packet-loss probability
    seed: int = 1

    @classmethod
    def from_dict(cls, where: str, d: dict) -> Link:
        _check_keys(where, d, cls)
        return cls(
            delay=float(_number(f"{where}.delay", d.get("delay", 0.0), minimum=0.0)),
            jitter=float(_number(f"{where}.jitter", d.get("jitter", 0.0), minimum=0.0)),
            loss=float(_number(f"{where}.loss", d.get("loss", 0.0), 0.0, 1.0)),
            seed=int(_number(f"{where}.seed", d.get("seed", 1), integer=True)),
        )


@dataclass(frozen=True)
class Disturbance:
    """Continuous load variation (RegD) and PV generation.

    ``load_scale(t) = 1 + regd_scale * regd(t + regd_offset_s)``; each PV site injects
    ``pv_scale * pv(t + pv_offset_s) / max(pv)`` (pu on S_base).  ``time_compression``
    plays the data faster (the 2 s RegD and 1 min PV data over a 110 s scenario).
    """

    regd_scale: float = 0.0
    regd_offset_s: float = 0.0
    pv_scale: float = 0.0
    pv_offset_s: float = 0.0
    time_compression: float = 1.0

    @classmethod
    def from_dict(cls, where: str, d: dict) -> Disturbance:
        _check_keys(where, d, cls)
        return cls(
            regd_scale=float(_number(f"{where}.regd_scale", d.get("regd_scale", 0.0), 0.0, 1.0)),
            regd_offset_s=float(
                _number(f"{where}.regd_offset_s", d.get("regd_offset_s", 0.0), minimum=0.0)
            ),
            pv_scale=float(_number(f"{where}.pv_scale", d.get("pv_scale", 0.0), 0.0, 1.0)),
            pv_offset_s=float(
                _number(f"{where}.pv_offset_s", d.get("pv_offset_s", 0.0), minimum=0.0)
            ),
            time_compression=float(
                _number(f"{where}.time_compression", d.get("time_compression", 1.0), 1e-3, 1e4)
            ),
        )

    @property
    def active(self) -> bool:
        return self.regd_scale > 0 or self.pv_scale > 0


@dataclass(frozen=True)
class FfcDesign:
    """How the FFCs are designed (paper Sec. II-C and the robustness study)."""

    load_model: str = "network"  # network | static | nominal
    error: float = 0.0  # e: the FFC sees T_1g (1 + e) and T_Ei (1 + e)
    order: int = 4  # order of the reduced p(s)

    @classmethod
    def from_dict(cls, where: str, d: dict) -> FfcDesign:
        _check_keys(where, d, cls)
        lm = d.get("load_model", "network")
        if lm not in ("network", "static", "nominal"):
            raise ScenarioError(f"{where}.load_model = {lm!r} must be network, static or nominal")
        return cls(
            load_model=lm,
            error=float(_number(f"{where}.error", d.get("error", 0.0), -0.95, 5.0)),
            order=int(_number(f"{where}.order", d.get("order", 4), 0, 6, integer=True)),
        )


@dataclass(frozen=True)
class Scenario:
    """One co-simulation run."""

    name: str = "scenario"
    description: str = ""
    case: int = 2
    stop_time: float = 25.0
    step: float = DEFAULT_STEP
    ordering: str = "feedthrough"
    start_topology: tuple[str, ...] = ()  # operations of scenario.csv applied after the faults
    operations: tuple[Operation, ...] = ()
    communication: Link = field(default_factory=Link)
    disturbance: Disturbance = field(default_factory=Disturbance)
    ffc: FfcDesign = field(default_factory=FfcDesign)
    decimation: int = DEFAULT_DECIMATION
    record: tuple[str, ...] = ()  # "component.variable"; empty: the default set
    #: the master's input extrapolation (orchestrator.microgrid.builder.coupling):
    #: "derotated" (second order), "phasor" (the DG voltages turn with the COI frequency,
    #: first order) or "none"
    extrapolation: str = "derotated"
    engine: str = "compiled"  # "compiled" (the C core) or "python" (the reference loop)
    fmi_version: int = 2  # the unit FMUs: the FMI 2.0 builds (the default) or the FMI 3.0 ones
    #: a microgrid file (orchestrator.microgrid.feeder), absolute once loaded from a file
    #: (relative paths are to the scenario file); empty: the IEEE 37-node test microgrid
    microgrid: str = ""
    #: ``mgcosim run`` also writes results.csv (as ``--csv``); what is computed is the same
    csv: bool = False

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Scenario:
        """Build and check a scenario from a parsed TOML table."""
        data = dict(data)
        # TOML writes the list as [[operation]] tables
        raw_ops = data.pop("operation", None)
        if raw_ops is None:
            raw_ops = data.pop("operations", [])
        _check_keys("scenario", data, cls)
        case = _number("case", data.get("case", 2), 1, 4, integer=True)
        stop = float(_number("stop_time", data.get("stop_time", 25.0), minimum=1e-6))
        step = float(_number("step", data.get("step", DEFAULT_STEP), minimum=1e-6))
        if step > stop:
            raise ScenarioError(f"step = {step} must not exceed stop_time = {stop}")
        ordering = data.get("ordering", "feedthrough")
        if ordering not in ("feedthrough", "jacobi"):
            raise ScenarioError(f"ordering = {ordering!r} must be 'feedthrough' or 'jacobi'")
        start = data.get("start_topology", [])
        if isinstance(start, str):
            start = [start]
        if not all(isinstance(x, str) for x in start):
            raise ScenarioError(f"start_topology = {start!r} must be a list of switch names")
        ops = []
        for k, d in enumerate(raw_ops or []):
            if not isinstance(d, dict):
                raise ScenarioError(f"operation[{k}] must be a table")
            op = Operation.from_dict(f"operation[{k}]", d)
            if op.time > stop:
                raise ScenarioError(f"operation[{k}].time = {op.time} is after stop_time = {stop}")
            ops.append(op)
        for k, op in enumerate(ops):
            # operations sit on the communication grid (the master would cut a step to hit
            # them, but then a delay of n steps would no longer be n h after them)
            n = op.time / step
            if abs(n - round(n)) > 1e-9 * max(1.0, n):
                raise ScenarioError(
                    f"operation[{k}].time = {op.time} is not a multiple of step = {step}"
                )
        times = [o.time for o in ops]
        if times != sorted(times):
            raise ScenarioError(f"operation times {times} must be in increasing order")
        extrapolation = data.get("extrapolation", "derotated")
        if extrapolation not in EXTRAPOLATIONS:
            raise ScenarioError(
                f"extrapolation = {extrapolation!r} must be one of {', '.join(EXTRAPOLATIONS)}"
            )
        engine = data.get("engine", "compiled")
        if engine not in ("compiled", "python"):
            raise ScenarioError(f"engine = {engine!r} must be 'compiled' or 'python'")
        fmi_version = _number("fmi_version", data.get("fmi_version", 2), 2, 3, integer=True)
        microgrid = data.get("microgrid", "")
        if not isinstance(microgrid, str):
            raise ScenarioError(f"microgrid = {microgrid!r} must be the path of a microgrid file")
        csv = data.get("csv", False)
        if not isinstance(csv, bool):
            raise ScenarioError(f"csv = {csv!r} must be true or false")
        record = data.get("record", [])
        if not all(isinstance(x, str) and "." in x for x in record):
            raise ScenarioError(f"record = {record!r} must list 'component.variable' names")
        return cls(
            name=str(data.get("name", "scenario")),
            description=str(data.get("description", "")),
            case=int(case),
            stop_time=stop,
            step=step,
            ordering=ordering,
            start_topology=tuple(start),
            operations=tuple(ops),
            communication=Link.from_dict("communication", data.get("communication", {})),
            disturbance=Disturbance.from_dict("disturbance", data.get("disturbance", {})),
            ffc=FfcDesign.from_dict("ffc", data.get("ffc", {})),
            decimation=int(
                _number("decimation", data.get("decimation", DEFAULT_DECIMATION), 1, integer=True)
            ),
            record=tuple(record),
            extrapolation=extrapolation,
            engine=engine,
            fmi_version=int(fmi_version),
            microgrid=microgrid,
            csv=csv,
        )

    def with_changes(self, **changes) -> Scenario:
        """A copy with some fields changed (``communication__delay=0.1`` reaches inside)."""
        nested: dict[str, dict] = {}
        flat = {}
        for key, value in changes.items():
            if "__" in key:
                outer, inner = key.split("__", 1)
                nested.setdefault(outer, {})[inner] = value
            else:
                flat[key] = value
        for outer, inner in nested.items():
            if outer not in ("communication", "disturbance", "ffc"):
                raise ScenarioError(f"unknown scenario section {outer!r}")
            sub = getattr(self, outer)
            for k in inner:
                if k not in {f.name for f in fields(sub)}:
                    raise ScenarioError(f"{outer}: unknown field {k!r}")
            flat[outer] = replace(sub, **inner)
        for key in flat:
            if key not in {f.name for f in fields(self)}:
                raise ScenarioError(f"scenario: unknown field {key!r}")
        return replace(self, **flat)


def load(path: str | Path) -> Scenario:
    """Read a scenario TOML file."""
    data = read_toml(path, ScenarioError, "scenario file")
    path = Path(path)
    if isinstance(data.get("microgrid"), str) and data["microgrid"]:
        data["microgrid"] = str((path.parent / data["microgrid"]).resolve())
    try:
        return Scenario.from_dict(data)
    except ScenarioError as exc:
        raise ScenarioError(f"{path}: {exc}") from exc
