"""The summary of a sweep: one row per run and the line a sweep ends with.

The rows are written to ``summary.csv`` and ``summary.parquet`` as the runs finish, each
with the hash of its run's scenario; ``summary.json`` beside them names the version of the
code (:func:`orchestrator.studies.provenance.version_info`) and the scenario hash of every
run by its id."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from orchestrator.cosim.files import json_ready
from orchestrator.studies.sweep.records import METRIC_NAMES
from orchestrator.studies.sweep.spec import Run

__all__ = ["read_summary", "summary_line", "footprint"]


def _summary_frame(runs: list[Run], records: dict[str, dict]):
    import pandas as pd

    field_names: list[str] = []
    for r in runs:
        for n in r.fields:
            if n not in field_names:
                field_names.append(n)
    # a field named like a summary column (the scenario's "name") gets a prefix
    taken = {
        "id",
        "name",
        "status",
        "steps",
        "attempt",
        "error",
        "wall_time",
        "cpu_time",
        "sim_wall_time",
        "scenario_sha256",
    }
    column = {n: (f"field.{n}" if n in taken or n in METRIC_NAMES else n) for n in field_names}
    rows = []
    for r in runs:
        rec = records.get(r.id)
        row: dict[str, Any] = {"id": r.id, "name": r.name}
        row["status"] = rec["status"] if rec else "pending"
        for n in field_names:
            v = r.fields.get(n)
            row[column[n]] = json.dumps(v) if isinstance(v, (list, dict)) else v
        m = (rec or {}).get("metrics") or {}
        for k in METRIC_NAMES:
            v = m.get(k)
            row[k] = float("nan") if v is None else float(v)
        for k in ("wall_time", "cpu_time", "sim_wall_time"):
            v = (rec or {}).get(k)
            row[k] = float("nan") if v is None else float(v)
        row["steps"] = (rec or {}).get("steps")
        row["attempt"] = (rec or {}).get("attempt")
        err = (rec or {}).get("error")
        row["error"] = f"{err.get('type')}: {err.get('message')}" if err else None
        row["scenario_sha256"] = _scenario_hash(r)
        rows.append(row)
    df = pd.DataFrame(rows)
    for col in ("steps", "attempt"):
        df[col] = df[col].astype("Int64")
    df["error"] = df["error"].astype("string")
    return df


#: scenario hashes of the runs, by run id and fingerprint (a sweep rewrites its summary often)
_HASHES: dict[tuple[str, str], str] = {}


def _scenario_hash(r: Run) -> str:
    from orchestrator.studies import provenance  # imported by the parent only, not the workers

    key = (r.id, r.fingerprint)
    if key not in _HASHES:
        _HASHES[key] = provenance.scenario_digest(r.scenario)
    return _HASHES[key]


def _write_summary(out: Path, df) -> None:
    from orchestrator.studies import provenance

    meta = {
        "mgcosim": provenance.version_info(),
        "runs": len(df),
        "scenario_sha256": dict(zip(df["id"], df["scenario_sha256"], strict=True))
        if len(df)
        else {},
    }
    for name, write in (
        ("summary.csv", lambda p: df.to_csv(p, index=False)),
        ("summary.parquet", lambda p: df.to_parquet(p, index=False)),
        ("summary.json", lambda p: p.write_text(json.dumps(json_ready(meta), indent=2))),
    ):
        tmp = out / f".{name}.{os.getpid()}.tmp"
        write(tmp)
        os.replace(tmp, out / name)


def read_summary(out: str | Path):
    """The summary of a sweep folder (``OUT/summary.parquet``) as a DataFrame."""
    import pandas as pd

    return pd.read_parquet(Path(out) / "summary.parquet")


def _events(tasks: list[dict], records: dict[str, dict]) -> dict[str, int]:
    """What happened to the runs started in one call of ``run_sweep``."""
    ev = {"ran": 0, "timed_out": 0, "lost_ok": 0, "lost_failed": 0}
    for t in tasks:
        rec = records.get(t["id"])
        if rec is None:
            continue
        ev["ran"] += 1
        if ((rec.get("error") or {}).get("type")) == "RunTimeout":
            ev["timed_out"] += 1
        if (rec.get("attempt") or 0) - t["started"] >= 2:  # started again after a loss
            ev["lost_ok" if rec.get("status") == "ok" else "lost_failed"] += 1
    return ev


def footprint(out: str | Path) -> int:
    """The bytes of every file under a sweep folder (its disk footprint)."""
    total = 0
    for root, _dirs, files in os.walk(out):
        for name in files:
            try:
                total += os.stat(os.path.join(root, name)).st_size
            except FileNotFoundError:  # removed meanwhile
                pass
    return total


def _size(n: int) -> str:
    for unit, scale in (("GB", 2**30), ("MB", 2**20), ("kB", 2**10)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{n} B"


def summary_line(df, out: str | Path) -> str:
    """The line a sweep ends with: runs ok and failed, lost workers, timeouts, the disk
    footprint, the file.

    Parameters
    ----------
    df : pandas.DataFrame
        What :func:`run_sweep` returned.
    out : path
        The sweep's output folder.

    Examples
    --------
    >>> import pandas as pd
    >>> df = pd.DataFrame({"status": ["ok", "ok", "failed"]})
    >>> df.attrs["sweep"] = {"ran": 3, "timed_out": 1, "lost_ok": 1, "lost_failed": 0,
    ...                      "results": "metrics", "disk_bytes": 123456}
    >>> for part in summary_line(df, "out").split("; "):
    ...     print(part)
    3 runs: 2 ok, 1 failed
    1 run lost its worker and was retried (1 ok, 0 failed)
    1 timed out
    120.6 kB on disk (results = "metrics") -> out/summary.csv
    """
    counts = df["status"].value_counts()
    n_ok, n_failed = int(counts.get("ok", 0)), int(counts.get("failed", 0))
    parts = [f"{len(df)} runs: {n_ok} ok, {n_failed} failed"]
    ev = df.attrs.get("sweep") or {}
    lost_ok, lost_failed = ev.get("lost_ok", 0), ev.get("lost_failed", 0)
    if lost_ok + lost_failed == 1:
        parts.append(f"1 run lost its worker and was retried ({lost_ok} ok, {lost_failed} failed)")
    elif lost_ok + lost_failed:
        parts.append(
            f"{lost_ok + lost_failed} runs lost their worker and were retried "
            f"({lost_ok} ok, {lost_failed} failed)"
        )
    if ev.get("timed_out"):
        parts.append(f"{ev['timed_out']} timed out")
    if len(df) - n_ok - n_failed:
        parts.append(f"{len(df) - n_ok - n_failed} not run")
    if ev.get("disk_bytes") is not None:
        parts.append(f'{_size(ev["disk_bytes"])} on disk (results = "{ev.get("results")}")')
    return "; ".join(parts) + f" -> {Path(out) / 'summary.csv'}"
