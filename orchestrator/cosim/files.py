"""The file formats every layer shares: TOML input, JSON output, Markdown tables, zip archives.

One reader of TOML files turns every failure (a missing file, bytes that are not UTF-8, a
TOML syntax error) into the caller's own error type, naming the file as the caller gave it;
one converter makes any result JSON-ready (NaN and infinities become ``null``, as JSON has
neither); one writer renders Markdown tables; one packer zips a folder.  Python 3.10 has no
``tomllib``: the package ``tomli`` (the same parser) stands in for it there.

Examples
--------
>>> import math
>>> json_ready({"df_pk": math.nan, "cases": (1, 2)})
{'df_pk': None, 'cases': [1, 2]}
>>> print(markdown_table(["case", "df_pk"], [[1, "0.21"], [2, "1.24"]]))
| case | df_pk |
| --- | --- |
| 1 | 0.21 |
| 2 | 1.24 |
>>> read_toml("no-such.toml", LookupError, "scenario file")
Traceback (most recent call last):
...
LookupError: scenario file no-such.toml does not exist
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import uuid
import zipfile
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: tomli is the same parser under its own name
    import tomli as tomllib

__all__ = [
    "read_toml",
    "loads_toml",
    "TOMLDecodeError",
    "json_ready",
    "markdown_table",
    "zip_folder",
]

#: the TOML parser's syntax error (tomllib's, or tomli's on Python 3.10)
TOMLDecodeError = tomllib.TOMLDecodeError


def loads_toml(text: str) -> dict[str, Any]:
    """Parse TOML text (:func:`tomllib.loads`, or ``tomli``'s on Python 3.10).

    Raises
    ------
    ValueError
        ``TOMLDecodeError`` (a subclass) for text that is not TOML.
    """
    return tomllib.loads(text)


def read_toml(
    path: str | os.PathLike, error: type[Exception] = ValueError, what: str = "file"
) -> dict[str, Any]:
    """The table of a TOML file; every failure raises ``error`` naming the file.

    Parameters
    ----------
    path : path-like
        The file, named in messages as given (not resolved).
    error : exception type
        The caller's domain error (``ScenarioError``, ``SweepError``, ...), built with one
        message argument.
    what : str
        What the file is, for the message of a missing file (``"scenario file"``).

    Returns
    -------
    dict

    Raises
    ------
    error
        ``"<what> <path> does not exist"``, ``"<path>: cannot be read: ..."`` or
        ``"<path>: not valid TOML: ..."`` (a syntax error with its line and column, or
        bytes that are not UTF-8).
    """
    shown = os.fspath(path)
    p = Path(path)
    if not p.is_file():
        raise error(f"{what} {shown} does not exist")
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise error(f"{shown}: cannot be read: {exc.strerror or exc}") from exc
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise error(f"{shown}: not valid TOML: {exc}") from exc


def json_ready(value: Any) -> Any:
    """``value`` as data ``json.dumps`` writes as valid JSON.

    Mappings become dicts with string keys, tuples and lists lists, numpy scalars Python
    numbers (``np.bool_`` a bool), NaN and infinities ``None``; any other object (a path, a
    time stamp) its text.
    """
    if isinstance(value, Mapping):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_ready(v) for v in value]
    np = sys.modules.get("numpy")  # (a numpy scalar exists only once numpy is imported)
    if np is not None and isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return str(value)


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    """A Markdown (GitHub) table: a header row, the rule, one line per row (cells as text)."""
    lines = ["| " + " | ".join(str(h) for h in header) + " |", "|" + " --- |" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def zip_folder(folder: str | os.PathLike, out: str | os.PathLike) -> Path:
    """Zip every file below ``folder`` (deflated, by their paths in it, sorted) into ``out``.

    The archive is written under a temporary name beside ``out`` and renamed: a reader (or a
    concurrent writer of the same file) never sees half an archive.

    Returns
    -------
    Path
        ``out``.
    """
    folder, out = Path(folder), Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    part = out.with_name(f".{out.name}.{os.getpid()}-{uuid.uuid4().hex[:8]}.part")
    try:
        with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as zf:
            for p in sorted(folder.rglob("*")):
                if p.is_file():
                    zf.write(p, p.relative_to(folder).as_posix())
        os.replace(part, out)
    except BaseException:
        with contextlib.suppress(OSError):
            part.unlink()
        raise
    return out
