"""Sign of the single current sensor's reading: voltage method (paper) vs model method."""
import math
import random

import pytest

from sdfc.firmware.current_sign import VoltageSign, WindingObserver

R, L, K_E, DT, H = 1.2, 0.0012, 0.16, 0.001, 0.1


class Winding:
    """Test double of the motor winding: L di/dt = V - R*i - E, integrated in substeps."""

    def __init__(self, r=R, l=L):
        self.r, self.l, self.i = r, l, 0.0

    def step(self, v, e, n=20):
        h = DT / n
        for _ in range(n):
            self.i += (v - self.r * self.i - e) / self.l * h
        return self.i


def observer():
    return WindingObserver(R, L, K_E, DT, H, observer_tau_s=0.02, anchor_tau_s=0.05)


def run_crossing(e_v, v_of_k, n, seed=0, noise=0.02, r_true=R, l_true=L):
    """Drive the winding with V(k) at a constant back-EMF; returns per tick (true i, voltage sign, model sign)."""
    rnd = random.Random(seed)
    w, obs, vs = Winding(r_true, l_true), observer(), VoltageSign()
    obs.reset(e_v / K_E)  # the observer starts from the Hall back-EMF of the cruise speed
    v_prev, rows = 0.0, []
    for k in range(n):
        i_true = w.i
        m = abs(i_true) + abs(rnd.gauss(0.0, noise))
        # cruise at 60 deg/s on J1: the Hall timing only bounds the speed loosely
        obs.predict(v_prev, 0.0, 1.4 * e_v, e_v, 0.0)
        s_model = obs.model_sign(m, 0.0)
        obs.correct(v_prev, s_model * m)
        rows.append((i_true, vs.update(v_prev), s_model))
        v = v_of_k(k)
        w.step(v, e_v)
        v_prev = v
    return rows


def test_voltage_sign_follows_the_voltage_and_keeps_it_at_zero():
    vs = VoltageSign()
    assert vs.update(2.0) == 1.0
    assert vs.update(0.0) == 1.0
    assert vs.update(-0.1) == -1.0
    assert vs.update(0.0) == -1.0


@pytest.mark.parametrize("r_true,l_true", [(R, L), (1.5, 0.0005), (0.9, 0.003)])
def test_zero_crossing_against_back_emf_voltage_wrong_model_right(r_true, l_true):
    """At cruise (E = 12 V) the current goes from +0.5 A to -0.5 A while V stays positive."""
    e = 12.0

    def v_of_k(k):  # 300 ticks at +0.5 A, ramp over 400 ticks, 300 ticks at -0.5 A
        x = min(max((k - 300) / 400.0, 0.0), 1.0)
        return e + r_true * (0.5 - x)

    rows = run_crossing(e, v_of_k, 1000, r_true=r_true, l_true=l_true)
    neg = [(s_v, s_m) for i, s_v, s_m in rows if i < -2 * H]
    pos = [(s_v, s_m) for i, s_v, s_m in rows if i > 2 * H]
    assert len(neg) > 200 and len(pos) > 200
    # the paper's method is wrong for every clearly negative sample: V never goes negative
    assert all(s_v == 1.0 for s_v, _ in neg)
    # the model method keeps the sign right there ...
    assert sum(s_m == -1.0 for _, s_m in neg) >= 0.95 * len(neg)
    # ... and both are right while the current follows the voltage
    assert all(s_v == 1.0 for s_v, _ in pos)
    assert sum(s_m == 1.0 for _, s_m in pos) >= 0.95 * len(pos)


def test_both_methods_right_when_current_follows_the_voltage_at_rest():
    rows = run_crossing(0.0, lambda k: 0.6 * math.sin(2 * math.pi * k / 400.0), 800)
    clear = [(i, s_v, s_m) for i, s_v, s_m in rows if abs(i) > 2 * H]
    assert len(clear) > 300
    for i, s_v, s_m in clear:
        assert s_v == math.copysign(1.0, i) or abs(i) < 0.3  # the voltage leads the current by L/R
    assert sum(s_m == math.copysign(1.0, i) for i, _, s_m in clear) >= 0.95 * len(clear)


def test_self_consistent_wrong_state_is_undone_by_the_hall_bound():
    """At rest (Hall: |E| = 0) a wrong sign with E_hat off by 2*R*|i| is consistent but impossible."""
    obs = observer()
    v, i_true = 0.3, 0.25  # steady state at rest: i = V / R
    obs.reset(0.0)
    obs.e_hat = v + R * i_true      # the state that makes -|i| look right
    obs.i_est = -i_true
    obs.lock = 100
    signs = []
    for _ in range(200):
        obs.predict(v, 0.0, 0.0, 0.0, 0.0)  # after the edge timeout: standing still
        s = obs.model_sign(i_true, 0.0)
        obs.correct(v, s * i_true)
        signs.append(s)
    assert signs[-1] == 1.0
    assert sum(s == 1.0 for s in signs[-150:]) == 150
    assert abs(obs.e_hat) < 0.05


def test_tiny_readings_never_teach_the_observer():
    obs = observer()
    obs.reset(0.0)
    e0 = obs.e_hat
    for _ in range(100):
        obs.predict(0.01, -1.0, 1.0, 0.0, 0.0)
        s = obs.model_sign(0.5 * H, 0.0)
        obs.correct(0.01, s * 0.5 * H)
    assert obs.lock == 0
    assert abs(obs.e_hat - e0) < 1e-9 + abs(0.01)  # only the (zero) Hall pull acted
