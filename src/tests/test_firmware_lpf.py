"""Adaptive LPF of equation (2) (sdfc.firmware.lpf)."""
import math

import pytest

from sdfc.firmware.lpf import AdaptiveLowPass, alpha_of

DT = 0.001


def step_time_constant_s(f, v_abs):
    """Time for a unit step to reach 1 - 1/e."""
    for k in range(1, 100000):
        if f.update(1.0, v_abs) >= 1.0 - math.exp(-1.0):
            return k * DT
    raise AssertionError("never reached 63 %")


def test_alpha_is_the_exact_zoh_discretisation():
    assert alpha_of(10.0, DT) == pytest.approx(1.0 - math.exp(-2 * math.pi * 10.0 * DT))


@pytest.mark.parametrize("f_c", [1.0, 5.0, 25.0])
def test_step_response_time_constant_is_one_over_two_pi_fc(f_c):
    f = AdaptiveLowPass(0.0, f_c, f_c, DT)
    tau = 1.0 / (2 * math.pi * f_c)
    assert step_time_constant_s(f, 0.0) == pytest.approx(tau, abs=DT)


def test_cutoff_follows_k_t_times_commanded_speed_with_floor_and_ceiling():
    f = AdaptiveLowPass(7.5, 1.0, 25.0, DT)
    assert f.cutoff_hz(0.0) == 1.0                   # floor
    assert f.cutoff_hz(1.0) == pytest.approx(7.5)    # eq. (2): f = k_T * |v|
    assert f.cutoff_hz(2.0) == pytest.approx(15.0)
    assert f.cutoff_hz(10.0) == 25.0                 # ceiling


def test_time_constant_halves_when_the_commanded_speed_doubles():
    t1 = step_time_constant_s(AdaptiveLowPass(7.5, 0.1, 100.0, DT), 1.0)
    t2 = step_time_constant_s(AdaptiveLowPass(7.5, 0.1, 100.0, DT), 2.0)
    assert t1 == pytest.approx(1 / (2 * math.pi * 7.5), abs=DT)
    assert t2 == pytest.approx(t1 / 2, abs=DT)
    assert f_c_after(AdaptiveLowPass(7.5, 0.1, 100.0, DT), 2.0) == pytest.approx(15.0)


def f_c_after(f, v):
    f.update(0.0, v)
    return f.f_c


def test_configure_keeps_state():
    f = AdaptiveLowPass(0.0, 5.0, 5.0, DT)
    for _ in range(50):
        f.update(1.0)
    y = f.y
    f.configure(0.0, 50.0, 50.0)
    assert f.y == y
    f.update(1.0)
    assert f.y > y
