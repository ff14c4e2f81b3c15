"""Sweeps: designs, metrics against closed forms, resume, failures, local processes = Dask, FMU reuse, bad input."""
from __future__ import annotations

import json
import math
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cosim.cli import main
from cosim.core.errors import ConfigError
from cosim.studies.metrics import Metric, compile_metric
from cosim.studies.sweep import (Sweep, choice, integers, load_sweep, log_uniform, normal, plan, plot_sweep, run_sweep,
                         shutdown_workers, summary_columns_for_comparison, uniform, worker_stats)
from paths import ROOT, TESTS

DATA = TESTS / "sweep_data"
LAG = DATA / "lag.toml"


@pytest.fixture(scope="module", autouse=True)
def _stop_worker_pools():
    yield
    shutdown_workers()


def lag_end(K: float, T: float, value: float = 2.0, t: float = 1.0) -> float:
    return K * value * (1.0 - math.exp(-t / T))


def test_grid_design_is_the_full_product_first_axis_slowest():
    sw = Sweep(LAG, grid={"lag.K": [1.0, 2.0], "lag.T": {"linspace": [0.1, 0.3, 3]}},
               cases=[{"src.value": 1.0}, {"src.value": 3.0}])
    design = sw.design()
    assert len(design) == 2 * 3 * 2
    assert design[0] == {"lag.K": 1.0, "lag.T": 0.1, "src.value": 1.0}
    assert design[1] == {"lag.K": 1.0, "lag.T": 0.1, "src.value": 3.0}
    assert design[-1] == {"lag.K": 2.0, "lag.T": 0.3, "src.value": 3.0}
    assert [d["lag.T"] for d in design[:6:2]] == pytest.approx([0.1, 0.2, 0.3])
    assert sw.parameter_names == ["lag.K", "lag.T", "src.value"]
    assert Sweep(LAG, grid={"lag.T": {"geomspace": [0.01, 1.0, 3]}}).design() == [
        {"lag.T": pytest.approx(0.01)}, {"lag.T": pytest.approx(0.1)}, {"lag.T": pytest.approx(1.0)}]


def test_random_design_is_seeded_and_drawn_in_declaration_order():
    dists = {"lag.K": uniform(1.0, 3.0), "lag.T": log_uniform(0.01, 1.0), "src.value": normal(2.0, 0.5),
             "lag.y0": integers(0, 10), "src.y": choice([5.0, 7.0])}
    sw = Sweep(LAG, random=dists, samples=4000, seed=7)
    design = sw.design()
    assert design == Sweep(LAG, random=dists, samples=4000, seed=7).design()
    rng = np.random.default_rng(7)
    np.testing.assert_array_equal([d["lag.K"] for d in design], rng.uniform(1.0, 3.0, 4000))
    np.testing.assert_allclose([d["lag.T"] for d in design], np.exp(rng.uniform(np.log(0.01), 0.0, 4000)),
                               rtol=1e-15)
    np.testing.assert_array_equal([d["src.value"] for d in design], rng.normal(2.0, 0.5, 4000))
    seeds = [d["lag.y0"] for d in design]
    assert all(type(s) is int for s in seeds) and set(seeds) == set(range(10))
    assert {d["src.y"] for d in design} == {5.0, 7.0}
    other = Sweep(LAG, random=dists, samples=4000, seed=8).design()
    assert other[0]["lag.K"] != design[0]["lag.K"]


def test_grid_times_monte_carlo_reuses_the_same_samples_per_grid_point():
    sw = Sweep(LAG, grid={"lag.K": [1.0, 2.0]}, random={"lag.T": uniform(0.1, 0.5)}, samples=3, seed=1)
    design = sw.design()
    assert len(design) == 6
    assert [d["lag.T"] for d in design[:3]] == [d["lag.T"] for d in design[3:]]


def test_metrics_match_the_closed_form_lag_response(tmp_path):
    sw = load_sweep(DATA / "lag_sweep.toml")
    summary = run_sweep(sw, out_dir=tmp_path)
    assert list(summary["case"]) == list(range(9))
    assert (summary["status"] == "ok").all()
    t = np.round(np.arange(50, 101) * 0.01, 12)
    for _, row in summary.iterrows():
        K, T = row["lag.K"], row["lag.T"]
        assert row["y_end"] == pytest.approx(lag_end(K, T), rel=1e-12)
        y = K * 2.0 * (1.0 - np.exp(-t / T))
        assert row["y_rms"] == pytest.approx(np.sqrt(np.mean((y - 2.0) ** 2)), rel=1e-10)
        assert row["e_max"] == pytest.approx(2.0 * K, rel=1e-12)    # |y - 2K| is largest at t = 0
    on_disk = pd.read_csv(tmp_path / "summary.csv", keep_default_na=False)
    np.testing.assert_array_equal(on_disk["y_end"].to_numpy(), summary["y_end"].to_numpy())  # exact round trip


def test_metric_language_evaluates_like_numpy_and_refuses_everything_else():
    t = np.linspace(0.0, 2.0, 201)
    data = {"time": t, "a.x": np.sin(t), "b.y": t, "c.v[1]": 2 * t}
    ev = lambda expr, w=(None, None): compile_metric(Metric("m", expr, w)).evaluate(data)  # noqa: E731
    assert ev("max(abs(a.x))") == pytest.approx(np.max(np.abs(np.sin(t))))
    assert ev("rms(a.x - b.y)") == pytest.approx(np.sqrt(np.mean((np.sin(t) - t) ** 2)))
    assert ev("integral(b.y)") == pytest.approx(2.0, rel=1e-12)       # trapezoids are exact on a line
    assert ev("mean(b.y > 1.5)") == pytest.approx(np.mean(t > 1.5))
    assert ev("last(col('c.v[1]')) - first(time)") == pytest.approx(4.0)
    assert ev("percentile(b.y, 50) + std(b.y) * 0 + pi") == pytest.approx(1.0 + math.pi)
    m = compile_metric(Metric("m", "rms(col('plant.F_L') - reference.F_d) + max(time)"))
    assert m.columns == ["plant.F_L", "reference.F_d", "time"]
    for bad, words in [("__import__('os').system('x')", "only calls"), ("(lambda: 1)()", "only calls"),
                       ("a.x.__class__", None), ("max(a.x, key=1)", "keywords"), ("maxx(a.x)", "did you mean 'max'"),
                       ("col(a.x)", "quoted column"), ("[1, 2]", "List"), ("'text'", "not a number"),
                       ("a.x if 1 else 2", "IfExp"), ("max(", "not a valid expression")]:
        if words is None:
            compile_metric(Metric("m", bad))   # a dotted name is a column reference, never attribute access
            continue
        with pytest.raises(ConfigError, match="metric 'm'") as err:
            compile_metric(Metric("m", bad))
        assert words in str(err.value)
    with pytest.raises(ValueError, match="one number"):
        ev("abs(a.x)")


def test_resume_skips_finished_runs_and_runs_only_new_cases(tmp_path):
    sw = Sweep(LAG, grid={"lag.K": [1.0, 2.0, 3.0]}, metrics={"y_end": "last(lag.y)"})
    first = run_sweep(sw, out_dir=tmp_path)
    before = worker_stats()["runs"]
    again = run_sweep(sw, out_dir=tmp_path)
    assert worker_stats()["runs"] == before
    pd.testing.assert_frame_equal(again, first)
    with open(tmp_path / "runs.jsonl", "a") as f:
        f.write('{"run_id": "cut sho')        # a line cut short by an interruption
    bigger = Sweep(LAG, grid={"lag.K": [1.0, 2.0, 3.0, 4.0]}, metrics={"y_end": "last(lag.y)"})
    summary = run_sweep(bigger, out_dir=tmp_path)
    assert worker_stats()["runs"] == before + 1
    assert list(summary["lag.K"]) == [1.0, 2.0, 3.0, 4.0]
    assert summary["y_end"].iloc[3] == pytest.approx(lag_end(4.0, 0.25), rel=1e-12)
    changed = Sweep(LAG, grid={"lag.K": [1.0]}, metrics={"y_end": "max(lag.y)"})   # other metric: new run id
    run_sweep(changed, out_dir=tmp_path)
    assert worker_stats()["runs"] == before + 2


def test_a_failing_run_is_recorded_and_the_sweep_goes_on(tmp_path):
    sw = Sweep(LAG, grid={"lag.T": [0.1, 0.0, 0.2], "lag.K": [1.0, -1.0]}, fixed={"src.value": 2.0},
               metrics={"y_end": "last(lag.y)"}, per_run_csv="failed")
    summary = run_sweep(sw, out_dir=tmp_path)
    bad = summary[summary["lag.T"] == 0.0]
    assert list(bad["status"]) == ["failed", "failed"]
    assert all("'lag'" in e and "ZeroDivisionError" in e and "t = 0" in e for e in bad["error"])
    assert bad["y_end"].isna().all()
    good = summary[summary["lag.T"] != 0.0]
    assert (good["status"] == "ok").all() and (good["error"] == "").all()
    for _, row in good.iterrows():   # runs after a failure start from a clean reset
        assert row["y_end"] == pytest.approx(lag_end(row["lag.K"], row["lag.T"]), rel=1e-12)
    assert sorted(p.name for p in (tmp_path / "runs").iterdir()) == sorted(Path(c).name for c in bad["csv"])
    before = worker_stats()["runs"]
    run_sweep(sw, out_dir=tmp_path)
    assert worker_stats()["runs"] == before
    run_sweep(sw, out_dir=tmp_path, retry_failed=True)
    assert worker_stats()["runs"] == before + 2


def test_local_processes_and_dask_cluster_give_identical_summaries(tmp_path):
    distributed = pytest.importorskip("distributed")
    sw = Sweep(LAG, grid={"lag.K": [1.0, 2.0, 3.0]}, random={"lag.T": uniform(0.05, 0.5)}, samples=2, seed=3,
               metrics={"y_end": "last(lag.y)", "y_rms": "rms(lag.y - src.y)"}, window=(0.2, 1.0))
    serial = summary_columns_for_comparison(run_sweep(sw, out_dir=tmp_path / "one", workers=1))
    pool = summary_columns_for_comparison(run_sweep(sw, out_dir=tmp_path / "two", workers=2))
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        dask = summary_columns_for_comparison(run_sweep(sw, out_dir=tmp_path / "dask", scheduler=cl.scheduler_address))
    pd.testing.assert_frame_equal(pool, serial)
    pd.testing.assert_frame_equal(dask, serial)
    assert (tmp_path / "one" / "summary.csv").read_text().count("\n") == 7
    for name in ("one", "two", "dask"):
        on_disk = pd.read_csv(tmp_path / name / "summary.csv", keep_default_na=False)
        pd.testing.assert_frame_equal(summary_columns_for_comparison(on_disk), serial.fillna(""),
                                      check_dtype=False)
    for _, row in serial.iterrows():
        assert row["y_end"] == pytest.approx(lag_end(row["lag.K"], row["lag.T"]), rel=1e-12)


FMU_SCENARIO = """
[experiment]
start = 0.0
stop = 0.005
step = 0.001

[components.lag]
fmu = "{fmu}"
parameters = {{ T = 0.25, K = 1.0, u = 2.0, n_substeps = 10 }}
"""


def test_fmus_are_instantiated_once_per_worker_reset_between_runs_and_memory_stays_flat(tmp_path, build_test_fmu):
    psutil = pytest.importorskip("psutil")
    scenario = tmp_path / "fmu_lag.toml"
    scenario.write_text(FMU_SCENARIO.format(fmu=build_test_fmu("first_order_lag").as_posix()))
    metrics = {"y_end": "last(lag.y)"}
    warm = Sweep(scenario, random={"lag.K": uniform(0.5, 2.0)}, samples=200, seed=1, metrics=metrics)
    runs = Sweep(scenario, random={"lag.K": uniform(0.5, 2.0)}, samples=1000, seed=2, metrics=metrics)
    stats0 = worker_stats()
    run_sweep(warm)
    rss0 = psutil.Process().memory_info().rss
    summary = run_sweep(runs)
    rss1 = psutil.Process().memory_info().rss
    stats1 = worker_stats()
    assert stats1["instantiations"] - stats0["instantiations"] == 1
    assert stats1["builds"] - stats0["builds"] == 1
    assert stats1["resets"] - stats0["resets"] == 1200
    assert (summary["status"] == "ok").all()
    np.testing.assert_allclose(summary["y_end"], [lag_end(k, 0.25, t=0.005) for k in summary["lag.K"]], rtol=1e-10)
    assert rss1 - rss0 < 4 * 2 ** 20, f"memory grew by {(rss1 - rss0) / 2 ** 20:.1f} MiB over 1000 runs"


def test_an_fmu_under_a_map_is_reset_between_runs_not_instantiated_again(tmp_path, build_test_fmu):
    """Reuse asks Component.can_reset, which the renaming wrapper passes through (a probe of the class's own methods
    saw no reset on it and built the system afresh for every run)."""
    scenario = tmp_path / "mapped_lag.toml"
    scenario.write_text(FMU_SCENARIO.format(fmu=build_test_fmu("first_order_lag").as_posix()).replace(
        "K = 1.0", "gain = 1.0") + 'map = { gain = "K", out = "y" }\n')
    stats0 = worker_stats()
    summary = run_sweep(Sweep(scenario, grid={"lag.gain": [0.5, 1.0, 1.5, 2.0]}, metrics={"y_end": "last(lag.out)"}))
    stats1 = worker_stats()
    assert (summary["status"] == "ok").all()
    np.testing.assert_allclose(summary["y_end"], [lag_end(k, 0.25, t=0.005) for k in summary["lag.gain"]], rtol=1e-10)
    assert stats1["instantiations"] - stats0["instantiations"] == 1
    assert stats1["builds"] - stats0["builds"] == 1 and stats1["resets"] - stats0["resets"] == 4


def test_a_python_component_whose_state_does_not_copy_is_built_afresh_for_every_run(tmp_path):
    (tmp_path / "held.py").write_text(textwrap.dedent("""
        import threading
        from cosim import PythonComponent

        class Held(PythonComponent):
            def __init__(self, name):
                super().__init__(name)
                self.declare("k", "parameter", 1.0)
                self.declare("y", "output", 0.0)
                self.lock = threading.Lock()          # deepcopy refuses it: no reset point

            def do_step(self, t, h):
                self.y += self.k * h
    """))
    (tmp_path / "held.toml").write_text('[experiment]\nstop = 0.01\nstep = 0.001\n'
                                        '[components.held]\nclass = "held.py:Held"\n')
    stats0 = worker_stats()
    summary = run_sweep(Sweep(tmp_path / "held.toml", grid={"held.k": [1.0, 2.0, 3.0]},
                              metrics={"y_end": "last(held.y)"}))
    stats1 = worker_stats()
    np.testing.assert_allclose(summary["y_end"], 0.01 * summary["held.k"], rtol=1e-12)   # each from y = 0
    assert stats1["builds"] - stats0["builds"] == 1 + 3 and stats1["resets"] == stats0["resets"]


def test_a_sweep_can_force_the_plain_or_the_compiled_components_and_they_agree(tmp_path):
    """Sweep(compiled=...) picks the variant of every Python component: another run id each, the same metrics (the
    compiled components give the plain ones' numbers byte for byte, docs/model.md)."""
    kw = dict(grid={"controller.c": [1500.0, 2500.0]}, stop_time=0.2,
              metrics={"e_rms": "rms(sensor.F_L_sample - reference.F_d)", "u_peak": "max(abs(controller.u))"})
    scenario = ROOT / "scenarios" / "paper_rbf_2hz.toml"
    plain, fast = (Sweep(scenario, compiled=c, **kw) for c in (False, True))
    assert not {t.run_id for t in plan(plain).tasks} & {t.run_id for t in plan(fast).tasks}
    a = run_sweep(plain)
    stats0 = worker_stats()
    b = run_sweep(fast)
    stats1 = worker_stats()           # the compiled components are kept and reset, as the FMUs are
    assert stats1["builds"] - stats0["builds"] == 1 and stats1["resets"] - stats0["resets"] == 2
    assert (a["status"] == "ok").all() and (b["status"] == "ok").all()
    assert list(b["e_rms"]) == list(a["e_rms"]) and list(b["u_peak"]) == list(a["u_peak"])
    with pytest.raises(ConfigError, match="compiled must be true, false"):
        Sweep(scenario, compiled="yes", **kw)


def test_reused_instances_give_the_same_results_as_fresh_ones(tmp_path, build_test_fmu):
    scenario = tmp_path / "fmu_lag.toml"
    scenario.write_text(FMU_SCENARIO.format(fmu=build_test_fmu("first_order_lag").as_posix()))
    kw = dict(grid={"lag.T": [0.1, 0.0, 0.3], "lag.u": [1.0, -2.0]}, metrics={"y_end": "last(lag.y)"})
    reused = summary_columns_for_comparison(run_sweep(Sweep(scenario, **kw)))
    fresh = summary_columns_for_comparison(run_sweep(Sweep(scenario, reuse=False, **kw)))
    pd.testing.assert_frame_equal(reused, fresh)
    ok = reused[reused["status"] == "ok"]
    assert len(ok) >= 4
    for _, row in ok.iterrows():
        assert row["y_end"] == pytest.approx(row["lag.u"] * (1 - math.exp(-0.005 / row["lag.T"])), rel=1e-9)


def test_per_run_csvs_parquet_and_plots(tmp_path):
    sw = Sweep(LAG, grid={"lag.K": [1.0, 2.0], "lag.T": [0.1, 0.2]}, metrics={"y_end": "last(lag.y)"},
               per_run_csv="all", parquet=True)
    summary = run_sweep(sw, out_dir=tmp_path)
    for _, row in summary.iterrows():
        run = pd.read_csv(tmp_path / row["csv"])
        assert list(run.columns) == ["time", "lag.y", "src.y"]
        assert run["lag.y"].iloc[-1] == pytest.approx(row["y_end"], rel=1e-11)
    if pytest.importorskip("pyarrow"):
        back = pd.read_parquet(tmp_path / "summary.parquet")
        pd.testing.assert_frame_equal(back, summary)
    ax = plot_sweep(summary, "y_end", "lag.T", output=tmp_path / "line.png")
    assert ax.get_xlabel() == "lag.T" and (tmp_path / "line.png").stat().st_size > 1000
    ax = plot_sweep(tmp_path / "summary.csv", "y_end", "lag.K", "lag.T", output=tmp_path / "heat.png")
    assert ax.get_ylabel() == "lag.T" and (tmp_path / "heat.png").stat().st_size > 1000
    with pytest.raises(ConfigError, match="did you mean 'y_end'"):
        plot_sweep(summary, "y_nd", "lag.T")


def test_cli_sweep_runs_resumes_and_reports(tmp_path, capsys):
    sweep_file = DATA / "lag_sweep.toml"
    assert main(["sweep", str(sweep_file), "-o", str(tmp_path), "--workers", "1", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "9 runs (9 ok, 0 failed)" in out and "summary.csv" in out
    assert len(pd.read_csv(tmp_path / "summary.csv")) == 9
    lines = (tmp_path / "runs.jsonl").read_text().splitlines()
    assert main(["sweep", str(sweep_file), "-o", str(tmp_path), "--workers", "1", "--quiet"]) == 0
    assert (tmp_path / "runs.jsonl").read_text().splitlines() == lines
    bad = tmp_path / "bad.toml"
    bad.write_text(f'scenario = "{LAG.as_posix()}"\n[grid]\n"lag.KK" = [1.0]\n')
    assert main(["sweep", str(bad), "-o", str(tmp_path / "b"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "'lag.KK'" in err and "did you mean 'K'" in err


@pytest.mark.parametrize("body, words", [
    ('scenari = "lag.toml"', ["unknown key 'scenari'", "did you mean 'scenario'"]),
    ('scenario = "nowhere.toml"', ["scenario", "not found"]),
    ('scenario = "lag.toml"\n[grid]\n"lagg.K" = [1.0]', ["'lagg.K'", "no component 'lagg'", "did you mean 'lag'"]),
    ('scenario = "lag.toml"\n[grid]\n"lag.y" = [1.0]', ["'lag.y'", "output", "cannot be set"]),
    ('scenario = "lag.toml"\n[grid]\n"lag.K" = []', ["[grid] lag.K", "non-empty list"]),
    ('scenario = "lag.toml"\n[grid]\n"lag.K" = { linspace = [0, 1] }', ["[grid] lag.K", "[first, last, count]"]),
    ('scenario = "lag.toml"\n[grid]\n"lag.K" = { lnspace = [0, 1, 2] }', ["did you mean 'linspace'"]),
    ('scenario = "lag.toml"\n[grid]\nK = [1.0]', ["'K'", "component.variable"]),
    ('scenario = "lag.toml"\n[random]\nsamples = 3\n[random.parameters]\n"lag.K" = { distribution = "unifrm", low = 0, high = 1 }',
     ["[random.parameters] lag.K", "did you mean 'uniform'"]),
    ('scenario = "lag.toml"\n[random]\nsamples = 3\n[random.parameters]\n"lag.K" = { distribution = "normal", mean = 0 }',
     ["needs std"]),
    ('scenario = "lag.toml"\n[random]\nsamples = 3\n[random.parameters]\n"lag.K" = { distribution = "uniform", low = 2, high = 1 }',
     ["low < high"]),
    ('scenario = "lag.toml"\n[random]\nsampels = 3', ["[random] unknown key 'sampels'", "did you mean 'samples'"]),
    ('scenario = "lag.toml"\n[random.parameters]\n"lag.K" = { distribution = "uniform", low = 0, high = 1 }',
     ["samples = 0"]),
    ('scenario = "lag.toml"\n[grid]\n"lag.K" = [1.0]\n[fixed]\n"lag.K" = 2.0', ["'lag.K' is also given in [grid]"]),
    ('scenario = "lag.toml"\n[metrics]\ne = "maxx(lag.y)"', ["[metrics] e", "did you mean 'max'"]),
    ('scenario = "lag.toml"\n[metrics]\ne = "max(lag.yy)"', ["[metrics] e", "no recorded signal 'lag.yy'",
                                                           "did you mean 'lag.y'"]),
    ('scenario = "lag.toml"\n[metrics]\nwindow = [0.5, 2.0]\ne = "max(lag.y)"', ["window time 2.0", "outside"]),
    ('scenario = "lag.toml"\n[metrics]\nwindow = [0.5, 0.2]\ne = "max(lag.y)"', ["before t_end"]),
    ('scenario = "lag.toml"\n[metrics]\nstatus = "max(lag.y)"', ["column of the summary"]),
    ('scenario = "lag.toml"\n[metrics]\ne = { exp = "max(lag.y)" }', ["unknown key 'exp'", "did you mean 'expr'"]),
    ('scenario = "lag.toml"\nper_run_csv = "al"', ["per_run_csv", "did you mean 'all'"]),
])
def test_bad_sweep_files_name_the_file_and_the_key(tmp_path, body, words):
    (tmp_path / "lag.toml").write_text(LAG.read_text().replace("../pycomps.py", str(DATA.parent / "pycomps.py")))
    path = tmp_path / "s.toml"
    path.write_text(textwrap.dedent(body))
    with pytest.raises(ConfigError) as err:
        plan(load_sweep(path))
    message = str(err.value)
    assert str(path) in message, message
    for w in words:
        assert w in message, message


@pytest.mark.parametrize("name", sorted(p.name for p in (ROOT / "scenarios").glob("*sweep*.toml")))
def test_example_sweeps_check_against_their_scenarios(name):
    sw = load_sweep(ROOT / "scenarios" / name)
    the_plan = plan(sw)
    assert 4 <= len(the_plan.tasks) <= 64 and sw.metrics
    assert len({t.run_id for t in the_plan.tasks}) == len(the_plan.tasks)


def test_run_ids_depend_on_parameters_metrics_and_the_scenario_only(tmp_path):
    a = plan(Sweep(LAG, grid={"lag.K": [1.0, 2.0]}, metrics={"y": "last(lag.y)"}))
    b = plan(Sweep(LAG, cases=[{"lag.K": 2.0}, {"lag.K": 1.0}], metrics={"y": "last(lag.y)"}))
    assert [t.run_id for t in a.tasks] == [t.run_id for t in reversed(b.tasks)]
    c = plan(Sweep(LAG, grid={"lag.K": [1.0, 2.0]}, metrics={"y": "last(lag.y)"}, stop_time=0.5))
    assert not {t.run_id for t in a.tasks} & {t.run_id for t in c.tasks}
    assert json.loads(json.dumps(a.tasks[0].parameters)) == {"lag.K": 1.0}


def test_a_run_that_kills_its_worker_process_is_the_only_one_recorded_as_failed(tmp_path):
    cases = [{"c.gain": float(g), "c.crash": int(g == 2)} for g in range(1, 6)]
    summary = run_sweep(Sweep(DATA / "crashy.toml", cases=cases, metrics={"y": "last(c.y)"}), out_dir=tmp_path,
                        workers=2)
    assert list(summary["status"]) == ["ok", "failed", "ok", "ok", "ok"]
    assert "worker process died" in summary["error"][1]
    np.testing.assert_allclose(summary["y"].drop(index=1), 0.1 * summary["c.gain"].drop(index=1), rtol=1e-12)


def test_python_components_start_every_run_from_their_post_construction_state(tmp_path):
    scenario = tmp_path / "count.toml"     # StepLog.calls counts steps and is never reset by the component
    scenario.write_text(textwrap.dedent(f"""
        connections = ["src.y -> log.u"]
        [experiment]
        stop = 0.05
        step = 0.01
        [components.src]
        class = "{(DATA.parent / 'pycomps.py').as_posix()}:Constant"
        [components.log]
        class = "{(DATA.parent / 'pycomps.py').as_posix()}:StepLog"
        """))
    summary = run_sweep(Sweep(scenario, grid={"src.value": [1.0, 2.0, 3.0, 4.0]},
                              metrics={"calls": "last(log.calls)", "u": "last(log.u)"}))
    assert list(summary["calls"]) == [5.0] * 4
    assert list(summary["u"]) == [1.0, 2.0, 3.0, 4.0]
