"""Event mode with early return against the exact bounce times of the behaviour the FMI project documents for
its BouncingBall 3.0 test FMU, run with our own model of it (tests/fmus/bouncing_ball_as_documented, written from
that documentation, not the Reference FMU): der(h) = v, der(v) = g = -9.81; when h <= 0, v := -e v (e = 0.7);
a rebound slower than v_min = 0.1 m/s rests (h := 0, v := 0). Exact solution: the first bounce at
t1 = sqrt(2 h0 / -g), the k-th rebound speed e^k (-g t1), each flight 2 v / -g; between bounces a parabola.
"""
from __future__ import annotations

import math
import textwrap

import pytest

from cosim.formats.load import load_scenario

G, E, V_MIN, H0 = -9.81, 0.7, 0.1, 1.0


def exact_bounces() -> list[tuple[float, float]]:
    """(time, rebound speed) of each bounce; 0 for the one where the ball comes to rest."""
    t = math.sqrt(2.0 * H0 / -G)
    v = -G * t * E
    bounces = []
    while v >= V_MIN:
        bounces.append((t, v))
        t += 2.0 * v / -G
        v *= E
    return bounces + [(t, 0.0)]


def exact_state(t: float) -> tuple[float, float]:
    """(h, v) at t."""
    if t < exact_bounces()[0][0]:
        return H0 + 0.5 * G * t * t, G * t
    tb, vb = [b for b in exact_bounces() if b[0] <= t][-1]
    s = t - tb
    return (vb * s + 0.5 * G * s * s, vb + G * s) if vb else (0.0, 0.0)


@pytest.fixture(scope="module")
def ball(build_test_fmu):
    return build_test_fmu("bouncing_ball_as_documented", "3.0")


@pytest.mark.parametrize("step", [0.5, 0.1, 0.03, 0.01])
def test_bounce_times_are_exact_at_any_communication_step(ball, tmp_path, step):
    path = tmp_path / "ball.toml"
    path.write_text(textwrap.dedent(f"""
        [experiment]
        stop = 3.0
        step = {step}
        event_mode = true
        [components.ball]
        fmu = "{ball}"
        [output]
        events = true
        """))
    execution = load_scenario(path).execution(csv=False)
    frame = execution.run()
    grid = [step * k for k in range(round(3.0 / step) + 1)]
    on_grid = [any(abs(t - g) < 1e-12 for g in grid) for t in frame["time"]]
    rows = frame[[not x for x in on_grid]]
    bounces = exact_bounces()
    assert len(bounces) == 11
    assert list(rows["time"]) == pytest.approx([t for t, _ in bounces for _ in (0, 1)], abs=1e-9)
    before, after = rows.iloc[0::2], rows.iloc[1::2]
    assert all(before["ball.h"].abs() < 1e-9) and all(before["ball.v"] < 0)
    assert list(after["ball.v"]) == pytest.approx([v for _, v in bounces], abs=1e-9)
    for _, row in frame[on_grid].iterrows():
        h, v = exact_state(row["time"])
        assert (row["ball.h"], row["ball.v"]) == pytest.approx((h, v), abs=1e-9)
    assert any("event mode (ball): 11 events handled, early return allowed" in n for n in execution.result.notes)
