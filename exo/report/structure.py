"""The loop against the surface slope c: steady-state error and sensitivity to a sensor bias (spec ``[structure]``).

Why: in the SMC law (Eq 25 with Eq 20) the force estimate enters u and s only through (c - n3) F_hat, so at
c = n3 = beta (2 K_c + 2 C_t) / V0 the controller has no force feedback: it steers the force by its model alone.
The table shows what that does: a constant bias b on the measured force moves the true force by
-(feedback fraction) b; the column "bias pass-through" is mean(e with bias) - mean(e without), over -b: 1 for a
loop that follows its sensor (full force feedback), 0 for a loop that ignores it.

Spec: ``cases`` (names; or ``case``, one), ``controller``, ``settings`` (a comparison whose overrides the runs
start from), ``parameter`` (default "controller.c"), ``values``, ``bias = {"sensor.bias" = 50.0}`` (the biased
runs' overrides). One table per case (a case --quick leaves out is skipped).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from components.hydraulics import HYDRAULIC_PARAMETERS, coefficients
from cosim.core.errors import ConfigError, did_you_mean
from cosim.formats.load import load_scenario
from exo.report.runs import Job
from exo.report.spec import ReportSpec
from exo.report.tables import fmt, md_table, write_csv


def _cases(S: ReportSpec) -> list[dict]:
    """The structure's cases, checked (one table each)."""
    st = S.structure
    where = f"{S.path}: [structure]"
    for key in ("controller", "values", "bias"):
        if key not in st:
            raise ConfigError(f"{where} needs {key!r}")
    names = st.get("cases", [st["case"]] if "case" in st else None)
    if not names:
        raise ConfigError(f"{where} needs 'cases' (or 'case')")
    out = []
    for name in names:
        if name not in S._all_names:
            raise ConfigError(f"{where} cases: unknown case {name!r}{did_you_mean(name, S._all_names)}")
        case = S.case_by_name.get(name)
        if case is None:
            continue
        if st["controller"] not in case["scenarios"]:
            raise ConfigError(f"{where} controller: case {name!r} has no {st['controller']!r} scenario")
        out.append(case)
    return out


def structure_jobs(S: ReportSpec, base: dict[str, Any]) -> list[Job]:
    """Runs at every value of the parameter, without and with the bias; `base`: the settings' overrides."""
    if not S.structure:
        return []
    st = S.structure
    par = st.get("parameter", "controller.c")
    return [Job(("str", case["name"], i, biased), S.scenario(case, st["controller"]),
                {**base, par: float(v), **(st["bias"] if biased else {})}, S.stop)
            for case in _cases(S) for i, v in enumerate(st["values"]) for biased in (False, True)]


def n3_of(scenario: Path, component: str = "controller") -> float:
    """n3 of Eq 15 from the hydraulic parameters the scenario gives the controller (defaults: Table 1)."""
    given = load_scenario(scenario).components[component].parameters
    p = {name: float(given.get(name, default)) for name, default, _, _ in HYDRAULIC_PARAMETERS}
    return coefficients(p["beta"], p["A1"], p["A2"], p["V0"], p["K_q"], p["K_c"], p["C_t"], p["p_s"])[2]


def _mean_error(frame, err: dict, window: tuple[float, float]) -> float:
    if frame is None:
        return math.nan
    t = frame["time"].to_numpy()
    m = (t >= window[0] - 1e-9) & (t <= window[1] + 1e-9)
    return float(np.mean((frame[err["signal"]] - frame[err["minus"]]).to_numpy()[m]))


def structure_section(S: ReportSpec, results: dict, out_dir: Path) -> list[str]:
    """The tables (also structure.csv) and the words that say what c = n3 does."""
    if not S.structure:
        return []
    md: list[str] = []
    csv_rows: list[list[Any]] = []
    for case in _cases(S):
        rows, text = _case_table(S, case, results)
        md += text
        csv_rows += [[case["name"], *r] for r in rows]
    par = S.structure.get("parameter", "controller.c")
    (bias_name, bias), = S.structure["bias"].items()
    write_csv(out_dir / "structure.csv", ["case", par, f"{par} / n3", "max", "RMS", f"max, bias {bias:g}",
                                           f"RMS, bias {bias:g}", "bias pass-through"], csv_rows)
    return md


def _case_table(S: ReportSpec, case: dict, results: dict) -> tuple[list[list[float]], list[str]]:
    st = S.structure
    ekey = case.get("errors", list(S.errors))[0]
    err = S.errors[ekey]
    par = st.get("parameter", "controller.c")
    (bias_name, bias), = st["bias"].items()
    n3 = n3_of(S.scenario(case, st["controller"]))
    header = [par, f"{par} / n3", "max", "RMS", f"max, bias {bias:g}", f"RMS, bias {bias:g}", "bias pass-through"]
    rows, marks, notes = [], [], []
    for i, v in enumerate(st["values"]):
        o0, o1 = results.get(("str", case["name"], i, False)), results.get(("str", case["name"], i, True))
        m0 = o0.metrics.get(ekey, (math.nan,) * 2) if o0 else (math.nan,) * 2
        m1 = o1.metrics.get(ekey, (math.nan,) * 2) if o1 else (math.nan,) * 2
        shift = _mean_error(o1.frame if o1 else None, err, S.window) - _mean_error(o0.frame if o0 else None, err,
                                                                                   S.window)
        rows.append([float(v), float(v) / n3, *m0, *m1, -shift / bias if math.isfinite(shift) else math.nan])
        marks.append([bool(o and o.invalid) for o in (o0, o1)])
        notes += [f"† {par} = {v:g}{', bias' if b else ''}: {o.invalid}" for b, o in enumerate((o0, o1))
                  if o and o.invalid]
    ctrl = S.controllers[st["controller"]].get("label", st["controller"])
    return rows, [f"## Structure: the loop against c, {case.get('label', case['name'])} (n3 = {n3:.5g} 1/s)", "",
            f"In the SMC law (Eq 25 with Eq 20) the force estimate enters u and s only through (c - n3) F_hat, "
            f"with n3 = beta (2 K_c + 2 C_t) / V0 = {n3:.5g} 1/s for the controller's parameters. At c = n3 the "
            "controller has no force feedback: it drives the force by its model alone, so its error is small "
            "only while the plant is its model. Below: the "
            f"{ctrl} on {case.get('label', case['name'])} ({err.get('label', ekey)}, steady state) at several c, "
            f"without and with a constant bias of {bias:g} on `{bias_name}`. Bias pass-through = the shift of "
            f"the mean true error over -{bias:g}: 1 = the loop follows its sensor (full force feedback), "
            "0 = the sensor is ignored; far outside 0 .. 1, the loop ran away (a failed run shows 'diverged').", "",
            md_table(header, [[fmt(r[0], 5), fmt(r[1], 3), fmt(r[2]) + (" †" if mk[0] else ""), fmt(r[3]),
                               fmt(r[4]) + (" †" if mk[1] else "")] + [fmt(x) for x in r[5:]]
                              for r, mk in zip(rows, marks)]), ""] + [f"* {n}" for n in notes] + ([""] if notes else [])
