"""The spec of a sweep: its base scenario, its grid or list of runs, and the sweep file.

Each run gets its checked scenario and its id; the file format is in
:mod:`orchestrator.studies.sweep`.

Examples
--------
>>> from orchestrator.microgrid.scenario import Scenario
>>> [r.name for r in SweepSpec(Scenario(stop_time=2.0), grid={"e": [0.0, 0.5]}).expand()]
['e=0', 'e=0.5']
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from orchestrator.cosim.files import read_toml
from orchestrator.microgrid.scenario import Scenario, ScenarioError
from orchestrator.microgrid.scenario import load as load_scenario

__all__ = [
    "RESULTS",
    "DEFAULT_RESULTS",
    "SHORTHANDS",
    "TIMEOUT_BASE",
    "TIMEOUT_PER_SIM_SECOND",
    "SweepError",
    "Run",
    "SweepSpec",
    "load_spec",
    "default_run_timeout",
]

#: shorthand field names -> Scenario fields
SHORTHANDS = {
    "e": "ffc__error",
    "dT_d": "communication__delay",
    "seed": "communication__seed",
}


#: what a run of a sweep keeps of its recorded rows (the sweep file's ``results``):
#: ``"metrics"`` nothing but its metrics.json, ``"decimated"`` results_decimated.parquet
#: (the min/max envelope of every column, for figures), ``"full"`` results.parquet
RESULTS = ("metrics", "decimated", "full")
#: the default: a sweep's footprint does not grow with its runs' length
DEFAULT_RESULTS = "metrics"


def _check_results(value: Any, where: str = "results") -> str:
    if value not in RESULTS:
        raise SweepError(f"{where} = {value!r} must be one of {', '.join(map(repr, RESULTS))}")
    return value


#: the default per-run timeout: this many wall seconds (set-up) ...
TIMEOUT_BASE = 60.0
#: ... plus this many wall seconds per simulated second of the run
TIMEOUT_PER_SIM_SECOND = 20.0


_NESTED = ("communication", "disturbance", "ffc")


class SweepError(ValueError):
    """A sweep that cannot run: a bad spec, an unreachable scheduler, a foreign output folder."""


def default_run_timeout(scn: Scenario) -> float:
    """The wall-time limit of a run when none is given: 60 s + 20 x its ``stop_time``.

    Examples
    --------
    >>> default_run_timeout(Scenario(stop_time=20.0))
    460.0
    """
    return TIMEOUT_BASE + TIMEOUT_PER_SIM_SECOND * float(scn.stop_time)


def _check_timeout(value: Any, where: str = "run_timeout") -> float | None:
    """``value`` as a timeout in seconds (None: the default); SweepError if it is not one."""
    if value is None:
        return None
    ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    if not ok or not value > 0:  # refuses NaN too
        raise SweepError(
            f"{where} = {value!r} must be a positive number of seconds (inf: no limit)"
        )
    return float(value)


# ----------------------------------------------------------------------------- the spec
@dataclass(frozen=True)
class Run:
    """One run of a sweep.

    Attributes
    ----------
    id : str
        Short hash of the run's field values (the name of its folder under ``OUT/runs``).
    name : str
        Readable: ``"e=0.2,dT_d=0.1"`` (fields as the spec spells them).
    fields : dict
        Field (as the spec spells it) -> value (as the scenario reads it; JSON-able).
    changes : dict
        Canonical field (``ffc__error``) -> value; what the id hashes.
    scenario : Scenario
        The checked scenario of the run.
    fingerprint : str
        Hash of the whole scenario (base and fixed changes included; not its name and
        description).
    """

    id: str
    name: str
    fields: dict
    changes: dict
    scenario: Scenario
    fingerprint: str


def _plain(value: Any) -> Any:
    """A value as TOML/JSON would hold it: dataclasses -> dicts, tuples -> lists."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {k: _plain(v) for k, v in dataclasses.asdict(value).items()}
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if hasattr(value, "item") and callable(value.item):  # numpy scalars
        return value.item()
    return value


def _canonical(name: str) -> str:
    """The Scenario field a sweep field names; raises ScenarioError for an unknown one."""
    if not isinstance(name, str):
        raise ScenarioError(f"sweep field {name!r} must be a string")
    canon = SHORTHANDS.get(name, name)
    top = {f.name: f for f in dataclasses.fields(Scenario)}
    known = ", ".join(list(top) + [f"{s}__*" for s in _NESTED] + list(SHORTHANDS))
    if "__" in canon:
        outer, inner = canon.split("__", 1)
        if outer not in _NESTED:
            raise ScenarioError(
                f"sweep field {name!r}: {outer!r} is not a scenario section "
                f"(sections: {', '.join(_NESTED)})"
            )
        sub = [f.name for f in dataclasses.fields(type(getattr(Scenario(), outer)))]
        if inner not in sub:
            raise ScenarioError(
                f"sweep field {name!r}: unknown field {inner!r} of [{outer}] "
                f"(known: {', '.join(sub)})"
            )
    elif canon == "operation":
        canon = "operations"
    elif canon not in top:
        raise ScenarioError(f"sweep field {name!r}: unknown scenario field (known: {known})")
    return canon


def _apply(base: dict, changes: Mapping[str, Any]) -> dict:
    """``base`` (a plain scenario dict) with canonical ``changes`` applied."""
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in base.items()}
    for key, value in changes.items():
        if "__" in key:
            outer, inner = key.split("__", 1)
            data[outer][inner] = _plain(value)
        else:
            data[key] = _plain(value)
    return data


def _read_back(scn: Scenario, key: str) -> Any:
    """The value of canonical field ``key`` in ``scn``, as plain data."""
    if "__" in key:
        outer, inner = key.split("__", 1)
        return _plain(getattr(getattr(scn, outer), inner))
    return _plain(getattr(scn, key))


def _hash(obj: Any, n: int = 10) -> str:
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha1(text.encode()).hexdigest()[:n]


def _fingerprint(scn: Scenario) -> str:
    """Hash of what a scenario computes (its name, description and csv left out)."""
    plain = _plain(scn)
    for key in ("name", "description", "csv"):
        plain.pop(key, None)
    return _hash(plain, 16)


def _label(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, list) and all(isinstance(v, str) for v in value):
        return "+".join(value) if value else "[]"
    if isinstance(value, (list, dict)):
        return _hash(value, 6)
    return str(value)


@dataclass
class SweepSpec:
    """What a sweep runs: a base scenario and a grid or a list of runs.

    Parameters
    ----------
    base : Scenario or path
        The base scenario (a TOML scenario file is loaded).
    grid : dict, optional
        ``{field: [values, ...]}``: one run per combination (first field outermost).
    runs : list of dict, optional
        ``[{field: value, ...}, ...]``: one run each.  Exactly one of ``grid`` and ``runs``.
    fixed : dict, optional
        Changes applied to every run (``{"stop_time": 6.5}``); not part of the run ids.
    run_timeout : float, optional
        Wall seconds a run may take before its process is ended (default
        :func:`default_run_timeout` of each run); not part of the run ids.
    results : {"metrics", "decimated", "full"}
        What each run keeps of its recorded rows (:data:`RESULTS`; default
        :data:`DEFAULT_RESULTS`); not part of the run ids.
    source : Path, optional
        The sweep file it was read from (for messages).

    Examples
    --------
    >>> from orchestrator.microgrid.scenario import Scenario
    >>> spec = SweepSpec(Scenario(), runs=[{"case": 1, "seed": 3}, {"case": 2}])
    >>> [(r.name, r.scenario.case, r.scenario.communication.seed) for r in spec.expand()]
    [('case=1,seed=3', 1, 3), ('case=2', 2, 1)]
    >>> SweepSpec(Scenario(), grid={"e": []}).expand()  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    orchestrator.studies.sweep.spec.SweepError: sweep: grid field 'e' has no values: ...
    """

    base: Scenario | str | Path
    grid: dict[str, Sequence[Any]] | None = None
    runs: list[dict[str, Any]] | None = None
    fixed: dict[str, Any] = field(default_factory=dict)
    run_timeout: float | None = None
    results: str = DEFAULT_RESULTS
    source: Path | None = None

    def _where(self) -> str:
        return f"sweep {self.source}" if self.source else "sweep"

    def base_scenario(self) -> Scenario:
        """The base scenario with the fixed changes, checked."""
        base = self.base
        if isinstance(base, (str, Path)):
            base = load_scenario(base)
        if not isinstance(base, Scenario):
            raise SweepError(f"{self._where()}: base must be a Scenario or a scenario file path")
        if not isinstance(self.fixed, Mapping):
            raise SweepError(f"{self._where()}: 'set' must be a table of field = value")
        fixed = {_canonical(k): v for k, v in self.fixed.items()}
        try:
            return Scenario.from_dict(_apply(_plain(base), fixed))
        except ScenarioError as exc:
            raise ScenarioError(
                f"{self._where()}: fixed changes {dict(self.fixed)}: {exc}"
            ) from exc

    def _combinations(self) -> list[dict[str, Any]]:
        where = self._where()
        if self.grid is not None and self.runs is not None:
            raise SweepError(f"{where}: give either a grid or a list of runs, not both")
        if self.grid is None and self.runs is None:
            raise SweepError(f"{where}: no grid and no runs: nothing to run")
        if self.grid is not None:
            if not isinstance(self.grid, Mapping):
                raise SweepError(f"{where}: grid must be a table of field = [values]")
            if not self.grid:
                raise SweepError(f"{where}: the grid has no fields: the grid is empty")
            names = list(self.grid)
            values = []
            for name in names:
                v = self.grid[name]
                if isinstance(v, (str, bytes, Mapping)) or not isinstance(v, Iterable):
                    raise SweepError(
                        f"{where}: grid field {name!r} = {v!r} must be a list of values"
                    )
                v = list(v)
                if not v:
                    raise SweepError(
                        f"{where}: grid field {name!r} has no values: the grid is empty"
                    )
                values.append(v)
            return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*values)]
        if isinstance(self.runs, (str, bytes, Mapping)) or not isinstance(self.runs, Iterable):
            raise SweepError(f"{where}: runs must be a list of tables")
        runs = list(self.runs)
        if not runs:
            raise SweepError(f"{where}: the list of runs is empty")
        for k, r in enumerate(runs):
            if not isinstance(r, Mapping):
                raise SweepError(f"{where}: run[{k}] = {r!r} must be a table of field = value")
        return [dict(r) for r in runs]

    def expand(self) -> list[Run]:
        """Every run, checked (nothing runs).

        Returns
        -------
        list of Run

        Raises
        ------
        ScenarioError
            An unknown field, or a value the scenario refuses (the message names the run).
        SweepError
            An empty grid or list, both or neither of grid and runs, two runs that are the
            same.
        """
        _check_timeout(self.run_timeout, f"{self._where()}: run_timeout")
        _check_results(self.results, f"{self._where()}: results")
        combos = self._combinations()
        base = self.base_scenario()
        base_plain = _plain(base)
        canon_of: dict[str, str] = {}
        for combo in combos:
            seen: dict[str, str] = {}
            for name in combo:
                canon = canon_of.setdefault(name, _canonical(name))
                if canon in seen:
                    raise SweepError(
                        f"{self._where()}: fields {seen[canon]!r} and {name!r} both set {canon}"
                    )
                seen[canon] = name
        out: list[Run] = []
        by_id: dict[str, str] = {}
        for k, combo in enumerate(combos):
            raw_name = ",".join(f"{n}={_label(_plain(v))}" for n, v in combo.items()) or "base"
            changes = {canon_of[n]: v for n, v in combo.items()}
            try:
                scn = Scenario.from_dict(_apply(base_plain, changes))
            except ScenarioError as exc:
                what = "grid point" if self.grid is not None else f"run[{k}]"
                raise ScenarioError(f"{self._where()}: {what} {raw_name}: {exc}") from exc
            read = {c: _read_back(scn, c) for c in changes}
            fields_ = {n: read[canon_of[n]] for n in combo}
            name = ",".join(f"{n}={_label(v)}" for n, v in fields_.items()) or "base"
            run_id = _hash(read)
            if run_id in by_id:
                raise SweepError(
                    f"{self._where()}: runs {by_id[run_id]!r} and {name!r} are the same run "
                    f"(id {run_id}); each run is done once"
                )
            by_id[run_id] = name
            out.append(Run(run_id, name, fields_, read, scn, _fingerprint(scn)))
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], base_dir: str | Path = ".") -> SweepSpec:
        """A spec from a parsed sweep file (see the module docstring for the format).

        Parameters
        ----------
        data : dict
            Keys ``scenario`` (path, relative to ``base_dir``, or a scenario table), ``set``,
            ``run_timeout``, ``results``, and ``grid`` or ``run``/``runs``.
        base_dir : path
            Folder the scenario path is relative to.
        """
        known = ("scenario", "set", "grid", "run", "runs", "run_timeout", "results")
        for key in data:
            if key not in known:
                raise SweepError(f"sweep: unknown key {key!r} (known: {', '.join(known)})")
        if "scenario" not in data:
            raise SweepError("sweep: missing 'scenario' (the base scenario file or table)")
        scn = data["scenario"]
        if isinstance(scn, str):
            path = Path(scn)
            if not path.is_absolute():
                path = Path(base_dir) / path
            base: Scenario = load_scenario(path)
        elif isinstance(scn, Mapping):
            base = Scenario.from_dict(scn)
        else:
            raise SweepError(f"sweep: scenario = {scn!r} must be a file path or a table")
        if "run" in data and "runs" in data:
            raise SweepError("sweep: give [[run]] tables or runs = [...], not both")
        runs = data.get("run", data.get("runs"))
        timeout = _check_timeout(data.get("run_timeout"), "sweep: run_timeout")
        keep = _check_results(data.get("results", DEFAULT_RESULTS), "sweep: results")
        return cls(
            base,
            grid=data.get("grid"),
            runs=runs,
            fixed=dict(data.get("set", {})),
            run_timeout=timeout,
            results=keep,
        )


def load_spec(path: str | Path) -> SweepSpec:
    """Read a sweep file (TOML; format in the module docstring).

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    SweepSpec
    """
    data = read_toml(path, SweepError, "sweep file")
    path = Path(path)
    try:
        spec = SweepSpec.from_dict(data, base_dir=path.parent)
    except SweepError as exc:
        raise SweepError(f"{path}: {exc}") from exc
    spec.source = path
    return spec


def _as_spec(spec: SweepSpec | str | Path | Mapping) -> SweepSpec:
    if isinstance(spec, SweepSpec):
        return spec
    if isinstance(spec, (str, Path)):
        return load_spec(spec)
    if isinstance(spec, Mapping):
        return SweepSpec.from_dict(spec)
    raise SweepError(f"a sweep spec must be a SweepSpec, a sweep file or a dict, not {spec!r}")
