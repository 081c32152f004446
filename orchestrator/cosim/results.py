"""A run's recorded rows written as they come: Parquet row groups in bounded chunks.

Both engines hand their recorded rows to one :class:`ResultWriter` in chunks of at most
``chunk_rows`` rows (the compiled core holds that many in its row buffer and stops to be
read when it is full; the Python engine fills a buffer of that many), so a run's memory does
not grow with its stop time.  With an output folder the writer appends each chunk to
``results.parquet`` as one row group (:class:`pyarrow.parquet.ParquetWriter`) and closes
the file when the run ends, also when it fails: the file then holds every row recorded
before the failure.  Without one it keeps the chunks and gives the whole frame at the end
(the in-memory path of short runs).

What reads a long run back reads it in bounded chunks too: :func:`iter_chunks` (row groups
as DataFrames, only the columns asked for), :func:`envelope` (a min/max envelope per bin of
rows, for figures: every peak kept, the data untouched) and :func:`write_csv` (CSV a row
group at a time, when asked for).  The file format is in ``docs/results.md``.

Examples
--------
>>> import numpy as np, tempfile, pathlib
>>> out = pathlib.Path(tempfile.mkdtemp())
>>> w = ResultWriter(["a.x", "a.y"], out, chunk_rows=2)
>>> w.append(np.array([0.0, 0.1]), np.array([[1.0, 2.0], [3.0, 4.0]]))
>>> w.append(np.array([0.2]), np.array([[5.0, 6.0]]))
>>> w.close()
>>> [len(c) for c in iter_chunks(out / RESULTS_FILE)]
[2, 1]
>>> read_frame(out / RESULTS_FILE)["a.y"].tolist()
[2.0, 4.0, 6.0]
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

__all__ = [
    "ColumnMap",
    "RESULTS_FILE",
    "CSV_FILE",
    "CHUNK_BYTES",
    "ENVELOPE_BINS",
    "chunk_rows_for",
    "ResultWriter",
    "read_frame",
    "row_count",
    "column_names",
    "iter_chunks",
    "envelope",
    "write_csv",
]

#: the streamed results of a run, in its output folder
RESULTS_FILE = "results.parquet"
#: the same as CSV, written only when asked for
CSV_FILE = "results.csv"
#: the bytes of values one chunk of recorded rows holds (time included): what a run's
#: memory holds of its results at any time, and the size of one Parquet row group
CHUNK_BYTES = 8 * 2**20
#: bins of :func:`envelope` by default: about the pixel columns of a figure's panel
ENVELOPE_BINS = 1000


def chunk_rows_for(n_columns: int, chunk_bytes: int | None = None) -> int:
    """The rows of one chunk of ``n_columns`` recorded columns (and the time).

    Parameters
    ----------
    n_columns : int
    chunk_bytes : int, optional
        Default :data:`CHUNK_BYTES`.

    Returns
    -------
    int
        At least 64.

    Examples
    --------
    >>> chunk_rows_for(84)
    12336
    """
    nbytes = CHUNK_BYTES if chunk_bytes is None else int(chunk_bytes)
    return max(64, nbytes // (8 * (int(n_columns) + 1)))


def _schema(columns: Sequence[str]):
    """The Arrow schema of a results file: ``time`` then the columns, all float64, with the
    pandas metadata ``DataFrame.to_parquet(index=False)`` writes (so pandas reads it back
    as it did)."""
    import pyarrow as pa

    empty = pd.DataFrame(np.empty((0, len(columns) + 1)), columns=["time", *columns])
    return pa.Schema.from_pandas(empty, preserve_index=False)


@dataclass(frozen=True)
class ColumnMap:
    """What a results file holds beyond the recorded columns as the engines read them.

    Parameters
    ----------
    rename : mapping of str to str
        A recorded column's name in the file (``component.variable`` of a unit's own
        variable to the name the caller's domain gives it); the others keep theirs.
    derived : sequence of (name, source, factor)
        Columns appended to every row: ``factor`` times the recorded column ``source``
        (by its recorded name), for example a frequency in Hz beside its per-unit value.
    """

    rename: Mapping[str, str] = field(default_factory=dict)
    derived: Sequence[tuple[str, str, float]] = ()

    def names(self, recorded: Sequence[str]) -> list[str]:
        """The file's columns for these recorded ones: renamed, then the derived ones."""
        return [self.rename.get(c, c) for c in recorded] + [d[0] for d in self.derived]

    def sources(self, recorded: Sequence[str]) -> list[tuple[int, float]]:
        """(index in the recorded columns, factor) of each derived column."""
        out = []
        for name, source, factor in self.derived:
            if source not in recorded:
                raise ValueError(f"derived column {name}: its source {source!r} is not recorded")
            out.append((list(recorded).index(source), float(factor)))
        return out


class ResultWriter:
    """Recorded rows, chunk by chunk, to ``results.parquet`` (or kept in memory).

    Parameters
    ----------
    columns : sequence of str
        The recorded columns (``component.variable``), in order.
    out : path, optional
        The output folder (created): each :meth:`append` writes one row group of
        ``out/results.parquet`` (the file is created at the first chunk, or at
        :meth:`close`); a ``results.csv`` of an earlier run there is removed.  None: the
        chunks are kept (:meth:`frame`).
    chunk_rows : int, optional
        The most rows an engine hands over at once (default :func:`chunk_rows_for` of the
        columns).
    column_map : ColumnMap, optional
        Renamed and derived columns of the file (and of :meth:`frame`); the engines append
        rows of the recorded columns only.

    Attributes
    ----------
    rows : int
        Rows written so far.
    write_time : float
        Seconds spent in :meth:`append` and :meth:`close` (converting and writing).
    path : Path or None
        The results file.
    """

    def __init__(
        self,
        columns: Sequence[str],
        out: str | Path | None = None,
        chunk_rows: int | None = None,
        column_map: ColumnMap | None = None,
    ):
        self.recorded = list(columns)
        column_map = column_map or ColumnMap()
        self.columns = column_map.names(self.recorded)
        self._derived = column_map.sources(self.recorded)
        self.chunk_rows = int(chunk_rows) if chunk_rows else chunk_rows_for(len(self.columns))
        if self.chunk_rows < 1:
            raise ValueError(f"chunk_rows = {chunk_rows!r} must be >= 1")
        self.rows = 0
        self.write_time = 0.0
        self.path: Path | None = None
        self._pq = None
        self._schema = None
        self._kept: list[tuple[np.ndarray, np.ndarray]] = []
        self._closed = False
        self._out = None if out is None else Path(out)
        if self._out is not None:
            self.path = self._out / RESULTS_FILE

    def _open(self) -> None:
        """Create the file (at the first chunk, or at the end of a run without rows)."""
        import pyarrow.parquet as pq

        self._out.mkdir(parents=True, exist_ok=True)
        # a CSV of an earlier run in this folder would no longer match the results
        with contextlib.suppress(FileNotFoundError):
            (self._out / CSV_FILE).unlink()
        self._schema = _schema(self.columns)
        self._pq = pq.ParquetWriter(self.path, self._schema)

    def append(self, times: np.ndarray, values: np.ndarray) -> None:
        """Write (or keep) one chunk; the arrays may be reused by the caller afterwards.

        Parameters
        ----------
        times : numpy.ndarray
            The chunk's times, shape (n,).
        values : numpy.ndarray
            Its rows, shape (n, len(columns)).
        """
        n = len(times)
        if self._closed:
            raise ValueError("the result writer is closed")
        if values.shape != (n, len(self.recorded)):
            raise ValueError(
                f"a chunk of {n} times has values of shape {values.shape}, not "
                f"({n}, {len(self.recorded)})"
            )
        if n == 0:
            return
        if self._derived:
            extra = [values[:, j] * factor for j, factor in self._derived]
            values = np.column_stack([values, *extra])
        t = time.perf_counter()
        if self._out is None:
            self._kept.append((np.array(times, dtype=np.float64), np.array(values, np.float64)))
        else:
            import pyarrow as pa

            if self._pq is None:
                self._open()

            # one copy into column order; the Arrow arrays are views of it
            cols = np.ascontiguousarray(np.asarray(values, dtype=np.float64).T)
            arrays = [pa.array(np.array(times, dtype=np.float64))] + [pa.array(c) for c in cols]
            self._pq.write_table(pa.Table.from_arrays(arrays, schema=self._schema))
        self.rows += n
        self.write_time += time.perf_counter() - t

    def close(self, create: bool = True) -> None:
        """Finish the file (its footer): every row appended stays readable.  Idempotent.

        Parameters
        ----------
        create : bool
            Write the file also if no row came (a run that failed at its start: a file with
            the columns and no rows); False (a run that raised) leaves it unwritten.
        """
        if self._closed:
            return
        self._closed = True
        t = time.perf_counter()
        if self._pq is None and self._out is not None and create:
            self._open()
        if self._pq is not None:
            self._pq.close()
        self.write_time += time.perf_counter() - t

    def frame(self) -> pd.DataFrame:
        """The rows kept in memory as one DataFrame (time index); only without ``out``."""
        if self._out is not None:
            raise ValueError("the rows went to a file: read it back (read_frame, iter_chunks)")
        m = len(self.columns)
        if self._kept:
            times = np.concatenate([t for t, _ in self._kept])
            values = np.concatenate([v for _, v in self._kept])
        else:
            times, values = np.empty(0), np.empty((0, m))
        self._kept = []
        return pd.DataFrame(values, index=pd.Index(times, name="time"), columns=self.columns)


def read_frame(path: str | Path, columns: Sequence[str] | None = None) -> pd.DataFrame:
    """A whole results file as one DataFrame (time index); memory grows with the run.

    Parameters
    ----------
    path : path-like
        A ``results.parquet``.
    columns : sequence of str, optional
        Only these (default all).
    """
    cols = None if columns is None else ["time", *columns]
    return pd.read_parquet(path, columns=cols).set_index("time")


def row_count(path: str | Path) -> int:
    """The rows of a results file (from its footer, nothing read)."""
    import pyarrow.parquet as pq

    return int(pq.ParquetFile(path).metadata.num_rows)


def column_names(path: str | Path) -> list[str]:
    """The recorded columns of a results file (``time`` left out)."""
    import pyarrow.parquet as pq

    return [n for n in pq.ParquetFile(path).schema_arrow.names if n != "time"]


def iter_chunks(
    path: str | Path, columns: Sequence[str] | None = None, rows: int | None = None
) -> Iterator[pd.DataFrame]:
    """A results file as DataFrames (time index) of at most ``rows`` rows each, in order.

    Memory holds one row group of the columns asked for at a time.

    Parameters
    ----------
    path : path-like
    columns : sequence of str, optional
        Only these columns (default all).
    rows : int, optional
        Rows per chunk (default: the file's row groups, as written).
    """
    import pyarrow.parquet as pq

    f = pq.ParquetFile(path)
    cols = None if columns is None else ["time", *columns]
    if rows is None:
        for g in range(f.num_row_groups):
            yield f.read_row_group(g, columns=cols).to_pandas().set_index("time")
        return
    for batch in f.iter_batches(batch_size=int(rows), columns=cols):
        yield batch.to_pandas().set_index("time")


class _Envelope:
    """The min/max envelope of rows streamed in order, bins of ``per_bin`` rows."""

    def __init__(self, per_bin: int):
        self.per_bin = per_bin
        self.rest_t = np.empty(0)
        self.rest_v: np.ndarray | None = None
        self.parts: list[tuple[np.ndarray, np.ndarray]] = []

    def _bins(self, t: np.ndarray, v: np.ndarray) -> None:
        """Bins of whole rows: each gives its first and last time, and per column the
        extreme that comes first, then the other one."""
        nb, k = len(t) // self.per_bin, self.per_bin
        if nb == 0:
            return
        tb = t[: nb * k].reshape(nb, k)
        vb = v[: nb * k].reshape(nb, k, v.shape[1])
        # NaN (a value the run did not have) is left out of a bin's min and max
        nan = np.isnan(vb)
        lo = np.argmin(np.where(nan, np.inf, vb), axis=1)
        hi = np.argmax(np.where(nan, -np.inf, vb), axis=1)
        take = np.take_along_axis
        vlo = take(vb, lo[:, None, :], axis=1)[:, 0, :]
        vhi = take(vb, hi[:, None, :], axis=1)[:, 0, :]
        first = np.where(lo <= hi, vlo, vhi)
        second = np.where(lo <= hi, vhi, vlo)
        times = np.stack([tb[:, 0], tb[:, -1]], axis=1).reshape(-1)
        values = np.stack([first, second], axis=1).reshape(-1, v.shape[1])
        self.parts.append((times, values))

    def add(self, t: np.ndarray, v: np.ndarray) -> None:
        if self.rest_v is not None and len(self.rest_t):
            t = np.concatenate([self.rest_t, t])
            v = np.concatenate([self.rest_v, v])
        whole = (len(t) // self.per_bin) * self.per_bin
        self._bins(t, v)
        self.rest_t, self.rest_v = t[whole:].copy(), v[whole:].copy()

    def finish(self) -> tuple[np.ndarray, np.ndarray]:
        if self.rest_v is not None and len(self.rest_t):
            self.per_bin = len(self.rest_t)  # the last bin holds what is left
            self._bins(self.rest_t, self.rest_v)
        if not self.parts:
            return np.empty(0), np.empty((0, 0))
        return np.concatenate([p[0] for p in self.parts]), np.concatenate(
            [p[1] for p in self.parts]
        )


def envelope(
    chunks: Iterable[pd.DataFrame], n_rows: int, bins: int = ENVELOPE_BINS
) -> pd.DataFrame:
    """A decimated view of rows streamed in chunks: the min/max envelope per bin of rows.

    The ``n_rows`` rows are cut into bins of ``ceil(n_rows / bins)`` consecutive rows (at
    most ``bins`` of them, the last one shorter); each bin gives two rows, at its first and
    at its last time, holding for every column the bin's minimum and maximum in the order
    they occur.  Drawn as a line, a bin is a vertical stroke from its minimum to its
    maximum, so no peak is lost however long the run; the values are the data's own (NaN
    left out).  With
    ``n_rows <= 2 * bins`` the rows are returned as they are.

    Parameters
    ----------
    chunks : iterable of DataFrame
        The rows in time order (time index), e.g. :func:`iter_chunks`.
    n_rows : int
        How many rows the chunks hold (:func:`row_count`): it sets the bins before the
        first chunk is read.
    bins : int

    Returns
    -------
    DataFrame
        Time index, the chunks' columns.

    Examples
    --------
    >>> t = np.arange(10.0)
    >>> df = pd.DataFrame({"x": [0, 5, 1, 1, -3, 2, 2, 2, 9, 0.0]}, index=pd.Index(t, name="time"))
    >>> e = envelope([df.iloc[:4], df.iloc[4:]], 10, bins=3)
    >>> list(zip(e.index, e["x"]))
    [(0.0, 0.0), (3.0, 5.0), (4.0, -3.0), (7.0, 2.0), (8.0, 9.0), (9.0, 0.0)]
    """
    if bins < 1:
        raise ValueError(f"bins = {bins!r} must be >= 1")
    if n_rows <= 2 * bins:
        parts = [c for c in chunks]
        return pd.concat(parts) if parts else pd.DataFrame(index=pd.Index([], name="time"))
    env = _Envelope(math.ceil(n_rows / bins))
    columns = None
    for c in chunks:
        if columns is None:
            columns = list(c.columns)
        env.add(c.index.to_numpy(dtype=np.float64), c.to_numpy(dtype=np.float64))
    t, v = env.finish()
    return pd.DataFrame(v, index=pd.Index(t, name="time"), columns=columns or [])


def write_csv(results: str | Path, path: str | Path) -> Path:
    """Write a results file as CSV (``time`` then the columns), one row group at a time.

    Each value is written in its shortest form that reads back to the same double (Arrow's
    CSV writer); ``pandas.read_csv(path, index_col="time", float_precision="round_trip")``
    reads them back exactly.

    Parameters
    ----------
    results : path-like
        A ``results.parquet``.
    path : path-like
        The CSV file to write.

    Returns
    -------
    Path
    """
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    path = Path(path)
    f = pq.ParquetFile(results)
    opts = pacsv.WriteOptions(quoting_style="needed")
    with pacsv.CSVWriter(path, f.schema_arrow, write_options=opts) as w:
        for g in range(f.num_row_groups):
            w.write_table(f.read_row_group(g))
    return path
