"""The shm channel's adaptive spinning: spin while it pays, block on the pipe when it does not, probe again."""
from __future__ import annotations

import itertools

import numpy as np
import pytest

from cosim.fmi.isolation import proxy as isolation
from cosim.master.execution import Execution, Experiment
from cosim.fmi.cosimulation import FMUComponent
from cosim.fmi.isolation.proxy import CREDIT_MAX, MISS_COST, PROBE_EVERY, IsolatedFMUComponent, SpinPolicy
from cosim.core.system import System


def test_policy_spins_while_spins_hit_and_blocks_after_misses() -> None:
    policy = SpinPolicy(1e-4)
    for _ in range(100):
        assert policy.spin_for() == 1e-4
        policy.hit()
    policy.missed()                               # one miss in a good run: still spinning
    assert policy.spin_for() == 1e-4
    misses = 0
    while policy.spin_for():
        policy.missed()
        misses += 1
    assert CREDIT_MAX - MISS_COST * (1 + misses) <= 0 < CREDIT_MAX - MISS_COST * misses   # credit used up
    blocked = 1                                   # the wait that ended the loop blocked
    while not policy.spin_for():
        blocked += 1
    assert blocked == PROBE_EVERY - 1             # then a probe: one spin in PROBE_EVERY waits


def test_failed_probes_back_off_and_settled_spinning_resets() -> None:
    policy = SpinPolicy(1e-4)
    for _ in range(2):
        policy.missed()
    gaps = []
    for _ in range(4):                              # every probe misses: the intervals double
        waits = 1
        while not policy.spin_for():
            waits += 1
        gaps.append(waits)
        policy.missed()
    assert gaps == [PROBE_EVERY, 2 * PROBE_EVERY, 4 * PROBE_EVERY, 8 * PROBE_EVERY]
    while not policy.spin_for():
        pass
    for _ in range(CREDIT_MAX):                     # a probe that hits, and spinning that settles
        policy.hit()
    assert policy.spin_for() and policy.interval == PROBE_EVERY


def test_fixed_spin_never_blocks(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("COSIM_ISOLATION_SPIN", "fixed")
    policy = SpinPolicy(1e-4)
    for _ in range(10):
        policy.missed()
    assert policy.spin_for() == 1e-4


def _run(system: System) -> np.ndarray:
    ex = Execution(system, Experiment(0.0, 0.2, 1e-3), record=["a.y", "b.y"])
    ex.execute()
    return ex.recorder.dataframe().to_numpy()


def test_steps_over_shm_and_over_the_pipe_mix_exactly(build_test_fmu, monkeypatch: pytest.MonkeyPatch) -> None:
    """The master switching between shm signalling and pipe messages mid-run gives the in-process result."""
    fmu = build_test_fmu("first_order_lag", "2.0")

    def system(isolated: bool) -> System:
        s = System()
        for name, params in (("a", {"T": 0.05, "u": 1.0}), ("b", {"T": 0.02})):
            s.add(IsolatedFMUComponent(name, fmu, parameters=params, channel="shm") if isolated
                  else FMUComponent(name, fmu, parameters=params))
        s.connect("a.y", "b.u")
        return s

    reference = _run(system(False))
    pattern = itertools.cycle([1e-4, 0.0, 0.0, 1e-4, 1e-4, 0.0, 1e-4])   # shm, pipe, pipe, shm, ...
    monkeypatch.setattr(isolation.SpinPolicy, "spin_for", lambda self: next(pattern))
    np.testing.assert_array_equal(_run(system(True)), reference)
