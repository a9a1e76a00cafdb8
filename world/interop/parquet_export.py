"""Run logs as Arrow tables / Parquet files: one table per log kind (``step``, ``truth``, ``rx``, ...).

Every table has ``t_ns`` (simulated ns since the run's start, see :mod:`world.interop.records`;
null for a record without a time), ``vehicle_id`` (the vehicle whose log holds the record, or
the vehicle a world record is about; null otherwise), ``source`` (``world`` or ``vehicle-N``)
and ``seq`` (the record's index among that process's records of that kind), then the record's
fields flattened:

- a number, bool or string: one column of that name (a record's own ``seq``, e.g. a frame's
  sequence number, becomes ``msg_seq``);
- a list of numbers with the same length in every record (the 12-state ``x``, ``xhat``, ``Pdiag``,
  ``cmd``, ...): one column per entry, ``x_0 ... x_11`` (state order u v w p q r x y z phi theta psi);
- anything else (ragged lists such as a step's ``peers``, maps): an Arrow list column when Arrow
  can type it, else its JSON text.

The world's ``truth`` records (one per tick, all vehicles) are exploded to one row per
(tick, vehicle): ``k``, ``vehicle_id``, ``x_0 ... x_11``.
"""
from __future__ import annotations

import json
import math
from numbers import Number
from pathlib import Path
from typing import Any

from world.interop.records import t_ns


class ExportError(RuntimeError):
    """An export cannot be written (e.g. the output exists and ``force`` is off)."""


def _time(rec: dict) -> int | None:
    for key in ("t", "t_end"):
        v = rec.get(key)
        if isinstance(v, Number) and not isinstance(v, bool) and math.isfinite(float(v)):   # type: ignore[arg-type]
            return t_ns(float(v))   # type: ignore[arg-type]
    return None


def _sources(logs) -> list[tuple[str, int | None, Any]]:
    out: list[tuple[str, int | None, Any]] = []
    if logs.world is not None:
        out.append(("world", None, logs.world))
    out += [(f"vehicle-{vid}", vid, pl) for vid, pl in sorted(logs.vehicles.items())]
    return out


def kinds(logs) -> list[str]:
    """Every log kind present in a run's logs, sorted."""
    return sorted({k for _, _, pl in _sources(logs) for k, rows in pl.by_kind.items() if rows})


def _is_num(v) -> bool:
    return v is None or (isinstance(v, Number) and not isinstance(v, complex))


def _plain(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None if math.isnan(v) else v
    return v


def _rows(logs, kind: str) -> list[dict]:
    rows = []
    for source, vid, pl in _sources(logs):
        for i, r in enumerate(pl.by_kind.get(kind, [])):
            base = {"t_ns": _time(r), "vehicle_id": vid if vid is not None else _int(r.get("vehicle")),
                    "source": source, "seq": i}
            if kind == "truth" and source == "world":
                for v, x in zip(r.get("ids") or [], r.get("x") or []):
                    rows.append({**base, "vehicle_id": int(v), "k": r.get("k"), "x": x})
                continue
            body = {("msg_seq" if k == "seq" else k): v for k, v in r.items() if k != "kind"}
            rows.append({**base, **body})
    return rows


def _int(v) -> int | None:
    try:
        return int(v) if v is not None and not isinstance(v, bool) else None
    except (TypeError, ValueError):
        return None


def table(logs, kind: str):
    """The Arrow table of one log kind (see the module docstring). Raises KeyError for a kind the
    run never logged."""
    import pyarrow as pa

    rows = _rows(logs, kind)
    if not rows:
        raise KeyError(f"no {kind!r} records in this run (kinds: {', '.join(kinds(logs))})")
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    cols: dict[str, Any] = {}
    for k in keys:
        vals = [r.get(k) for r in rows]
        present = [v for v in vals if v is not None]
        if all(_is_num(v) for v in vals) or all(isinstance(v, str) for v in present):
            cols[k] = pa.array([_plain(v) for v in vals]) if k not in ("t_ns", "vehicle_id", "seq") \
                else pa.array(vals, pa.int64())
            continue
        if present and all(isinstance(v, (list, tuple)) for v in present):
            n = {len(v) for v in present}
            if len(n) == 1 and all(_is_num(e) for v in present for e in v):
                width = n.pop()
                for j in range(width):
                    cols[f"{k}_{j}"] = pa.array([_plain(v[j]) if v is not None else None for v in vals],
                                                pa.float64())
                continue
            try:
                cols[k] = pa.array([_deep(v) for v in vals])
                continue
            except (pa.ArrowInvalid, pa.ArrowTypeError, TypeError):
                pass
        cols[k] = pa.array([None if v is None else json.dumps(v, default=str) for v in vals], pa.string())
    return pa.table(cols)


def _deep(v):
    if isinstance(v, (list, tuple)):
        return [_deep(e) for e in v]
    return _plain(v)


def prepare_out(path: Path, force: bool) -> None:
    """Refuse an existing output unless ``force`` (then remove it)."""
    import shutil
    path = Path(path)
    if path.exists() or path.is_symlink():
        if not force:
            raise ExportError(f"{path}: exists (use --force to replace it)")
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink()


def write_parquet(records, out_dir: Path, *, force: bool = False) -> dict[str, Path]:
    """One ``<kind>.parquet`` per log kind in ``out_dir``, plus ``missing.txt`` when the run folder was
    incomplete. Returns kind -> file."""
    import pyarrow.parquet as pq

    out_dir = Path(out_dir)
    prepare_out(out_dir, force)
    out_dir.mkdir(parents=True)
    written = {}
    for kind in kinds(records.logs):
        p = out_dir / f"{kind}.parquet"
        pq.write_table(table(records.logs, kind), p)   # Parquet format 2.6 (pyarrow's default) keeps int64 ns
        written[kind] = p
    if records.missing:
        (out_dir / "missing.txt").write_text("\n".join(records.missing) + "\n")
    return written
