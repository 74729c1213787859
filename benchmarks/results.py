"""The benchmark results store: one long-form table plus per-cell raw records, committed cell by cell.

Layout of a results directory (a local path or an fsspec URL such as ``s3://bucket/results``)::

    results.json                  schema name + version, the resolved matrix, its hash, the planned and the
                                  dropped cells (with the reason each was dropped), provenance of the run
    cells/<cell_id>/rows.parquet  the cell's rows of the long-form table (:data:`COLUMNS`)
    cells/<cell_id>/raw/<n>.parquet  raw records of the cell (every clutter-removal attempt, per-view AP
                                  arrays, ...) so reports can draw curves without recomputing anything
    cells/<cell_id>/cell.json     the commit marker, written last: status (``ok`` | ``failed``), error and
                                  traceback of a failed cell, provenance (spec hashes, checkpoint hash, git
                                  revision, package versions, device), wall time
    results.parquet               every committed cell's rows in one file (derived; rewritten by the runner)

A cell exists only once its ``cell.json`` marker exists (a single PUT on object stores, an atomic rename
locally), so a killed run leaves at worst an uncommitted cell folder that the next run rewrites. Cells never
share a file, so parallel workers (and cluster nodes) commit independently.

The long-form table has one row per (cell, metric, split): ``value`` is the metric of that cell (one seed);
means and deviations over seeds or rounds are computed by whoever renders them (``reports/``).
"""

from __future__ import annotations

import io
import json
import posixpath
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import pandas as pd

from graspfactory.factory.store.urls import Location

SCHEMA = "graspfactory.bench.results"
SCHEMA_VERSION = 1
RESULTS_FILE = "results.json"
TABLE_FILE = "results.parquet"
CELL_MARKER = "cell.json"

#: Columns of the long-form table, in order, with their pandas dtype.
COLUMNS: tuple[tuple[str, str], ...] = (
    ("matrix", "string"),       # matrix name
    ("matrix_hash", "string"),  # content hash of the resolved matrix spec
    ("cell", "string"),         # cell id (see :func:`cell_id`)
    ("dataset", "string"),      # dataset name in the matrix
    ("scene", "string"),        # scene type label of the dataset (pile, packed, tabletop, ...)
    ("dataset_hash", "string"),  # spec hash of the dataset the cell ran on
    ("model", "string"),        # registry name of the model (or baseline)
    ("config", "string"),       # config preset (or "checkpoint")
    ("seed", "int64"),          # training / evaluation seed
    ("evaluator", "string"),    # registry name of the evaluator
    ("metric", "string"),       # metric name, e.g. gsr, dr, ap, ap_0.8, suction_ap, accuracy, forward_ms
    ("split", "string"),        # sub-population the value is over: "all", "seen", "novel", ...
    ("value", "float64"),       # the metric's value (units in docs/BENCHMARKS.md)
    ("count", "int64"),         # how many items the value is over (attempts, views, rounds, ...)
    ("device", "string"),       # device the cell ran on, e.g. "cpu: Intel Xeon (AMX)", "cuda: H100"
    ("precision", "string"),    # inference precision used: fp32 | bf16 | fp16
)
COLUMN_NAMES = tuple(c for c, _ in COLUMNS)
#: Columns that identify a cell (the rest of a row is what the cell measured).
CELL_KEYS = ("dataset", "model", "config", "seed", "evaluator")
_UNSAFE = re.compile(r"[^A-Za-z0-9_.-]+")


def safe_name(name: str) -> str:
    """``name`` as a file-system-safe name: every run of characters other than ``A-Z a-z 0-9 _ . -`` becomes one
    ``-`` (what cell ids and raw table file names are made of)."""
    return _UNSAFE.sub("-", str(name))


class ResultsError(Exception):
    """A results directory that is missing, half-written, of another matrix or of another schema version."""


def cell_id(dataset: str, model: str, config: str, seed: int, evaluator: str) -> str:
    """A stable, file-system-safe id of a cell: ``<dataset>__<model>__<config>__s<seed>__<evaluator>``."""
    parts = [dataset, model, config, f"s{int(seed)}", evaluator]
    return "__".join(safe_name(p) for p in parts)


@dataclass(frozen=True)
class Cell:
    """One committed (or failed) cell, as its marker records it."""

    cell_id: str
    dataset: str
    model: str
    config: str
    seed: int
    evaluator: str
    status: str  #: "ok" | "failed"
    error: str = ""
    traceback: str = ""
    wall_s: float = 0.0
    provenance: Mapping[str, Any] = field(default_factory=dict)
    raw: tuple[str, ...] = ()  #: names of the raw record tables

    def to_dict(self) -> dict[str, Any]:
        return {"cell_id": self.cell_id, "dataset": self.dataset, "model": self.model, "config": self.config,
                "seed": int(self.seed), "evaluator": self.evaluator, "status": self.status, "error": self.error,
                "traceback": self.traceback, "wall_s": float(self.wall_s), "provenance": dict(self.provenance),
                "raw": list(self.raw)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Cell:
        return cls(cell_id=str(d["cell_id"]), dataset=str(d["dataset"]), model=str(d["model"]),
                   config=str(d["config"]), seed=int(d["seed"]), evaluator=str(d["evaluator"]),
                   status=str(d["status"]), error=str(d.get("error", "")), traceback=str(d.get("traceback", "")),
                   wall_s=float(d.get("wall_s", 0.0)), provenance=dict(d.get("provenance", {})),
                   raw=tuple(d.get("raw", ())))


def empty_table() -> pd.DataFrame:
    """A long-form table with no rows and the right dtypes."""
    return pd.DataFrame({c: pd.Series(dtype=t) for c, t in COLUMNS})


def normalise_rows(rows: pd.DataFrame | Iterable[Mapping[str, Any]]) -> pd.DataFrame:
    """Rows → a long-form table with exactly :data:`COLUMNS` (missing ``split`` = "all", ``count`` = 1,
    ``device``/``precision`` = ""). Raises ``ResultsError`` naming unknown or missing columns."""
    df = rows.copy() if isinstance(rows, pd.DataFrame) else pd.DataFrame(list(rows))
    if df.empty and not len(df.columns):
        return empty_table()
    defaults = {"split": "all", "count": 1, "device": "", "precision": "", "scene": ""}
    for k, v in defaults.items():
        if k not in df.columns:
            df[k] = v
    unknown = sorted(set(df.columns) - set(COLUMN_NAMES))
    missing = [c for c in COLUMN_NAMES if c not in df.columns]
    if unknown or missing:
        raise ResultsError(f"result rows: unknown columns {unknown}, missing columns {missing}; "
                           f"allowed: {', '.join(COLUMN_NAMES)}")
    df = df[list(COLUMN_NAMES)]
    return df.astype(dict(COLUMNS)).reset_index(drop=True)


def _parquet_bytes(df: pd.DataFrame) -> bytes:
    buf = io.BytesIO()
    df.to_parquet(buf, index=False)
    return buf.getvalue()


class ResultsWriter:
    """Creates (or resumes) a results directory for one matrix and commits cells into it."""

    def __init__(self, loc: Location, meta: Mapping[str, Any]) -> None:
        self.loc = loc
        self.meta = dict(meta)

    @classmethod
    def create(cls, url: str, *, matrix: Mapping[str, Any], matrix_hash: str, planned: Iterable[str] = (),
               dropped: Iterable[Mapping[str, Any]] = (), provenance: Mapping[str, Any] | None = None,
               overwrite: bool = False) -> ResultsWriter:
        """Open ``url`` for the matrix with ``matrix_hash``: a new directory is created, one of the same hash is
        resumed (its committed cells are kept), one of another matrix is refused unless ``overwrite``."""
        loc = Location.from_url(url)
        if loc.exists(RESULTS_FILE):
            old = loc.read_json(RESULTS_FILE)
            if old.get("matrix_hash") != matrix_hash or old.get("schema") != SCHEMA:
                if not overwrite:
                    raise ResultsError(f"{url} holds the results of another matrix ({old.get('matrix', {}).get('name')!r}, "
                                       f"hash {str(old.get('matrix_hash'))[:12]}); use another --out or --overwrite")
                loc.rm()
        elif loc.exists() and loc.ls_names() and not overwrite:
            raise ResultsError(f"{url} exists and is not a results directory; use another --out or --overwrite")
        elif loc.exists() and overwrite:
            loc.rm()
        meta = {"schema": SCHEMA, "schema_version": SCHEMA_VERSION, "matrix": dict(matrix), "matrix_hash": matrix_hash,
                "planned": sorted(planned), "dropped": [dict(d) for d in dropped],
                "provenance": dict(provenance or {})}
        loc.write_json_atomic(meta, RESULTS_FILE)
        return cls(loc, meta)

    @classmethod
    def open(cls, url: str) -> ResultsWriter:
        """A writer into an existing results directory (what a cell running on a worker commits through)."""
        loc = Location.from_url(url)
        if not loc.exists(RESULTS_FILE):
            raise ResultsError(f"{url} has no {RESULTS_FILE}; create it with ResultsWriter.create first")
        return cls(loc, loc.read_json(RESULTS_FILE))

    def update_provenance(self, **entries: Any) -> None:
        """Merge ``entries`` into the run's provenance in ``results.json`` (mappings merge key by key), e.g. the
        datasets' summaries once they exist. One atomic write; committed cells are untouched."""
        prov = dict(self.meta.get("provenance", {}))
        for k, v in entries.items():
            old = prov.get(k)
            prov[k] = {**old, **v} if isinstance(v, Mapping) and isinstance(old, Mapping) else v
        self.meta["provenance"] = prov
        self.loc.write_json_atomic(self.meta, RESULTS_FILE)

    def is_committed(self, cid: str) -> bool:
        return self.loc.exists("cells", cid, CELL_MARKER)

    def committed(self) -> list[str]:
        return [c for c in self.loc.ls_names("cells") if self.is_committed(c)]

    def _clear(self, cid: str) -> None:
        self.loc.rm("cells", cid)  # an interrupted cell starts over

    def write_cell(self, cell: Cell, rows: pd.DataFrame | Iterable[Mapping[str, Any]],
                   raw: Mapping[str, pd.DataFrame] | None = None) -> None:
        """Write the rows and raw tables of a finished cell, then its marker (the commit)."""
        table = normalise_rows(rows)
        bad = table[table["cell"] != cell.cell_id]
        if len(bad):
            raise ResultsError(f"cell {cell.cell_id}: {len(bad)} rows carry another cell id ({bad['cell'].iloc[0]!r})")
        self._clear(cell.cell_id)
        fs = self.loc.fs
        base = self.loc.path("cells", cell.cell_id)
        fs.makedirs(base, exist_ok=True)
        fs.pipe_file(posixpath.join(base, "rows.parquet"), _parquet_bytes(table))
        names = []
        for name, df in sorted((raw or {}).items()):
            safe = safe_name(name)
            fs.makedirs(posixpath.join(base, "raw"), exist_ok=True)
            fs.pipe_file(posixpath.join(base, "raw", f"{safe}.parquet"), _parquet_bytes(df.reset_index(drop=True)))
            names.append(safe)
        marker = Cell(**{**cell.to_dict(), "provenance": dict(cell.provenance), "raw": tuple(names)})
        self.loc.write_json_atomic(marker.to_dict(), "cells", cell.cell_id, CELL_MARKER)

    def write_failed(self, cell: Cell) -> None:
        """Commit a cell that failed (status ``failed``, the error and traceback recorded, no rows)."""
        self._clear(cell.cell_id)
        self.loc.write_json_atomic({**cell.to_dict(), "status": "failed"}, "cells", cell.cell_id, CELL_MARKER)

    def consolidate(self) -> pd.DataFrame:
        """Rewrite ``results.parquet`` from every committed cell; returns the table."""
        table = open_results(self.loc.url()).table
        self.loc.fs.pipe_file(self.loc.path(TABLE_FILE), _parquet_bytes(table))
        return table


@dataclass(frozen=True)
class ResultSet:
    """A results directory as read back: metadata, committed cells, the long-form table, raw records."""

    url: str
    meta: Mapping[str, Any]
    cells: tuple[Cell, ...]
    table: pd.DataFrame
    _loc: Location

    @property
    def matrix_name(self) -> str:
        return str(self.meta.get("matrix", {}).get("name", ""))

    @property
    def matrix_hash(self) -> str:
        return str(self.meta.get("matrix_hash", ""))

    def cell(self, cid: str) -> Cell:
        for c in self.cells:
            if c.cell_id == cid:
                return c
        raise KeyError(f"no committed cell {cid!r} in {self.url}")

    def raw(self, cid: str, name: str) -> pd.DataFrame:
        """The raw record table ``name`` of cell ``cid``."""
        c = self.cell(cid)
        if name not in c.raw:
            raise KeyError(f"cell {cid} has no raw table {name!r}; it has: {', '.join(c.raw) or 'none'}")
        with self._loc.fs.open(self._loc.path("cells", cid, "raw", f"{name}.parquet"), "rb") as f:
            return pd.read_parquet(f)

    def not_run(self) -> list[str]:
        """Planned cells that have no marker yet."""
        done = {c.cell_id for c in self.cells}
        return [c for c in self.meta.get("planned", []) if c not in done]


def open_results(url: str) -> ResultSet:
    """Read a results directory. Raises :class:`ResultsError` when it is missing, not a results directory,
    of another schema version, or holds a committed cell whose rows cannot be read."""
    loc = Location.from_url(url)
    if not loc.exists(RESULTS_FILE):
        what = "does not exist" if not loc.exists() else f"has no {RESULTS_FILE} (not a results directory, or half-written)"
        raise ResultsError(f"{url} {what}; run `graspfactory bench MATRIX --out {url}` first")
    try:
        meta = loc.read_json(RESULTS_FILE)
    except (ValueError, OSError) as e:
        raise ResultsError(f"{url}/{RESULTS_FILE}: unreadable ({e}); rerun the bench command to rewrite it") from None
    if meta.get("schema") != SCHEMA:
        raise ResultsError(f"{url}: not a graspfactory results directory (schema {meta.get('schema')!r})")
    if meta.get("schema_version") != SCHEMA_VERSION:
        raise ResultsError(f"{url}: results schema version {meta.get('schema_version')}, this graspfactory reads "
                           f"version {SCHEMA_VERSION}; rerun the matrix with --overwrite")
    cells, tables = [], []
    for cid in loc.ls_names("cells"):
        if not loc.exists("cells", cid, CELL_MARKER):
            continue  # uncommitted: invisible
        c = Cell.from_dict(loc.read_json("cells", cid, CELL_MARKER))
        cells.append(c)
        if c.status == "ok":
            try:
                with loc.fs.open(loc.path("cells", cid, "rows.parquet"), "rb") as f:
                    tables.append(pd.read_parquet(f))
            except (OSError, ValueError) as e:
                raise ResultsError(f"{url}: cell {cid} is committed but its rows cannot be read ({e})") from None
    table = normalise_rows(pd.concat(tables, ignore_index=True)) if tables else empty_table()
    table = table.sort_values(["cell", "metric", "split"], kind="stable").reset_index(drop=True)
    return ResultSet(url=str(url), meta=meta, cells=tuple(sorted(cells, key=lambda c: c.cell_id)), table=table,
                     _loc=loc)


def to_json(rs: ResultSet) -> dict[str, Any]:
    """A JSON-able summary: matrix, cells (status, error) and the long-form rows."""
    return {"url": rs.url, "matrix": rs.matrix_name, "matrix_hash": rs.matrix_hash,
            "cells": [c.to_dict() for c in rs.cells], "not_run": rs.not_run(),
            "dropped": list(rs.meta.get("dropped", [])),
            "rows": json.loads(rs.table.to_json(orient="records"))}
