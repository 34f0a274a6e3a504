"""Power stage + three-phase BLDC motor of one joint, six-step commutated (motor side).

Electrical model (two phases conduct in six-step drive; R, L are line-to-line values):

    L di/dt = V - R*i - k_e*w_m,   V = duty * V_bus,   k_e = k_t [V*s/rad]        (M1)

integrated exactly over one tick with V and w_m held (w_m is the motor speed at the start of
the tick; the RL equation with constant input has the closed form
i(t) = i_inf + (i0 - i_inf)*exp(-t/tau), tau = L/R, i_inf = (V - k_e*w_m)/R). The power stage
limits |i| to its peak current by chopping: once |i| reaches the limit it is held there for the
rest of the tick (ideal cycle-by-cycle limit). The stage is four-quadrant with synchronous
rectification: duty 0 shorts the windings (V = 0), it does not let them float.

Torque at the motor shaft: tau_m = k_t * i * (1 + a*cos(6*p*theta_m))                      (M2)

a = commutation ripple fraction, p = pole pairs, theta_m = motor angle; the ripple has its
maxima at the sector centres (theta_m = n * 2*pi/(6p), where the Hall sector centres are, see
:mod:`sdfc.plant.hall`) and its minima at the commutation points. The factor is averaged
exactly over the angle the rotor sweeps in the tick.
"""
from __future__ import annotations

import math


class BldcMotor:
    """One motor + power stage. State: signed winding current ``i`` [A] (positive = positive torque)."""

    __slots__ = ("k_t", "resistance_ohm", "inductance_h", "bus_voltage_v", "current_limit_a", "ripple_fraction",
                 "pole_pairs", "dt", "i", "i_avg", "_decay", "_avg_gain", "_tau")

    def __init__(self, k_t: float, resistance_ohm: float, inductance_h: float, bus_voltage_v: float,
                 current_limit_a: float, ripple_fraction: float, pole_pairs: int, dt: float = 0.001):
        """k_t [N*m/A] (= k_e [V*s/rad]), R [ohm], L [H], V_bus [V], limit [A] (math.inf: none), dt [s]."""
        self.k_t = k_t
        self.resistance_ohm = resistance_ohm
        self.inductance_h = inductance_h
        self.bus_voltage_v = bus_voltage_v
        self.current_limit_a = current_limit_a
        self.ripple_fraction = ripple_fraction
        self.pole_pairs = pole_pairs
        self.dt = dt
        self._tau = inductance_h / resistance_ohm
        self._decay = math.exp(-dt / self._tau)                   # exp(-dt/tau)
        self._avg_gain = self._tau / dt * (1.0 - self._decay)     # mean of exp(-t/tau) over [0, dt]
        self.i = 0.0
        self.i_avg = 0.0

    @property
    def electrical_time_constant_s(self) -> float:
        """tau = L/R [s]."""
        return self._tau

    def reset(self, current_a: float = 0.0) -> None:
        self.i = current_a
        self.i_avg = current_a

    def advance(self, duty: float, w_motor: float) -> float:
        """Integrate (M1) over one tick; return the mean current over the tick [A], update ``i``.

        duty in [-1, 1] (clipped), w_motor [rad/s] at the motor shaft.
        """
        if duty > 1.0:
            duty = 1.0
        elif duty < -1.0:
            duty = -1.0
        r = self.resistance_ohm
        i_inf = (duty * self.bus_voltage_v - self.k_t * w_motor) / r
        i0 = self.i
        lim = self.current_limit_a
        if -lim <= i_inf <= lim:
            d = i0 - i_inf
            self.i = i_inf + d * self._decay
            self.i_avg = avg = i_inf + d * self._avg_gain
            return avg
        # chopping: the current heads beyond the limit; it rises to +-lim and is held there
        cap = lim if i_inf > 0.0 else -lim
        if (i0 >= cap) if cap > 0.0 else (i0 <= cap):
            self.i = self.i_avg = cap
            return cap
        dt = self.dt
        tau = self._tau
        ratio = (cap - i_inf) / (i0 - i_inf)          # exp(-t_hit/tau), in (0, 1)
        t_hit = -tau * math.log(ratio)
        if t_hit >= dt:
            d = i0 - i_inf
            self.i = i_inf + d * self._decay
            self.i_avg = avg = i_inf + d * self._avg_gain
            return avg
        charge = i_inf * t_hit + (i0 - i_inf) * tau * (1.0 - ratio) + cap * (dt - t_hit)
        self.i = cap
        self.i_avg = avg = charge / dt
        return avg

    def ripple_factor(self, theta_motor: float, w_motor: float) -> float:
        """Mean of (1 + a*cos(6*p*theta_m)) over the tick (M2), theta_m [rad], w_m [rad/s] (motor)."""
        a = self.ripple_fraction
        if a == 0.0:
            return 1.0
        k = 6.0 * self.pole_pairs
        x0 = k * theta_motor
        dx = k * w_motor * self.dt
        if -1e-9 < dx < 1e-9:
            return 1.0 + a * math.cos(x0)
        return 1.0 + a * (math.sin(x0 + dx) - math.sin(x0)) / dx

    def steady_speed(self, duty: float, load_torque_nm: float = 0.0, viscous_nms: float = 0.0) -> float:
        """Steady motor speed [rad/s] from (M1) with di/dt = 0 against a motor-side load.

        k_t*i = load + b*w and duty*V = R*i + k_e*w  ->  w = (k_t*V - R*load) / (k_t^2 + R*b).
        """
        v = duty * self.bus_voltage_v
        return (self.k_t * v - self.resistance_ohm * load_torque_nm) / (self.k_t ** 2 + self.resistance_ohm
                                                                        * viscous_nms)
