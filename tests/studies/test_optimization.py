"""cosim.studies.optimization: differential evolution over sweeps finds the known optimum of a synthetic objective.

The objective is computed by a real run: a Python component whose output is a known function of its parameters
(a log-scale gain, a linear offset and an on/off option), recorded and reduced by a sweep metric, so every
evaluation goes through cosim.studies.sweep (worker processes, journal) exactly as the report's tuning does.
"""
from __future__ import annotations

import math
from pathlib import Path

import pytest

from cosim.core.errors import ConfigError
from cosim.studies.optimization import Study, Variable, optimize, variables_from_table

COMPONENT = '''
from cosim.core.python_component import PythonComponent
import math

class Bowl(PythonComponent):
    """y = (log10(g) - 3)^2 + (x - 0.25)^2 + 0.5 (1 - flag) + 1 + seed / 10, the same at every step."""
    def __init__(self, name):
        super().__init__(name)
        self.declare("g", "parameter", 1.0)
        self.declare("x", "parameter", 0.0)
        self.declare("flag", "parameter", 0.0)
        self.declare("seed", "parameter", 0)
        self.declare("y", "output", 0.0)
    def do_step(self, t, h):
        self.y = (math.log10(self.g) - 3.0) ** 2 + (self.x - 0.25) ** 2 + 0.5 * (1.0 - self.flag) + 1.0 + self.seed / 10
'''


def _scenario(tmp_path: Path) -> Path:
    (tmp_path / "bowl.py").write_text(COMPONENT)
    p = tmp_path / "bowl.toml"
    p.write_text(f'''
[experiment]
stop = 0.01
step = 1e-3
[components.bowl]
class = "{(tmp_path / 'bowl.py').as_posix()}:Bowl"
''')
    return p


def _study(tmp_path: Path, **kw) -> Study:
    args = dict(variables=[Variable("bowl.g", 1.0, 1e6, log=True), Variable("bowl.x", -1.0, 1.0),
                           Variable("bowl.flag", 0.0, 1.0, integer=True)],
                metrics={"y_mean": "mean(bowl.y)", "y_max": "max(bowl.y)"}, objective="y_mean + 0 * y_max",
                window=(0.005, 0.01), evaluations=160, population=16, seed=3)
    args.update(kw)
    return Study(_scenario(tmp_path), **args)


def test_finds_known_optimum_through_sweeps_and_resumes(tmp_path):
    out = tmp_path / "study"
    res = optimize(_study(tmp_path), out_dir=out, workers=2)
    assert res.best["bowl.flag"] == 1.0
    assert math.log10(res.best["bowl.g"]) == pytest.approx(3.0, abs=0.15)
    assert res.best["bowl.x"] == pytest.approx(0.25, abs=0.1)
    assert res.value == pytest.approx(1.0, abs=0.03)
    # exact budget, best-so-far never increases and ends at the best value
    h = res.history
    assert len(h) == 160 and list(h["evaluation"]) == list(range(1, 161))
    assert (h["best"].diff().dropna() <= 0).all() and h["best"].iloc[-1] == res.value
    # the metric is the function of the parameters, run by run
    g, x, flag = h["bowl.g"], h["bowl.x"], h["bowl.flag"]
    expected = (g.map(math.log10) - 3.0) ** 2 + (x - 0.25) ** 2 + 0.5 * (1.0 - flag) + 1.0
    assert (h["y_mean"] - expected).abs().max() < 1e-12
    assert (out / "history.csv").exists()
    # run again on the same folder: every run comes from the journal, the result is identical
    lines = (out / "runs.jsonl").read_text().count("\n")
    again = optimize(_study(tmp_path), out_dir=out, workers=1)
    assert (out / "runs.jsonl").read_text().count("\n") == lines
    assert again.best == res.best and list(again.history["objective"]) == list(h["objective"])


def test_start_point_is_evaluated_first(tmp_path):
    res = optimize(_study(tmp_path, evaluations=16, start={"bowl.g": 1000.0, "bowl.x": 0.25, "bowl.flag": 1.0}))
    assert res.history["objective"].iloc[0] == pytest.approx(1.0, abs=1e-12)
    assert res.value == pytest.approx(1.0, abs=1e-12)


def test_replicates_average_the_metrics_over_seeds(tmp_path):
    plain = optimize(_study(tmp_path, evaluations=10, population=5))
    rep = optimize(_study(tmp_path, evaluations=10, population=5, replicates={"bowl.seed": [0, 1, 5]}))
    assert len(rep.history) == 10
    assert (rep.history["y_mean"] - plain.history["y_mean"] - 0.2).abs().max() < 1e-12   # mean of 0, 0.1, 0.5
    with pytest.raises(ConfigError, match="replicates takes one parameter"):
        _study(tmp_path, replicates={"bowl.seed": []})


def test_bad_input_is_named(tmp_path):
    with pytest.raises(ConfigError, match="no metric 'y_men'.*did you mean 'y_mean'"):
        _study(tmp_path, objective="y_men")
    with pytest.raises(ConfigError, match="'bowl.g': unknown key 'hi'.*did you mean 'high'"):
        variables_from_table({"bowl.g": {"low": 1.0, "hi": 2.0}}, "spec.toml: [tuning.smc.variables]")
    with pytest.raises(ConfigError, match="low > 0"):
        variables_from_table({"bowl.g": {"low": 0.0, "high": 2.0, "scale": "log"}}, "spec")
    with pytest.raises(ConfigError, match="at least one population"):
        _study(tmp_path, evaluations=8)


def test_dask_cluster_gives_the_same_study_as_this_process(tmp_path):
    distributed = pytest.importorskip("distributed")
    serial = optimize(_study(tmp_path, evaluations=10, population=5))
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        dask = optimize(_study(tmp_path, evaluations=10, population=5), scheduler=cl.scheduler_address)
    cols = ["bowl.g", "bowl.x", "bowl.flag", "y_mean", "objective", "best"]
    assert dask.history[cols].equals(serial.history[cols]) and dask.best == serial.best


def test_a_robust_study_minimises_the_worst_or_the_mean_of_its_variants(tmp_path):
    """Variant 'plain' sees y = (x - 0.25)^2 + 1, variant 'scaled' runs the point with x doubled: (2x - 0.25)^2 + 1.
    The worst of the two is smallest where they cross, x = 1/6; their mean is smallest at x = 0.15."""
    from cosim.studies.optimization import Variant
    scen = _scenario(tmp_path)
    fixed = {"bowl.g": 1e3, "bowl.flag": 1.0}
    variants = [Variant("scaled", scen, fixed=fixed, point_scale={"bowl.x": 2.0}), Variant("plain", scen, fixed=fixed)]
    one_d = dict(variables=[Variable("bowl.x", -1.0, 1.0)], evaluations=200, population=10)
    res = optimize(_study(tmp_path, **one_d, variants=variants), workers=1)
    assert res.best["bowl.x"] == pytest.approx(1.0 / 6.0, abs=2e-3)
    row = res.history.iloc[0]
    x = row["bowl.x"]
    assert row["objective[scaled]"] == pytest.approx((2 * x - 0.25) ** 2 + 1.0, rel=1e-12)
    assert row["objective[plain]"] == pytest.approx((x - 0.25) ** 2 + 1.0, rel=1e-12)
    assert row["objective"] == max(row["objective[scaled]"], row["objective[plain]"])
    mean = optimize(_study(tmp_path, **one_d, variants=variants, combine="mean"), workers=1)
    assert mean.best["bowl.x"] == pytest.approx(0.15, abs=2e-3)
    with pytest.raises(ConfigError, match="point_scale: 'bowl.y' is not a variable"):
        _study(tmp_path, **one_d, variants=[Variant("v", scen, point_scale={"bowl.y": 2.0})])
