"""exo.report with the delivered-force rows: a variation's own cases, the case's first error in the robustness
table, and the rig spec of scenarios/paper_report.toml (delivered force first, friction variations on the rig)."""
import csv
import tomllib

from exo.report import make_report
from paths import ROOT

SCEN = ROOT / "scenarios"


def test_variation_cases_restrict_the_robustness_rows_and_the_first_error_is_judged(tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text(f'''
stop = 0.2
window = [0.1, 0.2]
workers = 1
[controllers.smc]
label = "SMC"
[signals]
reference = "reference.F_d"
actual = "sensor.F_L_sample"
[errors.delivered]
label = "F_rod - F_d"
signal = "sensor.F_rod_sample"
minus = "reference.F_d"
[errors.load]
label = "F_L - F_d"
signal = "sensor.F_L_sample"
minus = "reference.F_d"
[[cases]]
name = "sim"
scenarios = {{ smc = "{SCEN / 'paper_smc_2hz.toml'}" }}
errors = ["load"]
[[cases]]
name = "rig"
scenarios = {{ smc = "{SCEN / 'rig_smc_2hz.toml'}" }}
errors = ["delivered", "load"]
actual = "sensor.F_rod_sample"
figures = true
[[comparisons]]
name = "op"
[robustness]
settings = "op"
cases = ["sim"]
variations = [
    {{ label = "nominal", scale = {{}}, cases = ["sim", "rig"] }},
    {{ label = "K_q +20 %", scale = {{ "plant.K_q" = 1.2 }} }},
    {{ label = "friction +50 %", scale = {{ "plant.b" = 1.5 }}, cases = ["rig"] }},
]
''')
    out = tmp_path / "out"
    make_report(spec, out)
    rob = list(csv.reader(open(out / "robustness.csv")))[1:]
    assert [(r[1], r[2], r[3]) for r in rob] == [("sim", "nominal", "F_L - F_d"), ("sim", "K_q +20 %", "F_L - F_d"),
                                                  ("rig", "nominal", "F_rod - F_d"),
                                                  ("rig", "friction +50 %", "F_rod - F_d")]
    # 50 % more plant friction than the compensation assumes: the delivered force is off by more than nominal
    assert float(rob[3][5]) > float(rob[2][5])
    assert (out / "fig_op_rig_smc.png").stat().st_size > 1000
    cmp_rows = [r for r in csv.reader(open(out / "comparison.csv"))][1:]
    assert [r[2] for r in cmp_rows] == ["F_L - F_d", "F_rod - F_d", "F_L - F_d"]


def test_paper_report_judges_the_rig_by_the_delivered_force_first():
    spec = tomllib.loads((SCEN / "paper_report.toml").read_text())
    cases = {c["name"]: c for c in spec["cases"]}
    assert spec["errors"]["delivered"]["signal"] == "sensor.F_rod_sample"
    for name in ("rig_2hz", "rig_10hz", "gait"):
        assert cases[name]["errors"][:2] == ["delivered", "load"]
    friction_rows = [v for v in spec["robustness"]["variations"] if "plant.b" in v.get("scale", {})]
    assert sorted(v["scale"]["plant.b"] for v in friction_rows) == [0.5, 1.5]
    assert all(set(v["scale"]) == {"plant.b", "plant.F_c", "plant.F_s"} for v in friction_rows)
    assert all(v["cases"] == ["rig_2hz", "rig_10hz"] for v in friction_rows)
