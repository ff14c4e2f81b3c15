"""exo.report's [tuning] spec: bad input is named before anything runs."""
from pathlib import Path

import pytest

from cosim.core.errors import ConfigError
from exo.report import make_report
from paths import ROOT

SCEN = ROOT / "scenarios"


def _spec(tmp_path: Path, tuning: str) -> Path:
    p = tmp_path / "spec.toml"
    p.write_text(f'''
stop = 0.3
window = [0.2, 0.3]
[controllers.smc]
label = "SMC"
[errors.load]
signal = "sensor.F_L_sample"
minus = "reference.F_d"
[[cases]]
name = "p2"
scenarios = {{ smc = "{(SCEN / 'paper_smc_2hz.toml').as_posix()}" }}
errors = ["load"]
[[comparisons]]
name = "tuned"
tune = true
{tuning}
''')
    return p


GOOD = '''[tuning]
case = "p2"
objective = "e_rms"
evaluations = 5
population = 5
[tuning.variables.smc]
"controller.K" = { low = 1.0e5, high = 5.0e6, scale = "log" }
'''


@pytest.mark.parametrize("edit, message", [
    (('case = "p2"', 'case = "p3"'), r"\[tuning\] case: unknown case 'p3' \(known: p2\)"),
    (("[tuning.variables.smc]", "[tuning.variables.smx]"), r"unknown controller 'smx'.*did you mean 'smc'"),
    (('objective = "e_rms"', 'objective = "e_rns"'), r"\[tuning\] smc: objective 'e_rns': no metric 'e_rns'.*e_rms"),
    (('"controller.K"', '"controller.KK"'), r"parameter 'controller.KK'.*no variable 'KK'.*did you mean 'K'"),
    (('scale = "log"', 'scale = "log2"'), r"\[tuning.variables.smc\] 'controller.K': scale must be"),
    (('case = "p2"', 'case = "p2"\nnoisy = ["p2"]'), r"noisy cases need seed_parameter and seeds"),
])
def test_bad_tuning_spec_is_named(tmp_path, edit, message):
    with pytest.raises(ConfigError, match=message):
        make_report(_spec(tmp_path, GOOD.replace(*edit)), tmp_path / "out")
    assert not list((tmp_path / "out").glob("*.md"))
