"""PI controller with output limits and conditional-integration anti-windup.

    u = clip(kp * e + I, lo, hi),   I += ki * e * dt   unless the output is saturated and e
                                                     would push it further into saturation

The limits may change every tick (the velocity PI gets the room the SDFC current leaves under
the rated current; the current PI the room the voltage feedforward leaves under V_bus); the
integrator is kept inside the current limits, so it never holds more than the output can use
and leaves saturation as soon as the error changes sign.
"""
from __future__ import annotations


class PI:
    """u = clip(kp*e + integral, lo, hi) with conditional integration (anti-windup)."""

    __slots__ = ("kp", "ki", "dt", "integral", "saturated")

    def __init__(self, kp: float, ki: float, dt_s: float):
        self.kp = kp
        self.ki = ki
        self.dt = dt_s
        self.integral = 0.0
        self.saturated = 0  # +1 at the upper limit, -1 at the lower one, 0 inside

    def reset(self, integral: float = 0.0) -> None:
        self.integral = integral
        self.saturated = 0

    def update(self, e: float, lo: float, hi: float) -> float:
        """One step with error ``e`` and output limits [lo, hi] (lo <= hi); returns u."""
        p = self.kp * e
        u = p + self.integral
        if not ((u >= hi and e > 0.0) or (u <= lo and e < 0.0)):
            self.integral += self.ki * e * self.dt
        # keep the integrator inside the output range
        if self.integral > hi:
            self.integral = hi
        elif self.integral < lo:
            self.integral = lo
        u = p + self.integral
        if u >= hi:
            self.saturated = 1
            return hi
        if u <= lo:
            self.saturated = -1
            return lo
        self.saturated = 0
        return u
