"""The report spec (TOML, see scenarios/paper_report.toml): read, checked, paths resolved, quick settings applied."""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from cosim.core.errors import ConfigError, did_you_mean
from cosim.core.tomlfile import read_toml


class ReportSpec:
    """The spec file, checked, with paths resolved and the quick settings applied."""

    def __init__(self, path: Path, quick: bool) -> None:
        d = read_toml(path, "report spec")
        self.path = path
        self.quick = quick
        self.base = path.parent
        self.raw = d
        self.title = d.get("title", "Report")
        self.notes = d.get("notes", "").strip()
        self.stop = float(d.get("stop", 1.0))
        self.window = tuple(float(x) for x in d.get("window", [0.0, self.stop]))
        self.workers = int(d.get("workers", 2))
        self.compiled = d.get("compiled_components", True)
        if not isinstance(self.compiled, bool):
            raise ConfigError(f"{path}: compiled_components must be true (the compiled components where they exist, "
                              f"the default) or false (the plain Python ones), not {self.compiled!r}")
        self.tuning: dict[str, Any] = dict(d.get("tuning", {}))
        self._all_names = [c.get("name") for c in d.get("cases", [])]
        if quick:
            self._apply_quick(d)
        # the tuning runs may be shorter than the report's (a robust study runs every point on several cases)
        self.tuning_stop = min(float(self.tuning.get("stop", self.stop)), self.stop)
        self.tuning_window = tuple(float(x) for x in self.tuning.get("window", self.window)) \
            if "stop" in self.tuning and not quick else self.window
        self.workers = max(1, min(self.workers, os.cpu_count() or 1))
        self.controllers: dict[str, dict] = d.get("controllers") or {}
        if len(self.controllers) < 1:
            raise ConfigError(f"{path}: needs [controllers.KEY] tables")
        self.errors: dict[str, dict] = d.get("errors") or {}
        for k, e in self.errors.items():
            if "signal" not in e or "minus" not in e:
                raise ConfigError(f"{path}: [errors.{k}] needs 'signal' and 'minus'")
        self.signals: dict[str, Any] = d.get("signals", {})
        self.cases: list[dict] = d.get("cases", [])
        for c in self.cases:
            for k in ("name", "scenarios"):
                if k not in c:
                    raise ConfigError(f"{path}: every [[cases]] needs {k!r}")
            for ctrl, scen in c["scenarios"].items():
                if ctrl not in self.controllers:
                    raise ConfigError(f"{path}: case {c['name']!r}: unknown controller {ctrl!r}")
                p = self.base / scen
                if not p.exists():
                    raise ConfigError(f"{path}: case {c['name']!r}: scenario {str(p)!r} not found")
            for e in c.get("errors", []):
                if e not in self.errors:
                    raise ConfigError(f"{path}: case {c['name']!r}: unknown error {e!r}")
        self.case_by_name = {c["name"]: c for c in self.cases}
        self.comparisons: list[dict] = d.get("comparisons", [])
        if any(c.get("tune") for c in self.comparisons):
            self._check_tuning()
        self.robustness: dict = d.get("robustness", {})
        self.structure: dict = d.get("structure", {})
        self.coupling: dict = d.get("coupling", {})
        self.validity: dict[str, tuple[float, float]] = {}
        for sig, r in d.get("validity", {}).get("ranges", {}).items():
            if not (isinstance(r, list) and len(r) == 2 and all(isinstance(x, (int, float)) for x in r)
                    and r[0] < r[1]):
                raise ConfigError(f"{path}: [validity] ranges {sig!r}: give [low, high] with low < high, not {r!r}")
            self.validity[sig] = (float(r[0]), float(r[1]))

    def _apply_quick(self, d: dict) -> None:
        """--quick: the [quick] table's shorter runs, smaller tuning budget and fewer cases and variations."""
        q = d.get("quick", {})
        self.stop = float(q.get("stop", self.stop))
        self.window = tuple(float(x) for x in q.get("window", self.window))
        for key in ("evaluations", "population"):
            if key in q:
                self.tuning[key] = q[key]
        if "seeds" in q:
            self.tuning["seeds"] = list(self.tuning.get("seeds", []))[: int(q["seeds"])]
        if "tuning_cases" in q and "cases" in self.tuning:
            self.tuning["cases"] = list(self.tuning["cases"])[: int(q["tuning_cases"])]
        if "cases" in q:
            keep = set(q["cases"])
            d["cases"] = [c for c in d.get("cases", []) if c.get("name") in keep]
            rob = dict(d.get("robustness", {}))
            rob["cases"] = [c for c in rob.get("cases", []) if c in keep]
            rob["variations"] = [{**v, "cases": [c for c in v["cases"] if c in keep]} if "cases" in v else v
                                 for v in rob.get("variations", [])]
            d["robustness"] = rob
        for key, table, field in (("structure_values", "structure", "values"),
                                  ("coupling_divisions", "coupling", "divisions"),
                                  ("robustness_settings", "robustness", "settings")):
            if key in q and table in d:
                d[table] = {**d[table], field: q[key]}
        if "variations" in q and "robustness" in d:
            rob = dict(d["robustness"])
            rob["variations"] = list(rob.get("variations", []))[: int(q["variations"])]
            d["robustness"] = rob

    def _check_tuning(self) -> None:
        t, where = self.tuning, f"{self.path}: [tuning]"
        for key in ("case", "objective", "variables"):
            if key not in t:
                raise ConfigError(f"{where} needs {key!r} (a comparison has tune = true)")
        if t["case"] not in self.case_by_name:
            raise ConfigError(f"{where} case: unknown case {t['case']!r}{did_you_mean(t['case'], self.case_by_name)}")
        for ctrl in t["variables"]:
            if ctrl not in self.controllers:
                raise ConfigError(f"{where} variables: unknown controller {ctrl!r}"
                                  f"{did_you_mean(ctrl, self.controllers)}")
        for name in t.get("noisy", []):
            if name not in self._all_names:
                raise ConfigError(f"{where} noisy: unknown case {name!r}{did_you_mean(name, self._all_names)}")
        if t.get("noisy") and ("seed_parameter" not in t or not t.get("seeds")):
            raise ConfigError(f"{where}: noisy cases need seed_parameter and seeds")

    def comparison_cases(self, comp: dict) -> list[dict]:
        """The cases a comparison runs: its own ``cases`` (names) or every case."""
        names = comp.get("cases")
        if names is None:
            return self.cases
        for n in names:
            if n not in self._all_names:
                raise ConfigError(f"{self.path}: comparison {comp['name']!r} cases: unknown case {n!r}"
                                  f"{did_you_mean(n, self._all_names)}")
        return [c for c in self.cases if c["name"] in names]

    def comparison_span(self, comp: dict) -> tuple[float, tuple[float, float]]:
        """(stop, window) of a comparison: its own ``stop`` and ``window`` (long runs), else the report's;
        --quick keeps the report's."""
        if self.quick or "stop" not in comp:
            return self.stop, self.window
        stop = float(comp["stop"])
        return stop, tuple(float(x) for x in comp.get("window", [stop - (self.window[1] - self.window[0]), stop]))

    def scenario(self, case: dict, ctrl: str) -> Path:
        return (self.base / case["scenarios"][ctrl]).resolve()
