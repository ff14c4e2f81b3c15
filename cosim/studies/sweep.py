"""Parameter sweeps and Monte Carlo studies over a scenario: design, parallel runs, metrics, resumable summary.

A sweep names a base scenario and a design: a full grid, explicit cases and random samples (the design is
the Cartesian product of the blocks given, so a grid of gains times 20 random noise seeds is one sweep),
plus fixed parameters and metrics computed per run. Runs go to the calling process (``workers=1``), a pool
of local processes (``workers=N``) or a Dask cluster (``scheduler="tcp://..."``); each process loads its
own FMUs and reuses them from run to run (cosim.studies.worker).

With an output folder every finished run is appended to ``runs.jsonl`` at once, and ``summary.csv``
(optionally ``summary.parquet``) holds one row per case, sorted by case. Running the same sweep again
skips every case whose run id (a hash of the scenario file, the case's parameters and the metrics) is
already there, so an interrupted sweep resumes where it stopped. Each run also carries a fingerprint (a hash of
the resolved scenario, the FMU files, the Python component sources and the package version): a finished run
whose fingerprint no longer matches is stale and runs again (``keep_stale`` keeps it). The journal is append-only
with an fsync per record and the summary is replaced atomically, so a machine that dies mid-sweep loses nothing.

Sweep file (TOML), paths relative to it::

    scenario = "paper_smc_2hz.toml"
    stop_time = 2.0                      # optional: shorter runs than the scenario's
    output = "../results/sweep_smc_gains"
    per_run_csv = "none"                 # "none", "all" or "failed"
    timeout = 60.0                       # optional: wall-clock limit of each run, s

    [grid]
    "controller.c" = [1000.0, 2000.0, 4000.0]
    "controller.K" = { geomspace = [1e6, 1e7, 3] }

    [random]
    samples = 10
    seed = 1
    [random.parameters]
    "sensor.seed" = { distribution = "integers", low = 0, high = 1000000 }

    [fixed]
    "sensor.noise_std" = 3.0

    [metrics]
    window = [1.0, 2.0]
    e_max = "max(abs(controller.e))"
    e_rms = { expr = "rms(col('sensor.F_L_sample') - col('reference.F_d'))", window = [1.5, 2.0] }
"""
from __future__ import annotations

import dataclasses
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cosim.core.errors import ConfigError
from cosim.studies.backends import WorkerStartError, dask_client, dask_runs, local_runs, serial_runs, shutdown_workers
from cosim.studies.design import (Distribution, Sweep, check_timeout, choice, integers, load_sweep, log_uniform, normal,
                                  uniform)
from cosim.studies.metrics import Metric
from cosim.studies.planning import Plan, clear_cache, plan
from cosim.studies.results import (append_row, open_journal, read_journal, summary_frame, write_summary,
                                   summary_columns_for_comparison)
from cosim.studies.worker import worker_stats

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.axes import Axes

__all__ = ["Sweep", "Distribution", "Metric", "Plan", "load_sweep", "plan", "run_sweep", "plot_sweep", "uniform",
           "normal", "log_uniform", "integers", "choice", "clear_cache", "worker_stats", "shutdown_workers",
           "summary_columns_for_comparison", "WorkerStartError"]


def run_sweep(sweep: Sweep | str | Path, out_dir: str | Path | None = None, workers: int = 1,
              scheduler: Any = None, progress: bool = False, retry_failed: bool = False,
              timeout: float | None = None, keep_stale: bool = False) -> pd.DataFrame:
    """Run every case of a sweep (or sweep file) not already finished in `out_dir`; return the summary.

    Parameters
    ----------
    sweep: a loaded Sweep, or the path of a sweep file (TOML).
    out_dir: the folder of the journal, the per-run CSVs and the summary (default: the sweep file's `out_dir`).
    workers: 1 runs in this process; N > 1 on N local worker processes (kept for later sweeps).
    scheduler: a Dask scheduler address ('tcp://host:8786') or a distributed.Client; overrides workers.
    progress: show a progress bar.
    retry_failed: run the cases the journal records as failed again (by default they are kept as they are).
    timeout: wall-clock limit of each run in s (overrides the sweep's `timeout`); runs with a limit go to
        worker processes (even with workers=1), so that one that never returns can be stopped.
    keep_stale: accept finished runs whose fingerprint no longer matches (by default they run again).

    Returns
    -------
    The summary (pandas DataFrame, one row per case, sorted by case): the case index, run id, the varied
    parameters, the metrics, status ('ok', 'failed' or 'timeout'), error, wall_time (s), worker, the per-run
    CSV and the run's fingerprint; ``summary.attrs["stale"]`` counts the stale runs that ran again, and
    ``summary.attrs["tracebacks"]`` maps the case of each failed run to the traceback its worker sent.
    """
    if not isinstance(sweep, Sweep):
        sweep = load_sweep(sweep)
    if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
        raise ConfigError(f"workers must be a whole number >= 1, not {workers!r}")
    if timeout is not None:
        sweep = dataclasses.replace(sweep, timeout=check_timeout(timeout, "--timeout"))
    client, own_client = dask_client(scheduler) if scheduler is not None else (None, False)
    try:
        return _run(sweep, sweep.out_dir(out_dir), workers, client, progress, retry_failed, keep_stale)
    finally:
        if own_client:
            client.close()


def _finished(folder: Path | None, fingerprints: dict[str, str], retry_failed: bool,
              keep_stale: bool) -> tuple[dict[str, dict[str, Any]], list[str]]:
    """The runs of this plan the journal in `folder` already holds (to skip), and the run ids of the stale ones."""
    if folder is None:
        return {}, []
    folder.mkdir(parents=True, exist_ok=True)
    results = {k: v for k, v in read_journal(folder / "runs.jsonl").items() if k in fingerprints}
    if retry_failed:
        results = {k: v for k, v in results.items() if v["status"] == "ok"}
    stale = [k for k, v in results.items() if v.get("fingerprint") != fingerprints[k]]
    if not keep_stale:
        for k in stale:
            del results[k]
    return results, stale


def _run(sweep: Sweep, folder: Path | None, workers: int, client: Any, progress: bool, retry_failed: bool,
         keep_stale: bool) -> pd.DataFrame:
    the_plan = plan(sweep, folder)
    fingerprints = {t.run_id: t.fingerprint for t in the_plan.tasks}
    results, stale = _finished(folder, fingerprints, retry_failed, keep_stale)
    journal = None
    todo = [t for t in the_plan.tasks if t.run_id not in results]
    if stale and (progress or not keep_stale):
        print(f"{sweep.where}: {len(stale)} finished run{'s are' if len(stale) > 1 else ' is'} stale (the scenario, a "
              f"component config, an FMU, a Python component or the package changed since); "
              + ("keeping them (--keep-stale)" if keep_stale else "running them again (--keep-stale keeps them)"),
              file=sys.stderr)
    if progress and results:
        print(f"{sweep.where}: {len(the_plan.tasks) - len(todo)} of {len(the_plan.tasks)} runs already finished "
              f"in {folder}; running {len(todo)}", file=sys.stderr)
    if client is not None:
        stream = dask_runs(todo, client)
    elif todo and (workers > 1 and len(todo) > 1 or sweep.timeout is not None):
        stream = local_runs(todo, workers)
    else:
        stream = serial_runs(todo)
    bar = None
    if progress and todo:
        from tqdm import tqdm
        bar = tqdm(total=len(todo), unit="run", desc="sweep", mininterval=0.5, dynamic_ncols=True)
    failed = 0
    try:
        if folder is not None:
            journal = open_journal(folder / "runs.jsonl")
        for row in stream:
            row["fingerprint"] = fingerprints[row["run_id"]]
            results[row["run_id"]] = row
            if journal is not None:
                append_row(journal, row)
            failed += row["status"] != "ok"
            if bar is not None:
                bar.set_postfix_str(f"failed {failed}", refresh=False)
                bar.update(1)
    finally:
        if hasattr(stream, "close"):
            stream.close()
        if bar is not None:
            bar.close()
        if journal is not None:
            journal.close()
        frame = summary_frame(the_plan, results, folder)
        if folder is not None:
            write_summary(frame, folder, sweep.parquet)
    frame.attrs["stale"] = 0 if keep_stale else len(stale)
    frame.attrs["tracebacks"] = {row["case"]: row["traceback"] for row in results.values() if row.get("traceback")}
    return frame


def plot_sweep(summary: Any, metric: str, x: str, y: str | None = None, output: str | Path | None = None,
               ax: Axes | None = None, units: Mapping[str, str] | str | Path | None = None) -> Axes:
    """Metric against one parameter (a line per value of `y`, or a heat map for two with `y`); returns the axes.

    Runs that share the plotted parameters (Monte Carlo samples) are averaged; failed runs are left out. `units`:
    names to units ({"e_rms": "N"}), or the sweep's scenario file for the parameters' units.
    """
    from cosim.studies.plots import plot_summary

    return plot_summary(summary, metric, x, y, output=output, ax=ax, units=units)
