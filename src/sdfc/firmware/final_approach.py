"""Final approach and hold at the end of a move (a hook for the steady-state problem).

CALIBRATION.md: with low gains and Coulomb/static friction the joint often stops a few Hall
counts short of the target (the servo current never reaches breakaway, or raising the gains at
rest makes it stick-slip against the 0.1875 deg quantisation). This stage replaces the velocity
PI's output once the command is at rest and the joint is within a few counts:

* TRACK: normal cascade. Enter the stage when the setpoint has been at rest (qd_d = qdd_d = 0)
  for ``settle_ticks`` and 0 < |error| <= ``window_counts`` Hall counts (error = target count -
  Hall count); with error 0, go straight to HOLD.
* APPROACH: servo current = base + dir * ramp, base = the servo current at entry, dir = sign of
  the error, ramp rising at ``ramp_a_per_s`` up to ``ramp_max_a``: a slow breakaway push that
  moves the joint by one count at a time without a velocity loop fighting the quantisation.
  The ramp is cut at the Hall edge that reaches the target count (-> HOLD); if an edge
  overshoots to the other side, the direction flips and the ramp restarts from 0.
* HOLD: on the target count, the ramp is gone and the held current bleeds towards zero with
  time constant ``bleed_tau_s`` (the integrator is bled: static friction holds the joint, the
  SDFC's k_g*G_k holds gravity). An error of one count restarts APPROACH from the held current.
* Any motion of the setpoint or an error beyond the window returns to TRACK; the caller then
  seeds the velocity PI's integrator with the stage's last current (bumpless).
"""
from __future__ import annotations

import math

TRACK, APPROACH, HOLD = 0, 1, 2


class FinalApproach:
    """State machine of the final approach; :meth:`update` once per tick while enabled."""

    __slots__ = ("window_counts", "settle_ticks", "ramp_step_a", "ramp_max_a", "bleed",
                 "state", "base_a", "ramp_a", "direction", "current_a", "arrivals")

    def __init__(self, window_counts: int, settle_ticks: int, ramp_a_per_s: float,
                 ramp_max_a: float, bleed_tau_s: float, dt_s: float):
        self.configure(window_counts, settle_ticks, ramp_a_per_s, ramp_max_a, bleed_tau_s, dt_s)
        self.reset()

    def configure(self, window_counts, settle_ticks, ramp_a_per_s, ramp_max_a, bleed_tau_s, dt_s) -> None:
        self.window_counts = window_counts
        self.settle_ticks = settle_ticks
        self.ramp_step_a = ramp_a_per_s * dt_s
        self.ramp_max_a = ramp_max_a
        self.bleed = math.exp(-dt_s / bleed_tau_s)

    def reset(self) -> None:
        self.state = TRACK
        self.base_a = 0.0
        self.ramp_a = 0.0
        self.direction = 0
        self.current_a = 0.0
        self.arrivals = 0  # times the target count was reached by the stage

    def _start_approach(self, base_a: float, error_counts: int) -> None:
        self.state = APPROACH
        self.base_a = base_a
        self.ramp_a = 0.0
        self.direction = 1 if error_counts > 0 else -1

    def update(self, rest_ticks: int, error_counts: int, servo_current_a: float) -> int:
        """Advance one tick; returns the state. In APPROACH/HOLD use :attr:`current_a` as I_servo.

        ``rest_ticks``: ticks the setpoint has been at rest (0 while it moves);
        ``error_counts``: target Hall count - Hall count; ``servo_current_a``: the cascade's
        servo current of the last tick (the entry value of the stage).
        """
        inside = rest_ticks >= self.settle_ticks and abs(error_counts) <= self.window_counts
        if self.state == TRACK:
            if not inside:
                return TRACK
            if error_counts == 0:
                self.state = HOLD
                self.base_a = servo_current_a
            else:
                self._start_approach(servo_current_a, error_counts)
        elif not inside:
            self.state = TRACK
            return TRACK
        elif self.state == APPROACH:
            if error_counts == 0:
                self.state = HOLD  # the edge that reached the target: cut the ramp
                self.ramp_a = 0.0
                self.arrivals += 1
            elif (error_counts > 0) != (self.direction > 0):
                self._start_approach(self.base_a, error_counts)  # overshot: flip, restart the ramp
        elif error_counts != 0:  # HOLD, pushed off the target count
            self._start_approach(self.base_a, error_counts)

        if self.state == APPROACH:
            r = self.ramp_a + self.ramp_step_a
            self.ramp_a = r if r < self.ramp_max_a else self.ramp_max_a
            self.current_a = self.base_a + self.direction * self.ramp_a
        else:  # HOLD
            self.base_a *= self.bleed
            self.current_a = self.base_a
        return self.state
