"""A built-in source component that plays a recorded time series (CSV or Parquet) into the system.

Each chosen column becomes a Real output. Between samples the value is held (``"hold"``, zero-order
hold) or interpolated linearly (``"linear"``). A time written twice is a step (as in FMPy's input
files): the first of the two rows holds until that time (the end of a linear segment), the second
from it on. With ``repeat`` the series repeats with the period
last time - first time: the last row closes the cycle and the next cycle starts at the first row's
value. Data times are simulation times in seconds.

The per-step cost is a comparison per passed sample and one multiply-add per output: the samples
live in plain float lists prepared once, an index advances with time and there is no search.
"""
from __future__ import annotations

import bisect
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Callable

from cosim.core.codegen import compile_function
from cosim.core.python_component import PythonComponent
from cosim.core.errors import ConfigError, did_you_mean, nearby_files
from cosim.core.files import special_file

INTERPOLATIONS = ("hold", "linear")


def read_table(path: Path, where: str):
    """The file `path` as a pandas DataFrame (CSV, or Parquet when pyarrow is installed)."""
    import pandas as pd

    if special_file(path):
        raise ConfigError(f"{where}: data file {str(path)!r} is {special_file(path)}, not a regular file")
    if not path.is_file():
        raise ConfigError(f"{where}: data file {str(path)!r} not found"
                          f"{nearby_files(path, ('.csv', '.parquet', '.pq', '.txt'))}")
    if path.suffix.lower() in (".parquet", ".pq"):
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise ConfigError(f"{where}: reading Parquet ({path.name}) needs pyarrow: pip install pyarrow; "
                              "or give the data as CSV") from None
        return pd.read_parquet(path)
    try:
        frame = pd.read_csv(path, comment="#", skipinitialspace=True)
    except Exception as exc:
        raise ConfigError(f"{where}: cannot read {str(path)!r} as CSV: {exc}") from None
    if len(frame.columns) == 1 and ";" in str(frame.columns[0]):
        raise ConfigError(f"{where}: {str(path)!r} is separated by ';' (its header reads {str(frame.columns[0])!r}); "
                          "a data file is comma-separated, with a decimal point: save it with ',' between the columns")
    return frame


class DataSource(PythonComponent):
    """Outputs columns of a recorded time series, held or linearly interpolated, optionally repeated.

    `source` is a CSV/Parquet file or a pandas DataFrame. `columns` lists the columns to play (each
    becomes an output of the same name) or maps output names to column names; default: every column
    but the time column. `units` maps output names to units.
    """

    can_get_set_state = True

    def __init__(self, name: str, source: str | Path | Any, columns: Sequence[str] | Mapping[str, str] | None = None,
                 time_column: str = "time", interpolation: str = "hold", repeat: bool = False,
                 units: Mapping[str, str] | None = None, where: str | None = None) -> None:
        super().__init__(name)
        where = where or f"data source {name!r}"
        self._where = where
        if interpolation not in INTERPOLATIONS:
            raise ConfigError(f"{where}: interpolation {interpolation!r} is not one of {INTERPOLATIONS}"
                              f"{did_you_mean(str(interpolation), INTERPOLATIONS)}")
        if not isinstance(repeat, bool):
            raise ConfigError(f"{where}: repeat must be true or false, not {repeat!r}")
        frame = read_table(Path(source), where) if isinstance(source, (str, Path)) else source
        self.source = str(source) if isinstance(source, (str, Path)) else "<DataFrame>"
        header = [str(c) for c in frame.columns]
        if time_column not in header:
            raise ConfigError(f"{where}: {self.source}: no time column {time_column!r}"
                              f"{did_you_mean(time_column, header)}; the columns are {header}"
                              " (name it with time_column = ...)")
        if columns is None:
            columns = [c for c in header if c != time_column]
        outputs = dict(columns) if isinstance(columns, Mapping) else {c: c for c in columns}
        if not outputs:
            raise ConfigError(f"{where}: {self.source} has no data column besides {time_column!r}")
        for out, col in outputs.items():
            if col not in header:
                raise ConfigError(f"{where}: {self.source}: no column {col!r}{did_you_mean(col, header)}; "
                                  f"the columns are {header}")
            if not str(out).isidentifier():
                raise ConfigError(f"{where}: column {col!r} cannot be an output name; name it with "
                                  f"columns = {{ y = {col!r} }}")
        units = dict(units or {})
        for out in units:
            if out not in outputs:
                raise ConfigError(f"{where}: units: no output {out!r}{did_you_mean(out, outputs)}")

        times = self._numbers(frame, time_column)
        if len(times) < 2:
            raise ConfigError(f"{where}: {self.source}: needs at least two rows, has {len(times)}")
        self._check_times(times, time_column, repeat)
        self.times = times
        self.t_first, self.t_last = times[0], times[-1]
        self.period = times[-1] - times[0]
        self.interpolation = interpolation
        self.repeat = repeat
        self._values: dict[str, list[float]] = {}
        self._slopes: dict[str, list[float]] = {}
        for out, col in outputs.items():
            y = self._numbers(frame, col)
            self._values[out] = y
            self._slopes[out] = ([(y[k + 1] - y[k]) / (times[k + 1] - times[k]) if times[k + 1] > times[k] else 0.0
                                  for k in range(len(y) - 1)] + [0.0]
                                 if interpolation == "linear" else [0.0] * len(y))
            self.declare(out, "output", y[0], unit=units.get(out, ""),
                         description=f"{col} from {Path(self.source).name} ({interpolation})")
        self._i = 0
        self._cycle = 0
        self._step = self._compile()

    def _check_times(self, times: list[float], column: str, repeat: bool) -> None:
        """Times never decrease; a time may appear twice (a step, the way FMPy's input files write one: the first
        row holds until that time, the second from it on), not three times, and not where no row comes before it
        (the first time) or, with repeat, where the next cycle starts (the last time)."""
        where = f"{self._where}: {self.source}"
        for k in range(1, len(times)):
            if times[k] < times[k - 1]:
                raise ConfigError(f"{where}: time must not decrease: row {k + 1} ({column} = {times[k]!r}) comes "
                                  f"before row {k} ({times[k - 1]!r})")
            if times[k] != times[k - 1]:
                continue
            if k >= 2 and times[k - 2] == times[k]:
                raise ConfigError(f"{where}: rows {k - 1}, {k} and {k + 1} all have {column} = {times[k]!r}; a time "
                                  "may appear twice (a step: the first row holds until that time, the second from "
                                  "it on), not three times")
            if k == 1:
                raise ConfigError(f"{where}: rows 1 and 2 both have the first {column} = {times[k]!r}; a repeated "
                                  "time is a step from the row before it, and no row comes before the first")
            if repeat and k == len(times) - 1:
                raise ConfigError(f"{where}: rows {k} and {k + 1} both have the last {column} = {times[k]!r}; with "
                                  "repeat = true the next cycle starts there at the first row's value, so row "
                                  f"{k + 1} would never play: drop it or set repeat = false")

    def _numbers(self, frame: Any, column: str) -> list[float]:
        import pandas as pd

        values = pd.to_numeric(frame[column], errors="coerce")
        bad = [k for k, v in enumerate(values) if not math.isfinite(v)]
        if bad:
            k = bad[0]
            raise ConfigError(f"{self._where}: {self.source}: column {column!r}, row {k + 1}: "
                              f"{frame[column].iloc[k]!r} is not a finite number")
        return [float(v) for v in values]

    # evaluation ------------------------------------------------------------------------------------
    def _compile(self) -> Callable[[float, float], None]:
        """The per-step function: advance the index to the end of the step, then set each output."""
        env: dict[str, Any] = {"c": self, "ts": self.times, "tn": self.times[1:] + [math.inf],
                               "P": self.period, "last": len(self.times) - 1}
        body = ["tau = t + h - c._cycle * P" if self.repeat else "tau = t + h", "i = c._i",
                "while tau >= tn[i]:", "    i += 1"]
        if self.repeat:
            body += ["    if i == last:", "        i = 0", "        c._cycle += 1", "        tau -= P"]
        else:
            body += ["while i and tau < ts[i]:", "    i -= 1"]
        body += ["c._i = i", "d = tau - ts[i]"]
        for k, out in enumerate(self._values):
            env[f"y{k}"], env[f"s{k}"] = self._values[out], self._slopes[out]
            body.append(f"c.{out} = y{k}[i] + s{k}[i] * d" if self.interpolation == "linear" else f"c.{out} = y{k}[i]")
        return compile_function("step", ["t", "h"], body, env, filename=f"<cosim-source-{self.name}>")

    def _locate(self, t: float) -> tuple[int, int, float]:
        """Sample index, cycle and time within the cycle for time `t` (a search: for initialisation only)."""
        cycle = math.floor((t - self.t_first) / self.period) if self.repeat else 0
        tau = t - cycle * self.period
        i = min(max(bisect.bisect_right(self.times, tau) - 1, 0), len(self.times) - 1)
        if self.repeat and i == len(self.times) - 1:
            i, cycle, tau = 0, cycle + 1, tau - self.period
        return i, cycle, tau

    def value_at(self, t: float) -> dict[str, float]:
        """The outputs at time `t`."""
        i, _, tau = self._locate(t)
        d = tau - self.times[i]
        return {out: y[i] + self._slopes[out][i] * d for out, y in self._values.items()}

    # lifecycle -------------------------------------------------------------------------------------
    def setup(self, start_time: float, stop_time: float | None = None) -> None:
        span = max(abs(self.t_first), abs(self.t_last), 1.0) * 1e-12
        if start_time < self.t_first - span:
            raise ConfigError(f"{self._where}: {self.source} starts at t = {self.t_first:g} s, after the run's start "
                              f"({start_time:g} s); the data must cover the whole run")
        if not self.repeat and (stop_time is None or stop_time > self.t_last + span):
            until = "has no stop time" if stop_time is None else f"goes to {stop_time:g} s"
            raise ConfigError(f"{self._where}: {self.source} ends at t = {self.t_last:g} s but the run {until}; "
                              "set repeat = true to play it periodically, or stop the run earlier")
        self._start = start_time

    def exit_initialization(self) -> None:
        t = getattr(self, "_start", self.t_first)
        self._i, self._cycle, _ = self._locate(t)
        for out, value in self.value_at(t).items():
            setattr(self, out, value)

    def do_step(self, t: float, h: float) -> None:
        self._step(t, h)

    def stepper(self) -> Callable[[float, float], None]:
        return self._step

    def get_state(self) -> Any:
        return (self._i, self._cycle, {out: getattr(self, out) for out in self._values})

    def set_state(self, state: Any) -> None:
        self._i, self._cycle, values = state
        for out, value in values.items():
            setattr(self, out, value)
