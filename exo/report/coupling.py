"""The coupling error of the plant pair (spec ``[coupling]``): the same runs with the plant FMUs exchanging at the
controller's 1 ms, at 0.1 ms and at a fine reference step, the discrete-time components keeping their 1 kHz.

Why: the plant pair (valve-cylinder and shank) is a stiff mechanical-hydraulic loop cut in two; exchanged once per
controller period its coupling error is part of every error the report prints, and an optimiser can tune against
it. The table states how much of each error it is.

Spec: ``cases`` (names), ``settings`` (comparisons whose parameters the runs use), ``plant`` (the components that
exchange faster, default ["plant", "shank"]), ``divisions`` (the exchanges per controller step, the first the
report's own, the last the reference; default [1, 10, 100]).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from exo.report.runs import Job
from exo.report.spec import ReportSpec
from exo.report.tables import fmt, md_table, write_csv


def _divisions(S: ReportSpec) -> list[int]:
    return [int(n) for n in S.coupling.get("divisions", [1, 10, 100])]


def coupling_jobs(S: ReportSpec, overrides_of: Any) -> list[Job]:
    """overrides_of(comparison name, controller) -> the parameters of that setting."""
    c = S.coupling
    fast = tuple(c.get("plant", ["plant", "shank"]))
    jobs = []
    for sname in c.get("settings", []):
        for cname in c.get("cases", []):
            case = S.case_by_name.get(cname)
            if case is None:
                continue                       # a case --quick leaves out
            for ctrl in case["scenarios"]:
                jobs += [Job(("cpl", sname, cname, ctrl, n), S.scenario(case, ctrl), overrides_of(sname, ctrl),
                             S.stop, keep=False, exchange=(n, fast)) for n in _divisions(S)]
    return jobs


def coupling_section(S: ReportSpec, results: dict, out_dir: Path) -> list[str]:
    if not S.coupling:
        return []
    c, div = S.coupling, _divisions(S)
    header = ["settings", "case", "controller"] + [f"RMS, plant at 1/{n} step" for n in div] \
        + [f"coupling error of 1/{n} %" for n in div[:-1]]
    rows, shown, notes = [], [], []
    for sname in c.get("settings", []):
        for cname in c.get("cases", []):
            case = S.case_by_name.get(cname)
            if case is None:
                continue
            ekey = case.get("errors", list(S.errors))[0]
            for ctrl in case["scenarios"]:
                runs = [results.get(("cpl", sname, cname, ctrl, n)) for n in div]
                rms = [o.metrics.get(ekey, (math.nan, math.nan))[1] if o else math.nan for o in runs]
                ref = rms[-1]
                row = [sname, case.get("label", cname), S.controllers[ctrl].get("label", ctrl), *rms]
                row += [100.0 * abs(r - ref) / ref if ref else math.nan for r in rms[:-1]]
                rows.append(row)
                shown.append(row[:3] + [fmt(x) + (" †" if k < len(runs) and runs[k] and runs[k].invalid else "")
                                        for k, x in enumerate(row[3:])])
                notes += [f"† {sname}, {row[1]}, {row[2]}, plant at 1/{n} step: {o.invalid}"
                          for n, o in zip(div, runs) if o and o.invalid]
    write_csv(out_dir / "coupling.csv", header, rows)
    return ["## Coupling error of the plant pair", "",
            f"The plant FMUs (`{'`, `'.join(c.get('plant', ['plant', 'shank']))}`) exchange once per controller "
            "step in every other table (1 ms, the paper's sampling). Here the same runs with them exchanging "
            f"{', '.join(str(n) for n in div[1:])} times per step (the controller, sensor and reference still at "
            f"1 kHz); the last is the reference. Coupling error = |RMS - reference RMS| / reference RMS of the "
            "case's first error.", "",
            md_table(header, shown), ""] + [f"* {n}" for n in notes] + ([""] if notes else [])
