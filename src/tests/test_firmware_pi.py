"""PI with output limits and anti-windup (sdfc.firmware.pi)."""
import pytest

from sdfc.firmware.pi import PI

DT = 0.001


def test_output_is_kp_e_plus_integral_inside_the_limits():
    pi = PI(2.0, 10.0, DT)
    u = pi.update(0.5, -100, 100)
    assert pi.integral == pytest.approx(10.0 * 0.5 * DT)
    assert u == pytest.approx(2.0 * 0.5 + 10.0 * 0.5 * DT)
    assert pi.saturated == 0


def test_output_clipped_and_integrator_stops_growing_while_saturated():
    pi = PI(1.0, 100.0, DT)
    history = []
    for _ in range(5000):
        u = pi.update(1.0, -3.0, 3.0)
        history.append(pi.integral)
    assert u == 3.0 and pi.saturated == 1
    assert max(history) <= 3.0               # never beyond what the output can use
    assert history[-1] == history[-1000]     # stopped growing


def naive_pi_ticks_to_leave_saturation(kp, ki, e_on, e_off, limit, n_on):
    """A PI without anti-windup (test reference): ticks until u < limit after the error reverses."""
    integral = 0.0
    for _ in range(n_on):
        integral += ki * e_on * DT
    for k in range(1, 100000):
        integral += ki * e_off * DT
        if min(limit, kp * e_off + integral) < limit:
            return k
    raise AssertionError


def test_recovers_quickly_after_long_saturation():
    pi = PI(1.0, 100.0, DT)
    for _ in range(5000):
        pi.update(1.0, -3.0, 3.0)
    ticks = 0
    while True:
        ticks += 1
        if pi.update(-0.5, -3.0, 3.0) < 3.0:
            break
    assert ticks <= 2
    assert naive_pi_ticks_to_leave_saturation(1.0, 100.0, 1.0, -0.5, 3.0, 5000) > 50 * ticks


def test_integrator_follows_shrinking_limits_and_integrates_back_out():
    pi = PI(0.0, 100.0, DT)
    for _ in range(2000):
        pi.update(1.0, -5.0, 5.0)
    assert pi.integral == 5.0
    assert pi.update(1.0, -2.0, 2.0) == 2.0 and pi.integral == 2.0
    # a negative error integrates out of the limit at once
    pi.update(-1.0, -2.0, 2.0)
    assert pi.integral < 2.0 and pi.saturated == 0


def test_reset_sets_the_integral():
    pi = PI(1.0, 1.0, DT)
    pi.update(5.0, -10, 10)
    pi.reset(0.7)
    assert pi.integral == 0.7 and pi.saturated == 0
