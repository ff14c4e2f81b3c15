"""A sweep's results on disk: the append-only journal (runs.jsonl, one fsync per run) and the summary (one row
per case, replaced atomically)."""
from __future__ import annotations

import contextlib
import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cosim.core.errors import ConfigError

if TYPE_CHECKING:
    import pandas as pd

    from cosim.studies.planning import Plan


def read_journal(path: Path) -> dict[str, dict[str, Any]]:
    """The runs recorded in a journal, the last record of each run id winning."""
    done: dict[str, dict[str, Any]] = {}
    if not path.exists():
        return done
    with open(path, encoding="utf-8", errors="replace") as f:
        for line in f:
            line = line.strip()
            if not line:
                continue
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue   # a line cut short by an interruption
            if (isinstance(row, dict) and isinstance(row.get("run_id"), str) and isinstance(row.get("metrics"), dict)
                    and isinstance(row.get("status"), str)):
                done[row["run_id"]] = row
    return done


def open_journal(path: Path) -> Any:
    """The journal opened for appending, after cutting a last line left unfinished by a crash (so the next
    record starts on a line of its own)."""
    if path.exists():
        with open(path, "rb+") as f:
            data = f.read()
            if data and not data.endswith(b"\n"):
                f.truncate(data.rfind(b"\n") + 1)
    return open(path, "a", encoding="utf-8")


def append_row(journal: Any, row: dict[str, Any]) -> None:
    journal.write(json.dumps(row) + "\n")
    journal.flush()
    os.fsync(journal.fileno())     # on disk before the next run is reported: a power cut loses no finished run


def summary_frame(plan_: Plan, results: Mapping[str, dict[str, Any]], out_dir: Path | None):
    import pandas as pd

    rows = []
    for task in plan_.tasks:
        res = results.get(task.run_id)
        if res is None:
            continue
        row: dict[str, Any] = {"case": task.case, "run_id": task.run_id}
        row.update({p: task.parameters.get(p) for p in plan_.parameters})
        row.update({m: res["metrics"].get(m, math.nan) for m in plan_.metrics})
        row.update(status=res["status"], error=res.get("error", ""), wall_time=res.get("wall_time", math.nan),
                   worker=res.get("worker", ""))
        csv = res.get("csv")
        if csv is not None and out_dir is not None:
            try:
                csv = str(Path(csv).resolve().relative_to(out_dir.resolve()))
            except ValueError:
                pass
        row["csv"] = csv or ""
        row["fingerprint"] = res.get("fingerprint", "")
        rows.append(row)
    columns = ["case", "run_id", *plan_.parameters, *plan_.metrics, "status", "error", "wall_time", "worker", "csv",
               "fingerprint"]
    frame = pd.DataFrame(rows, columns=columns)
    for m in plan_.metrics:
        frame[m] = frame[m].astype(float)
    return frame.sort_values("case", kind="stable").reset_index(drop=True)


def _replace(target: Path, write: Any) -> None:
    """Write a file through a temporary one and a rename: readers and a crash see the old or the new file."""
    tmp = target.with_name(target.name + ".tmp")
    write(tmp)
    with open(tmp, "rb+") as f:
        os.fsync(f.fileno())
    tmp.replace(target)
    with contextlib.suppress(OSError):      # the rename itself on disk (POSIX; not possible on Windows)
        fd = os.open(target.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def write_summary(frame: Any, out_dir: Path, parquet: bool) -> None:
    _replace(out_dir / "summary.csv", lambda p: frame.to_csv(p, index=False))
    if parquet:
        try:
            _replace(out_dir / "summary.parquet", lambda p: frame.to_parquet(p, index=False))
        except ImportError as exc:
            raise ConfigError(f"parquet = true needs a Parquet engine: pip install pyarrow ({exc})") from None


def summary_columns_for_comparison(frame: pd.DataFrame) -> pd.DataFrame:
    """The summary without the columns that differ between identical sweeps (wall time, worker)."""
    return frame.drop(columns=[c for c in ("wall_time", "worker") if c in frame.columns])
