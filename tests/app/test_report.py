"""exo.report on a tiny spec: tables, CSVs and figures are written, tuning studies run, their parameters reproduce."""
import csv
import os
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from exo.report import make_report
from paths import ROOT

SCEN = ROOT / "scenarios"


def _spec(tmp_path: Path) -> Path:
    s = f'''
title = "tiny"
stop = 0.3
window = [0.2, 0.3]
workers = 2
[controllers.smc]
label = "SMC"
[controllers.rbf]
label = "RBF-SMC"
gain = "controller.K"
[signals]
reference = "reference.F_d"
actual = "sensor.F_L_sample"
control = "controller.u"
[errors.load]
label = "F_L - F_d"
signal = "sensor.F_L_sample"
minus = "reference.F_d"
[[cases]]
name = "p2"
label = "2 Hz"
scenarios = {{ smc = "{SCEN / 'paper_smc_2hz.toml'}", rbf = "{SCEN / 'paper_rbf_2hz.toml'}" }}
errors = ["load"]
paper = {{ load = {{ smc = 3.2, rbf = 1.6, reduction = 50.0 }} }}
figures = true
[[comparisons]]
name = "op"
label = "operating point"
overrides.smc = {{ "controller.K" = 5.0e6 }}
overrides.rbf = {{ "controller.bias" = 5.0e6 }}
[[comparisons]]
name = "tuned"
tune = true
figures = false
[tuning]
case = "p2"
objective = "e_rms + 0.0 * (u_rms + u_peak + u_tv + e_max)"
evaluations = 10
population = 5
seed = 1
seed_parameter = "sensor.seed"
seeds = [0, 1]
noisy = ["p2"]
[tuning.variables.smc]
"controller.K" = {{ low = 1.0e5, high = 5.0e6, scale = "log" }}
"controller.use_acceleration" = {{ low = 0.0, high = 1.0, integer = true }}
[tuning.variables.rbf]
"controller.eta" = {{ low = 1.0, high = 1.0e3, scale = "log" }}
"controller.n_nodes" = {{ low = 1, high = 5, integer = true }}
[robustness]
settings = "op"
cases = ["p2"]
variations = [{{ label = "K_q +20 %", scale = {{ "plant.K_q" = 1.2 }} }}]
'''
    p = tmp_path / "spec.toml"
    p.write_text(s)
    return p


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("report")
    return make_report(_spec(tmp), tmp / "out")


def test_report_writes_tables_figures_and_runs(report):
    md, out = report, report.parent
    text = md.read_text()
    assert "operating point" in text and "Tuned parameters" in text and "Robustness" in text
    assert (out / "fig_op_p2_smc.png").stat().st_size > 1000
    assert (out / "fig_op_p2_rbf_gain.png").exists()
    assert not (out / "fig_tuned_p2_smc.png").exists()
    assert (out / "fig_tuning_convergence.png").stat().st_size > 1000
    rows = list(csv.reader(open(out / "comparison.csv")))
    assert rows[0][:3] == ["comparison", "case", "error"]
    assert len(rows) == 3
    smc_max = float(rows[1][3])
    assert 0.0 < smc_max < 20.0
    # the same budget for both studies; the scenario's own point (K = 5e6) is evaluated first and the low gain
    # K = 1e5 cannot finish the reaching phase in 0.2 s, so the tuned SMC is at least as good as K = 5e6
    hist = {c: pd.read_csv(out / "tuning" / c / "history.csv") for c in ("smc", "rbf")}
    assert len(hist["smc"]) == len(hist["rbf"]) == 10
    assert hist["smc"]["controller.K"].iloc[0] == pytest.approx(5.0e6, rel=1e-12)
    assert hist["smc"]["best"].iloc[-1] <= hist["smc"]["objective"].iloc[0]
    assert hist["smc"]["objective"].max() > 5 * hist["smc"]["best"].iloc[-1]
    tuned = pd.read_csv(out / "tuned.csv")
    assert list(tuned["controller"]) == ["smc", "rbf"] and (tuned["runs"] == 2).all()
    smc = tuned[tuned["controller"] == "smc"].iloc[0]
    assert smc["rms_mean"] == hist["smc"]["best"].iloc[-1] and smc["rms_std"] == 0.0   # ideal sensor: seeds agree
    assert len(list((out / "runs").glob("*.csv"))) == 2 * 2 + 2
    rob = list(csv.reader(open(out / "robustness.csv")))
    assert len(rob) == 2 and rob[1][2] == "K_q +20 %"


def test_tuned_parameters_reproduce_with_cosim_run(report, tmp_path):
    """The printed `cosim run --set ...` line, run on its own, gives the reported steady-state RMS error."""
    out, text = report.parent, report.read_text()
    tuned = pd.read_csv(out / "tuned.csv").set_index("controller")
    lines = [ln for ln in text.splitlines() if ln.startswith("cosim run ")]
    assert len(lines) == 2
    for line, ctrl in zip(lines, ("smc", "rbf")):
        args = shlex.split(line)
        csv_path = tmp_path / f"{ctrl}.csv"
        args[args.index("-o") + 1] = str(csv_path)
        proc = subprocess.run([sys.executable, "-m", "cosim.cli", *args[1:], "--quiet"], capture_output=True,
                              text=True, cwd=os.getcwd())
        assert proc.returncode == 0, proc.stderr
        df = pd.read_csv(csv_path)
        m = (df["time"] >= 0.2 - 1e-9) & (df["time"] <= 0.3 + 1e-9)
        e = (df["sensor.F_L_sample"] - df["reference.F_d"])[m].to_numpy()
        assert np.sqrt(np.mean(e * e)) == pytest.approx(tuned.loc[ctrl, "rms_mean"], rel=1e-8)


def test_the_report_runs_the_compiled_components_which_agree_with_the_plain_ones_within_their_tolerance():
    """The spec's compiled_components (default true) picks the compiled variant of every component that has one;
    one case (the rig: noise, quantisation, pure sgn switching, where the last bit of a sum grows to the error's
    size) run both ways gives every recorded signal byte for byte (the compiled components' own tolerance,
    docs/model.md, is 0) and so the same error metrics."""
    from cosim.formats.load import load_scenario
    from exo.report.runs import Job, run_all
    from exo.report.spec import ReportSpec

    S = ReportSpec(SCEN / "paper_report.toml", quick=True)
    assert S.compiled is True
    case = S.case_by_name["rig_10hz"]            # friction, noise, 16-bit A/D, the RBF-SMC
    job = Job(("cmp", "operating_point", "rig_10hz", "rbf"), S.scenario(case, "rbf"),
              {"controller.c": 2000.0, "controller.bias": 5.0e6}, 1.0, window=(0.5, 1.0))
    runs = {c: run_all([job], S.errors, S.window, 1, S.validity, compiled=c)[job.key] for c in (True, False)}
    for c in (True, False):
        classes = {n: s.cls for n, s in load_scenario(job.scenario, compiled=c).components.items() if s.cls}
        assert (".compiled." in classes["controller"]) is c and (".compiled." in classes["observer"]) is c
        assert runs[c].error is None and set(runs[c].metrics) == {"delivered", "load", "sensor"}
    fast, plain = runs[True].frame, runs[False].frame
    assert list(fast.columns) == list(plain.columns) and len(fast) == len(plain) == 1001
    for col in plain.columns:
        assert plain[col].to_numpy().tobytes() == fast[col].to_numpy().tobytes(), col
    assert runs[True].metrics == runs[False].metrics
    assert all(0.0 < e_rms < e_max for e_max, e_rms in runs[True].metrics.values())


def test_the_runs_without_tuned_parameters_start_before_tuning_and_the_report_is_the_same_serial(report, tmp_path,
                                                                                                 monkeypatch):
    """The comparison and robustness runs that do not need the tuned parameters are submitted before the tuning
    studies start (with workers = 1 they run at submit, so their CSVs are there when tuning begins), the tuned
    ones after; the report on one process equals the one on two (every table, CSV and figure, byte for byte)."""
    import exo.report as rep

    seen = []
    tune = rep.tune

    def spy(S, ctrl, out_dir, scheduler=None):
        seen.append(sorted(p.name for p in (out_dir / "runs").glob("*.csv")))
        return tune(S, ctrl, out_dir, scheduler)

    monkeypatch.setattr(rep, "tune", spy)
    spec = tmp_path / "serial.toml"
    spec.write_text(_spec(tmp_path).read_text().replace("workers = 2", "workers = 1"))
    serial = make_report(spec, tmp_path / "out").parent
    assert seen[0] == ["op_p2_0_rbf.csv", "op_p2_0_smc.csv", "op_p2_rbf.csv", "op_p2_smc.csv"]
    parallel = report.parent
    names = sorted(str(p.relative_to(parallel)) for p in parallel.rglob("*") if p.is_file()
                   and p.name not in ("summary.csv", "runs.jsonl"))     # those two hold wall times and workers
    assert names == sorted(str(p.relative_to(serial)) for p in serial.rglob("*") if p.is_file()
                           and p.name not in ("summary.csv", "runs.jsonl"))
    assert "runs/tuned_p2_smc.csv" in names and "fig_op_p2_rbf_gain.png" in names
    for name in names:
        assert (serial / name).read_bytes() == (parallel / name).read_bytes(), name


def test_runs_with_the_same_inputs_run_once_and_each_job_gets_its_window_and_csv(tmp_path):
    """A comparison run is also the robustness table's nominal run and the coupling table's exchange-once run:
    one run (one reset of the kept system), each job's metrics over its own window and its own CSV (the same
    bytes); a job with other parameters is a run of its own."""
    from cosim.studies.worker import clear_cache, run_kept, worker_stats
    from exo.report.runs import Job, run_all

    scen = (SCEN / "paper_smc_2hz.toml").resolve()
    errors = {"load": {"signal": "sensor.F_L_sample", "minus": "reference.F_d"}}
    ov = {"controller.K": 5.0e6}
    jobs = [Job(("cmp", "a"), scen, dict(ov), 0.3, csv=tmp_path / "a.csv"),
            Job(("rob", "b"), scen, dict(ov), 0.3, keep=False, csv=tmp_path / "b.csv", window=(0.25, 0.3)),
            Job(("cpl", "c"), scen, dict(ov), 0.3, keep=False, exchange=(1, ("plant", "shank"))),
            Job(("cmp", "d"), scen, {"controller.K": 4.0e6}, 0.3)]
    clear_cache()
    resets = worker_stats()["resets"]
    out = run_all(jobs, errors, (0.2, 0.3), 1, compiled=True)
    assert worker_stats()["resets"] - resets == 2     # four jobs, two runs
    assert list(out) == [j.key for j in jobs]
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()
    df = run_kept(scen, ov, 0.3, True)
    t = df["time"].to_numpy()
    e = (df["sensor.F_L_sample"] - df["reference.F_d"]).to_numpy()
    for key, (lo, hi) in ((("cmp", "a"), (0.2, 0.3)), (("rob", "b"), (0.25, 0.3)), (("cpl", "c"), (0.2, 0.3))):
        m = e[(t >= lo - 1e-9) & (t <= hi + 1e-9)]
        assert out[key].metrics["load"] == pytest.approx((np.max(np.abs(m)), np.sqrt(np.mean(m * m))), rel=1e-12)
    assert out[("cmp", "a")].frame is not None and out[("rob", "b")].frame is None
    assert out[("cmp", "d")].metrics["load"] != out[("cmp", "a")].metrics["load"]
