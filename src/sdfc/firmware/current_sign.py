"""Sign of the single current sensor's reading (it measures only the magnitude |i|).

Section 2.1: the driver has one current sensor that gives |i|; the paper takes the sign from
the direction of the output voltage (:class:`VoltageSign`). That is wrong whenever the back-EMF
drives the current against the applied voltage: moving at +w with V > 0 but k_e*w > V (braking,
or a load that helps the motion) the true current (V - k_e*w)/R is negative while the voltage
says positive. Near such a zero crossing the current loop sees the wrong sign, pushes the
voltage the wrong way and oscillates (the paper's explanation of J2's 40 % E in Table 9).

The better method (``current_sign_method: model``, :meth:`WindingObserver.model_sign`) keeps
the voltage sign where it is right and overrides it where a winding model knows better. The
model is the exact discretisation of L di/dt = V - R*i - E over one tick (V, E held):

    i_pred[k] = a * i[k-1] + (1 - a) * (V[k-1] - E) / R,        a = exp(-dt*R/L)

E from the Hall velocity alone (k_e * w_motor) is not good enough: on J1 k_e*N is 12.8 V per
rad/s, so the few deg/s the filtered velocity lags in a deceleration are ~1 V, ~1 A of
prediction error. So E is *observed* (E_hat) from the samples it can trust - clearly above
zero (|i| > 2 * hysteresis) and explained by the prediction with the prediction's own sign
(|s*|i| - i_pred| < |i|/2 + hysteresis; the other sign is ~2*|i| away), or signed decisively
by the Hall bound below:

    E_meas = V[k-1] - R * (i[k] - a * i[k-1]) / (1 - a)        (= V - R*i in steady state)
    E_hat += g * (E_meas - E_hat),      g = 1 - exp(-dt / tau_E)

Between samples E_hat follows the commanded acceleration (hybrid approach (c):
dE/dt = k_e*N*qdd_d). The Hall edge timing bounds |E| from above: k_e*N times the fastest
speed consistent with the last edge interval (edge times are known to one tick), or
resolution/(t - dt) once no edge came for longer than that, or exactly 0 after the edge
timeout (EdgeVelocity.speed_interval_rad_s). With time constant tau_anchor E_hat is pulled
into that interval while it learns, and towards the Hall back-EMF k_e*N*v_edge while it cannot
(the more weakly, the wider the interval: by R*hysteresis / width). The bound is tight at low
speed and at rest, and it undoes the one state the magnitude cannot reveal: a wrong sign with
E_hat off by 2*R*|i| is self-consistent in steady state, but its implied back-EMF V + R*|i|
lies outside what the Hall edges allow.

Decision, per tick: (1) a clear reading whose two possible back-EMFs V -+ R*|i| fall clearly
on different sides of the Hall bound: physics decides; (2) a locked observer (its last
``LOCK_TICKS`` clear readings all explained) with |i_pred| > hysteresis: the prediction's sign,
which is what keeps the sign right through a zero crossing against the back-EMF; (3) else the
voltage sign. The magnitude always comes from the sensor. E_hat also serves the current loop as
the back-EMF feedforward (``back_emf_estimate: observer``): it has no filter lag, and R-model
errors are absorbed in it (it is V - R_nominal*i). The hysteresis should be 2-3 times the
sensor's noise (standard deviation).
"""
from __future__ import annotations

import math


class VoltageSign:
    """The paper's method: sign of the output voltage applied over the last tick (kept when V = 0)."""

    __slots__ = ("sign",)

    def __init__(self):
        self.sign = 1.0

    def reset(self) -> None:
        self.sign = 1.0

    def update(self, v_applied_v: float) -> float:
        if v_applied_v > 0.0:
            self.sign = 1.0
        elif v_applied_v < 0.0:
            self.sign = -1.0
        return self.sign


class WindingObserver:
    """Winding current prediction and back-EMF observer; see the module docstring.

    Units: R [ohm], L [H], k_e [V*s/rad] (motor side), w_motor [rad/s] (motor side), V [V], i [A].
    Per tick: :meth:`predict`, then a sign (:meth:`model_sign` or another method), then :meth:`correct`.
    """

    __slots__ = ("r", "k_e", "dt", "a", "g", "g_anchor", "hysteresis", "i_est", "i_pred", "e_hat", "e_lo",
                 "e_hi", "e_edge", "v_applied", "sign", "decisive", "predicted", "lock", "lock_ticks")

    LOCK_TICKS = 5

    def __init__(self, resistance_ohm: float, inductance_h: float, k_e_v_s_per_rad: float,
                 dt_s: float, hysteresis_a: float, observer_tau_s: float, anchor_tau_s: float):
        self.configure(resistance_ohm, inductance_h, k_e_v_s_per_rad, dt_s, hysteresis_a, observer_tau_s,
                       anchor_tau_s)
        self.reset()

    def configure(self, resistance_ohm, inductance_h, k_e_v_s_per_rad, dt_s, hysteresis_a, observer_tau_s,
                  anchor_tau_s) -> None:
        self.r = resistance_ohm
        self.k_e = k_e_v_s_per_rad
        self.dt = dt_s
        self.a = math.exp(-dt_s * resistance_ohm / inductance_h)
        self.g = 1.0 - math.exp(-dt_s / observer_tau_s)
        self.g_anchor = 1.0 - math.exp(-dt_s / anchor_tau_s)
        self.hysteresis = hysteresis_a
        self.lock_ticks = self.LOCK_TICKS

    def reset(self, w_motor_rad_s: float = 0.0) -> None:
        """Start from zero current and the back-EMF of the given motor speed [rad/s]."""
        self.i_est = 0.0
        self.i_pred = 0.0
        self.e_hat = self.e_lo = self.e_hi = self.e_edge = self.k_e * w_motor_rad_s
        self.v_applied = 0.0
        self.sign = 1.0
        self.decisive = False
        self.predicted = False
        self.lock = 0

    def predict(self, v_applied_v: float, e_lo_v: float, e_hi_v: float, e_edge_v: float,
                wd_motor_cmd_rad_s2: float) -> float:
        """Propagate over the last tick; returns i_pred [A].

        ``v_applied_v``: voltage applied over the last tick; ``e_lo_v``, ``e_hi_v``: the
        back-EMF interval the Hall edge timing allows (k_e * the edge speed interval, motor
        side); ``e_edge_v``: k_e * the edge velocity (motor side); ``wd_motor_cmd_rad_s2``:
        commanded acceleration (motor side).
        """
        e = self.e_hat + self.k_e * wd_motor_cmd_rad_s2 * self.dt
        self.e_lo, self.e_hi = e_lo_v, e_hi_v
        self.e_edge = e_lo_v if e_edge_v < e_lo_v else (e_hi_v if e_edge_v > e_hi_v else e_edge_v)
        self.e_hat = e
        self.v_applied = v_applied_v
        a = self.a
        i_pred = a * self.i_est + (1.0 - a) * (v_applied_v - e) / self.r
        self.i_pred = i_pred
        return i_pred

    def _outside(self, e: float) -> float:
        """Distance [V] of a back-EMF value from the Hall-timing interval (0 inside)."""
        return self.e_lo - e if e < self.e_lo else (e - self.e_hi if e > self.e_hi else 0.0)

    def model_sign(self, current_abs_a: float, i_command_a: float) -> float:
        """The model method's sign (+1.0 / -1.0) for this tick's sensor magnitude |i|.

        The voltage method's sign (that of V over the last tick), overridden where the model
        knows better:

        * if the sensor reads clearly above zero (> 2 * hysteresis) and one of the two back-EMFs
          the signs imply, E_s = V - R*s*|i|, lies clearly nearer the interval the Hall timing
          allows (by more than R * hysteresis and a quarter of the interval's width: the interval
          is not a hard bound while the speed changes; by R*|i| more against a locked observer),
          that sign (physics decides);
        * else, if the observer is locked (its last ``lock_ticks`` trusted samples were all
          consistent with its predictions) and |i_pred| > hysteresis, the prediction's sign;
          this is what keeps the sign right through a zero crossing against the back-EMF;
        * else the voltage sign (kept when V = 0).
        """
        h = self.hysteresis
        m = current_abs_a
        self.decisive = False
        self.predicted = False
        if m > 2.0 * h:
            rm = self.r * m
            d_plus = self._outside(self.v_applied - rm)
            d_minus = self._outside(self.v_applied + rm)
            margin = self.r * h
            w = 0.25 * (self.e_hi - self.e_lo)
            if w > margin:
                margin = w
            if self.lock >= self.lock_ticks:
                margin += rm  # overruling a locked observer takes more evidence
            if d_plus + margin < d_minus:
                self.sign, self.decisive = 1.0, True
                return self.sign
            if d_minus + margin < d_plus:
                self.sign, self.decisive = -1.0, True
                return self.sign
        i_pred = self.i_pred
        if self.lock >= self.lock_ticks and (i_pred > h or i_pred < -h):
            self.sign = 1.0 if i_pred > 0.0 else -1.0
            self.predicted = True
        elif self.v_applied > 0.0:
            self.sign = 1.0
        elif self.v_applied < 0.0:
            self.sign = -1.0
        return self.sign

    def hybrid_sign(self, current_abs_a: float, i_command_a: float) -> float:
        """The hybrid method's sign (+1.0 / -1.0): :meth:`model_sign` where the winding physics is
        decisive or a locked observer predicts; else the sign of the current command (kept while
        |command| <= hysteresis), not the voltage's.

        Where neither rule holds (small |i| near a zero crossing) the current loop keeps the
        current near its command, so the command's sign is the better guess and an error is
        bounded by the small |i|. The locked prediction must come first: when the current drifts
        through zero at speed with the command near zero (J2 lowering under gravity), the
        command's stale sign makes the current loop a positive feedback (the reading's sign is
        wrong, so the loop raises the voltage the current already follows), and the current ran
        away to several amperes before physics became decisive.
        """
        last = self.sign
        sign = self.model_sign(current_abs_a, i_command_a)
        if self.decisive or self.predicted:
            return sign
        h = self.hysteresis
        if i_command_a > h:
            sign = 1.0
        elif i_command_a < -h:
            sign = -1.0
        else:
            sign = last
        self.sign = sign
        return sign

    def correct(self, v_applied_v: float, i_signed_a: float) -> None:
        """Take the signed sample as the state and learn E from it, when it is trustworthy.

        Lock: the prediction explains the reading with its own sign
        (|sign(i_pred)*|i| - i_pred| < |i|/2 + hysteresis; the other sign is about 2*|i| away),
        counted over consecutive clear readings (> 2 * hysteresis). Trustworthy sample: clear,
        and either signed like the prediction and explained by it, or signed decisively by the
        Hall timing. Otherwise (a sign that may be wrong must never be learnt) the state stays
        the prediction and E_hat drifts towards the Hall back-EMF.
        """
        m = abs(i_signed_a)
        lo, hi = self.e_lo, self.e_hi
        i_pred = self.i_pred
        clear = m > 2.0 * self.hysteresis
        s_pred = 1.0 if i_pred >= 0.0 else -1.0
        explained = abs(s_pred * m - i_pred) < 0.5 * m + self.hysteresis
        if clear:
            self.lock = self.lock + 1 if explained else 0
        if clear and (self.decisive or (explained and (i_signed_a >= 0.0) == (s_pred > 0.0))):
            a = self.a
            e_meas = v_applied_v - self.r * (i_signed_a - a * self.i_est) / (1.0 - a)
            e = self.e_hat + self.g * (e_meas - self.e_hat)
            self.i_est = i_signed_a
            target = lo if e < lo else (hi if e > hi else e)  # keep it where the Hall timing allows
            self.e_hat = e + self.g_anchor * (target - e)
        else:  # not learning: drift towards the Hall back-EMF, the faster the narrower its interval
            e = self.e_hat
            self.i_est = i_pred
            width = hi - lo
            rh = self.r * self.hysteresis
            g = self.g_anchor if width <= rh else self.g_anchor * rh / width
            self.e_hat = e + g * (self.e_edge - e)
