"""The results folder: rows in `results.parquet`, plans in `plans/`, the sweep it belongs to.

`results.parquet` is a Parquet dataset (a folder, as Spark and pyarrow write them): every batch of
rows that finished together is one file, written to a hidden temporary name and renamed into place,
so a crash (of a worker, or of the sweep itself) loses no finished row and leaves no half-written
file; pyarrow and pandas read the folder as one table. `sweep.json` records which sweep wrote the
folder: resuming refuses a folder of another sweep, and a lock keeps two sweeps from writing at once.
"""

from __future__ import annotations

import fcntl
import json
import os
import time
from contextlib import contextmanager
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from ..errors import SpecError
from ..files import atomic_write_text
from .spec import SweepSpec
from .stages import STAGES

RESULTS = "results.parquet"
GUARD = "sweep.json"
_TYPES = {"float": pa.float64(), "int": pa.int64(), "str": pa.string()}


def row_schema(spec: SweepSpec) -> pa.Schema:
    """Columns: point, index, one per parameter, then per stage status, reason, detail, seconds (wall),
    cpu_seconds (the worker's CPU time) and its figures (`<stage>.<figure>`), then plan (file, relative) and worker (host:pid)."""
    columns = [pa.field("point", pa.string()), pa.field("index", pa.int64())]
    for parameter in spec.parameters:
        samples = parameter.values if parameter.values is not None else parameter.uniform
        numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in samples)
        columns.append(pa.field(parameter.name, pa.float64() if numeric else pa.string()))
    for name in spec.stages:
        columns += [pa.field(f"{name}.{key}", pa.string()) for key in ("status", "reason", "detail")]
        columns += [pa.field(f"{name}.seconds", pa.float64()), pa.field(f"{name}.cpu_seconds", pa.float64())]
        columns += [pa.field(f"{name}.{c.name}", _TYPES[c.kind]) for c in STAGES[name].figures]
    columns += [pa.field("plan", pa.string()), pa.field("worker", pa.string())]
    return pa.schema(columns)


def timing_columns(spec: SweepSpec) -> tuple[str, ...]:
    """Columns that differ between two runs of the same point: wall and CPU times and the worker."""
    names = [f"{s}.{t}" for s in spec.stages for t in ("seconds", "cpu_seconds")]
    names += [f"{s}.{c.name}" for s in spec.stages for c in STAGES[s].figures if c.timing]
    return (*names, "worker")


def comparable_rows(out: Path, spec: SweepSpec) -> list[dict]:
    """The rows of a results folder as two runs of the same sweep should agree on: without wall
    times and the worker, and with the folder itself left out of messages (they name point files)."""
    skip, prefix = set(timing_columns(spec)), f"{Path(out).resolve()}/"
    return [{k: v.replace(prefix, "") if isinstance(v, str) else v for k, v in row.items() if k not in skip}
            for row in read_results(out).to_pylist()]


class ResultStore:
    """Appends rows to DIR/results.parquet and says which points are finished."""

    def __init__(self, out: Path, schema: pa.Schema):
        self.folder = Path(out) / RESULTS
        self.schema = schema
        self.folder.mkdir(parents=True, exist_ok=True)

    def append(self, rows: list[dict]) -> None:
        if not rows:
            return
        table = pa.Table.from_pylist(rows, schema=self.schema)
        name = f"part-{time.time_ns()}-{rows[0]['point']}.parquet"
        temporary = self.folder / f".{name}.tmp"     # hidden: readers skip it
        pq.write_table(table, temporary)
        with open(temporary, "rb") as stream:
            os.fsync(stream.fileno())
        os.replace(temporary, self.folder / name)

    def read(self) -> pa.Table:
        return read_results(self.folder.parent, self.schema)

    def finished(self) -> set[str]:
        return set(self.read().column("point").to_pylist())


def read_results(out: Path, schema: pa.Schema | None = None) -> pa.Table:
    """Every row of a results folder, sorted by point index (an empty table when there is none)."""
    folder = Path(out) / RESULTS
    parts = sorted(folder.glob("part-*.parquet")) if folder.is_dir() else []
    if not parts:
        if schema is None:
            raise SpecError(out, RESULTS, "no results in this folder")
        return schema.empty_table()
    table = pa.concat_tables([pq.read_table(p, schema=schema) for p in parts])
    return table.sort_by("index")


@contextmanager
def claim(out: Path, spec: SweepSpec):
    """Hold DIR for this sweep: refuse a folder that another sweep file wrote or is writing."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    guard = out / GUARD
    if guard.exists():
        recorded = json.loads(guard.read_text())
        if recorded.get("digest") != spec.digest:
            raise SpecError(out, "--out", f"holds the results of another sweep ({recorded.get('sweep')}, digest "
                            f"{recorded.get('digest')}; this one is {spec.digest}): use another folder")
    with open(out / ".lock", "w") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise SpecError(out, "--out", "another sweep is writing to this folder") from None
        atomic_write_text(guard, json.dumps({"sweep": str(spec.path), "base": str(spec.base), "digest": spec.digest,
                                             "stages": list(spec.stages), "parameters": [p.name for p in spec.parameters]},
                                            indent=1))
        yield
