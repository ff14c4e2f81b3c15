"""Warnings inside a sweep's run: a run that fails carries its first warning in its error (a diverging loop's
numpy overflow tells why it failed) instead of printing it on the terminal; a run that succeeds still shows its
warnings, once per place, as Python shows them."""
from __future__ import annotations

import pytest

from cosim.studies.sweep import Sweep, run_sweep, shutdown_workers

GROWS = '''
import numpy as np
from cosim.core.python_component import PythonComponent


class Grows(PythonComponent):
    """y = x * x, squared every step from x0: overflows to inf (a numpy warning), then fails the finite check."""

    def __init__(self, name):
        super().__init__(name)
        self.declare("x0", "parameter", 2.0)
        self.declare("y", "output", 0.0)

    def exit_initialization(self):
        self._x = np.array([self.x0])

    def do_step(self, t, h):
        np.multiply(self._x, self._x, out=self._x)
        self.y = float(self._x[0])
'''


@pytest.fixture(scope="module", autouse=True)
def _stop_worker_pools():
    yield
    shutdown_workers()


def test_a_failed_runs_warning_is_in_its_error_and_a_good_runs_warning_is_shown(tmp_path, capsys):
    (tmp_path / "grows.py").write_text(GROWS)
    scenario = tmp_path / "s.toml"
    scenario.write_text('[experiment]\nstop = 0.2\nstep = 0.01\n[components.g]\nclass = "grows.py:Grows"\n')
    # x0 = 2: 2^(2^20) overflows within 20 steps; x0 = 1 stays 1 and ends ok
    summary = run_sweep(Sweep(scenario, grid={"g.x0": [2.0, 1.0]}, metrics={"y": "last(g.y)"}),
                        out_dir=tmp_path / "out")
    failed, ok = summary.iloc[0], summary.iloc[1]
    assert failed["status"] == "failed" and ok["status"] == "ok" and ok["y"] == 1.0
    assert "non-finite" in failed["error"]
    assert "before it: RuntimeWarning: overflow encountered in multiply (grows.py:" in failed["error"]
    assert "RuntimeWarning" not in capsys.readouterr().err


def test_a_warning_of_a_run_that_ends_ok_still_reaches_the_terminal(tmp_path):
    (tmp_path / "grows.py").write_text(GROWS.replace("np.multiply(self._x, self._x, out=self._x)",
                                                     "np.multiply(self._x, self._x, out=self._x)\n"
                                                     "        import warnings; warnings.warn('odd input')\n"
                                                     "        self._x[:] = 1.0"))
    scenario = tmp_path / "s.toml"
    scenario.write_text('[experiment]\nstop = 0.05\nstep = 0.01\n[components.g]\nclass = "grows.py:Grows"\n')
    with pytest.warns(UserWarning, match="odd input") as shown:
        summary = run_sweep(Sweep(scenario, grid={"g.x0": [3.0]}, metrics={"y": "last(g.y)"}),
                            out_dir=tmp_path / "o")
    assert list(summary["status"]) == ["ok"]
    assert len([w for w in shown if "odd input" in str(w.message)]) == 1    # once per place, not once per step
