"""exo.report's margins of the loop on a tiny spec: the structure table against c with a sensor bias, validity
marks, a robustness variation that sets a parameter (the one-sample delay), the coupling error of the plant pair,
a long comparison with its gain table, a robust tuning over several cases, and the rig figure's panels."""
from __future__ import annotations

import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import pandas as pd  # noqa: E402
import pytest  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from exo.report import make_report  # noqa: E402
from exo.report.runs import finer_exchange  # noqa: E402
from exo.report.structure import n3_of  # noqa: E402
from cosim.formats.load import load_scenario  # noqa: E402
from paths import ROOT  # noqa: E402

SCEN = ROOT / "scenarios"
N3 = 1.517e9 * (2 * 2.0e-11 + 2 * 1.5e-14) / 3.0e-5        # beta (2 K_c + 2 C_t) / V0, Table 1


def _spec(tmp_path: Path) -> Path:
    p = tmp_path / "spec.toml"
    p.write_text(f'''
stop = 0.3
window = [0.15, 0.3]
workers = 1                 # the figures are drawn where the runs run: here, where savefig is captured
[controllers.smc]
label = "SMC"
[controllers.rbf]
label = "RBF-SMC"
gain = "controller.K"
[signals]
reference = "reference.F_d"
actual = "sensor.F_L_sample"
control = "controller.u"
force_unit = "N"
[errors.delivered]
label = "F_rod - F_d"
signal = "sensor.F_rod_sample"
minus = "reference.F_d"
[errors.load]
label = "F_L - F_d"
signal = "sensor.F_L_sample"
minus = "reference.F_d"
[validity]
ranges = {{ "plant.F_L" = [-1260.0, 1950.0] }}
[[cases]]
name = "p2"
scenarios = {{ smc = "{SCEN / 'paper_smc_2hz.toml'}", rbf = "{SCEN / 'paper_rbf_2hz.toml'}" }}
errors = ["load"]
[[cases]]
name = "rig"
scenarios = {{ smc = "{SCEN / 'rig_smc_2hz.toml'}" }}
errors = ["delivered", "load"]
actual = "sensor.F_rod_sample"
paper = {{ delivered = {{ smc = 30.0 }} }}
figures = true
[[comparisons]]
name = "op"
overrides.smc = {{ "controller.c" = 2000.0, "controller.K" = 5.0e6 }}
overrides.rbf = {{ "controller.c" = 2000.0, "controller.bias" = 5.0e6 }}
[[comparisons]]
name = "long"
cases = ["p2"]
stop = 0.5
window = [0.35, 0.5]
overrides.rbf = {{ "controller.scale_tau" = 0.1, "controller.leakage" = 2.0 }}
figures = false
[[comparisons]]
name = "tuned"
tune = true
figures = false
[tuning]
case = "p2"
objective = "e_rms"
combine = "max"
evaluations = 5
population = 5
seed = 1
seed_parameter = "sensor.seed"
seeds = [1, 2]
cases = [
    {{ label = "nominal", case = "p2" }},
    {{ label = "delay", case = "p2", set = {{ "controller.delay" = 1.0 }} }},
    {{ label = "c +10 %", case = "p2", point_scale = {{ "controller.c" = 1.1 }} }},
]
[tuning.variables.smc]
"controller.K" = {{ low = 1.0e6, high = 2.0e7, scale = "log" }}
"controller.c" = {{ low = 1000.0, high = 3000.0 }}
[robustness]
settings = "op"
cases = ["p2"]
variations = [{{ label = "nominal", scale = {{}} }}, {{ label = "delay", set = {{ "controller.delay" = 1.0 }} }}]
[structure]
case = "p2"
controller = "smc"
settings = "op"
values = [1000.0, {N3!r}]
bias = {{ "sensor.bias" = 50.0 }}
[coupling]
cases = ["p2"]
settings = ["op"]
divisions = [1, 10]
''')
    return p


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("margins")
    seen: list[dict] = []
    save = Figure.savefig

    def capture(fig, fname, *args, **kwargs):
        fig.canvas.draw()
        r = fig.canvas.get_renderer()
        seen.append({"name": Path(fname).name, "axes": fig.get_axes(),
                     "suptitle": fig._suptitle.get_window_extent(r) if fig._suptitle else None,
                     "legends": [a.get_legend().get_window_extent(r) for a in fig.get_axes() if a.get_legend()]})
        return save(fig, fname, *args, **kwargs)

    mp = pytest.MonkeyPatch()
    mp.setattr(Figure, "savefig", capture)
    try:
        md = make_report(_spec(tmp), tmp / "out")
    finally:
        mp.undo()
    return md, {f["name"]: f for f in seen}


def _csv(path: Path) -> list[list[str]]:
    return list(csv.reader(open(path)))


def test_n3_is_the_leakage_pole_of_eq_15():
    assert n3_of(SCEN / "paper_smc_2hz.toml") == pytest.approx(N3, rel=1e-12)


def test_at_c_equal_n3_a_sensor_bias_passes_nowhere_and_away_from_it_it_does(report):
    md, _ = report
    rows = _csv(md.parent / "structure.csv")[1:]
    assert [r[0] for r in rows] == ["p2", "p2"]
    low, at_n3 = ([float(x) for x in r[1:]] for r in rows)
    assert at_n3[1] == pytest.approx(1.0, rel=1e-12)
    # c = n3: no force feedback, the 50 N bias changes the true error by a few hundredths of a newton
    assert abs(at_n3[6]) < 0.01 and abs(at_n3[5] - at_n3[3]) < 0.1
    # c = 1000: the bias moves the true force by more than the bias itself (the loop runs away)
    assert low[6] > 1.0 and low[5] > 20 * low[3]
    assert "## Structure: the loop against c, p2 (n3 = 2024.2 1/s)" in md.read_text()


def test_a_run_outside_the_cylinder_s_force_limits_is_marked(report):
    md, _ = report
    text = md.read_text()
    # the biased run at c = 1000 drives the reduced plant's load force past p_s A2 = 1260 N
    assert "† controller.c = 1000, bias: plant.F_L reached" in text
    cmp_rows = _csv(md.parent / "comparison.csv")
    assert cmp_rows[0][-2:] == ["SMC validity", "RBF-SMC validity"]
    assert all(r[-2] == "" for r in cmp_rows[1:])            # the nominal runs stay inside
    assert "every run inside" in text


def test_a_robustness_variation_sets_the_delay_and_the_long_comparison_has_its_window(report):
    md, _ = report
    rob = _csv(md.parent / "robustness.csv")
    assert [r[2] for r in rob[1:]] == ["nominal", "delay"]
    assert float(rob[2][5]) != float(rob[1][5])
    delayed = pd.read_csv(md.parent / "runs" / "op_p2_1_smc.csv")
    nominal = pd.read_csv(md.parent / "runs" / "op_p2_0_smc.csv")
    assert delayed["controller.u"].iloc[1] == 0.0 != nominal["controller.u"].iloc[1]
    text = md.read_text()
    assert "Runs of 0.5 s; steady-state window 0.35 .. 0.5 s." in text
    assert "Adaptive gain over the run" in text
    long_rows = [r for r in _csv(md.parent / "comparison.csv") if r[0] == "long"]
    assert [r[1] for r in long_rows] == ["p2"]


def test_the_finer_exchange_keeps_the_controller_period_and_the_coupling_error_is_stated(report):
    sc = load_scenario(SCEN / "paper_smc_2hz.toml")
    fine = finer_exchange(sc, 10, ("plant", "shank"))
    assert fine.experiment.step == pytest.approx(1e-4) and fine.output.every == 10
    assert {n: s.step_multiplier for n, s in fine.components.items()} == {
        "plant": 1, "shank": 1, "sensor": 10, "observer": 10, "controller": 10, "reference": 10}
    md, _ = report
    rows = _csv(md.parent / "coupling.csv")
    assert rows[0][3:] == ["RMS, plant at 1/1 step", "RMS, plant at 1/10 step", "coupling error of 1/1 %"]
    for r in rows[1:]:
        rms1, rms10, err = float(r[3]), float(r[4]), float(r[5])
        assert rms1 != rms10 and err == pytest.approx(100 * abs(rms1 - rms10) / rms10)


def test_the_robust_tuning_takes_the_worst_of_its_cases(report):
    md, _ = report
    h = pd.read_csv(md.parent / "tuning" / "smc" / "history.csv")
    per = h[["objective[nominal]", "objective[delay]", "objective[c +10 %]"]]
    assert (h["objective"] == per.max(axis=1)).all()
    assert "its worst case over the tuning cases nominal, delay, c +10 %" in md.read_text()


def test_the_delivered_force_error_has_its_own_panel_with_the_paper_band(report):
    _, figs = report
    f = figs["fig_op_rig_smc.png"]
    ax = f["axes"]
    assert len(ax) == 5
    own, rest = ax[2], ax[3]
    assert [t.get_text() for t in own.get_legend().get_texts()] == ["F_rod - F_d", "paper: ±30 N"]
    assert [t.get_text() for t in rest.get_legend().get_texts()] == ["F_L - F_d"]
    assert 30.0 < own.get_ylim()[1] < rest.get_ylim()[1]     # set by the delivered force (and the band), not F_L
    conv = figs["fig_tuning_convergence.png"]
    assert conv["axes"][0].get_ylabel() == "best objective so far"
    assert not any(conv["suptitle"].overlaps(b) for b in conv["legends"])


def test_invalidity_names_each_signal_outside_its_range_and_skips_unrecorded_ones():
    from exo.report.runs import invalidity
    ranges = {"plant.F_L": (-1260.0, 1950.0), "plant.valid": (0.5, 1.5), "plant.p_1": (0.0, 6e6)}
    assert invalidity({"plant.F_L": (-100.0, 100.0), "plant.valid": (1.0, 1.0)}, ranges) == ""
    why = invalidity({"plant.F_L": (-2662.0, 2412.0), "plant.valid": (0.0, 1.0)}, ranges)
    assert why == ("plant.F_L reached -2662 (below -1260); plant.F_L reached 2412 (above 1950); "
                   "plant.valid reached 0 (below 0.5)")
    assert invalidity({"plant.F_L": (float("nan"), 0.0)}, ranges).startswith("plant.F_L reached nan")
