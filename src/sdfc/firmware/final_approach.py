"""Final approach and hold at the end of a move: the steady-state strategy.

CALIBRATION.md: with low gains and Coulomb/static friction the joint often stops some Hall
counts short of (or past) the target, and raising the gains at rest makes it stick-slip against
the quantisation. This stage replaces the cascade's servo current once the command is at rest
and the joint is off its target count:

* TRACK: normal cascade. Enter the stage when the setpoint has been at rest (qd_d = qdd_d = 0)
  for ``settle_ticks`` and 0 < |error| <= ``window_counts`` Hall counts (error = target count -
  Hall count); with error 0, go straight to HOLD.
* APPROACH (creep): the joint is moved towards the target at a slow creep speed with the
  friction feedforward the SDFC already knows, ``dir * (k_v0 + k_s + k_v * v_creep)`` (the
  breakaway term fades with the Hall speed as in eq. 12's extension), plus a slow ramp
  (``ramp_a_per_s`` up to ``ramp_max_a``) that grows only while no Hall edge arrives, for the
  model's errors; each edge halves the ramp. Friction-dominated joints thus move count by count
  at a speed the friction curve sets, instead of breaking away with a wound-up integrator. With
  ``creep_interval_ticks`` (the creep speed as an edge interval) an edge halves the ramp only if
  it came sooner than that: a load the model does not know (a cable harness) then raises the
  current until the joint creeps at the creep speed, instead of slowing it down.
* COAST: at the edge that enters the target count the true angle is at the sector's border,
  half a resolution from its centre (which the Hall position reports). The creep current is kept
  for the time the last edge interval says the joint needs for half a sector (capped), so the
  joint comes to rest near the sector centre, not at its border; with ``target_fraction`` f (the
  target's place in its sector, in counts from the centre, [-0.5, 0.5]) for (0.5 + dir f) of a
  sector instead, so a target between two counts is met inside the sector (f = 0: the centre).
* HOLD: the stage's current bleeds towards zero with time constant ``bleed_tau_s``: static
  friction holds the joint, the SDFC's k_g * G_k holds gravity. An error of a count restarts the
  approach; an overshoot flips its direction.
* Any motion of the setpoint or an error beyond the window returns to TRACK; the caller then
  restarts the velocity PI from zero (the stage's current was friction feedforward, which the
  SDFC supplies itself once the setpoint moves).
"""
from __future__ import annotations

import math

TRACK, APPROACH, HOLD, COAST = 0, 1, 2, 3
MAX_COAST_TICKS = 300


class FinalApproach:
    """State machine of the final approach; :meth:`update` once per tick while enabled."""

    __slots__ = ("window_counts", "settle_ticks", "ramp_step_a", "ramp_max_a", "bleed", "creep_rad_s",
                 "state", "base_a", "ramp_a", "direction", "current_a", "arrivals", "coast_left",
                 "_last_error", "_ticks_since_edge")

    def __init__(self, window_counts: int, settle_ticks: int, ramp_a_per_s: float,
                 ramp_max_a: float, bleed_tau_s: float, dt_s: float, creep_rad_s: float = 0.02):
        self.configure(window_counts, settle_ticks, ramp_a_per_s, ramp_max_a, bleed_tau_s, dt_s, creep_rad_s)
        self.reset()

    def configure(self, window_counts, settle_ticks, ramp_a_per_s, ramp_max_a, bleed_tau_s, dt_s,
                  creep_rad_s=0.02) -> None:
        self.window_counts = window_counts
        self.settle_ticks = settle_ticks
        self.ramp_step_a = ramp_a_per_s * dt_s
        self.ramp_max_a = ramp_max_a
        self.bleed = math.exp(-dt_s / bleed_tau_s)
        self.creep_rad_s = creep_rad_s

    def reset(self) -> None:
        self.state = TRACK
        self.base_a = 0.0
        self.ramp_a = 0.0
        self.direction = 0
        self.current_a = 0.0
        self.arrivals = 0  # times the target count was reached by the stage
        self.coast_left = 0
        self._last_error = 0
        self._ticks_since_edge = 0

    def _start_approach(self, error_counts: int) -> None:
        self.state = APPROACH
        self.ramp_a = 0.0
        self.direction = 1 if error_counts > 0 else -1
        self._ticks_since_edge = 0

    def update(self, rest_ticks: int, error_counts: int, servo_current_a: float,
               creep_ff_a: float = 0.0, edge_interval_ticks: int = 0, target_fraction: float = 0.0,
               creep_interval_ticks: int = 0) -> int:
        """Advance one tick; returns the state. In APPROACH/COAST/HOLD use :attr:`current_a` as I_servo.

        ``rest_ticks``: ticks the setpoint has been at rest (0 while it moves);
        ``error_counts``: target Hall count - Hall count; ``servo_current_a``: the cascade's
        servo current of the last tick (kept as the base of the hold);
        ``creep_ff_a`` [A]: the friction feedforward magnitude for creeping (>= 0), from the SDFC
        gains and the Hall speed; ``edge_interval_ticks``: ticks between the last two Hall edges
        (0: unknown), for the coast to the sector centre; ``target_fraction``: where in the target's
        sector to stop, counts from its centre in [-0.5, 0.5] (0: the centre);
        ``creep_interval_ticks``: the creep speed's edge interval (0: every edge halves the ramp).
        """
        inside = rest_ticks >= self.settle_ticks and abs(error_counts) <= self.window_counts
        edge = error_counts != self._last_error
        self._last_error = error_counts
        if self.state == TRACK:
            if not inside:
                return TRACK
            self.base_a = 0.0
            if error_counts == 0:
                self.state = HOLD
                self.base_a = servo_current_a
            else:
                self._start_approach(error_counts)
        elif not inside:
            self.state = TRACK
            return TRACK
        elif self.state == APPROACH:
            if error_counts == 0:  # the edge that entered the target count
                self.arrivals += 1
                coast = (int(edge_interval_ticks * (0.5 + self.direction * target_fraction))
                         if edge_interval_ticks > 0 else 0)   # (f = 0: interval // 2)
                self.coast_left = min(coast, MAX_COAST_TICKS)
                self.state = COAST if self.coast_left > 0 else HOLD
                if self.state == HOLD:
                    self.base_a = 0.0
            elif (error_counts > 0) != (self.direction > 0):
                self._start_approach(error_counts)  # overshot: flip, restart
        elif self.state == COAST:
            if error_counts != 0:
                self._start_approach(error_counts)  # coasted out of the sector: approach again
            else:
                self.coast_left -= 1
                if self.coast_left <= 0:
                    self.state = HOLD
                    self.base_a = 0.0
        elif error_counts != 0:  # HOLD, pushed off the target count
            self._start_approach(error_counts)

        if self.state in (APPROACH, COAST):
            if self.state == APPROACH:
                if edge:
                    if creep_interval_ticks <= 0 or self._ticks_since_edge + 1 < creep_interval_ticks:
                        self.ramp_a *= 0.5     # (else: slower than the creep speed, keep the ramp)
                    self._ticks_since_edge = 0
                else:
                    self._ticks_since_edge += 1
                    r = self.ramp_a + self.ramp_step_a
                    self.ramp_a = r if r < self.ramp_max_a else self.ramp_max_a
            self.current_a = self.direction * (creep_ff_a + self.ramp_a)
        else:  # HOLD
            self.base_a *= self.bleed
            self.current_a = self.base_a
        return self.state
