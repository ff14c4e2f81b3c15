"""Formatting for the report: numbers, reductions, Markdown and CSV tables, metric expressions."""
from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np

from exo.report.spec import ReportSpec


def fmt(x: float | None, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return ""
    if isinstance(x, float) and math.isinf(x):
        return "diverged"
    return f"{x:.{digits}g}"


def reduction(base: float, other: float) -> float:
    if not (math.isfinite(base) and math.isfinite(other)) or base == 0.0:
        return math.nan
    return 100.0 * (1.0 - other / base)


def md_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def write_csv(path: Path, header: list[str], rows: list[list[Any]]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)


def spread(values: Any) -> tuple[float, float, float, float, int]:
    """(mean, std, min, max, n) of the finite values."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return (math.nan, math.nan, math.nan, math.nan, 0)
    return (float(v.mean()), float(v.std()), float(v.min()), float(v.max()), int(v.size))


def pm(mean: float, std: float, n: int) -> str:
    return fmt(mean) if n <= 1 else f"{fmt(mean)} ± {fmt(std, 2)}"


def error_expr(S: ReportSpec, ekey: str) -> str:
    e = S.errors[ekey]
    return f"col({e['signal']!r}) - col({e['minus']!r})"


def effort_metrics(S: ReportSpec) -> dict[str, str]:
    """Effort and chattering of the control signal (times control_scale): RMS, peak, total variation per second."""
    u, k = f"col({S.signals.get('control', 'controller.u')!r})", float(S.signals.get("control_scale", 1.0))
    return {"u_rms": f"{k!r} * rms({u})", "u_peak": f"{k!r} * max(abs({u}))",
            "u_tv": f"{k!r} * sum(abs(diff({u}))) / ptp(time)"}
