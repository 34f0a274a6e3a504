"""First-order low-pass filters, with the velocity-adaptive cut-off of equation (2).

Section 2.1 puts three LPFs in the driver: on the velocity feedback, on the velocity
controller's output and on the current feedback (Figures 2-4). Equation (2) adapts the
filter's "sampling frequency" to the commanded velocity v: f_s = k_T * |v|. Here that frequency
is the filter's cut-off f_c, floored and capped:

    f_c = min(f_max, max(f_min, k_T * |v|))        # eq. (2), v = commanded joint velocity [rad/s]

(k_T in Hz per rad/s; the floor keeps the filter alive at rest, the cap keeps it below Nyquist.)

Discrete form (exact zero-order-hold discretisation of 1/(tau*s + 1), tau = 1/(2*pi*f_c)):

    alpha = 1 - exp(-2*pi*f_c*dt)
    y[k]  = y[k-1] + alpha * (x[k] - y[k-1])

so a step input reaches 1 - 1/e (63.2 %) of its height after tau = 1/(2*pi*f_c) seconds.
"""
from __future__ import annotations

import math

TWO_PI = 2.0 * math.pi


def alpha_of(f_c_hz: float, dt_s: float) -> float:
    """Smoothing factor of a first-order LPF with cut-off f_c at sample period dt."""
    return 1.0 - math.exp(-TWO_PI * f_c_hz * dt_s)


class AdaptiveLowPass:
    """y += alpha(f_c) * (x - y) with f_c = clip(k_T * |v|, f_min, f_max) (eq. 2).

    With ``k_t_hz_per_rad_s = 0`` it is a fixed-cut-off LPF at ``f_min_hz``.
    """

    __slots__ = ("k_t", "f_min", "f_max", "dt", "y", "f_c", "_alpha", "_f_cached")

    def __init__(self, k_t_hz_per_rad_s: float, f_min_hz: float, f_max_hz: float, dt_s: float,
                 y0: float = 0.0):
        self.dt = dt_s
        self.y = y0
        self.configure(k_t_hz_per_rad_s, f_min_hz, f_max_hz)

    def configure(self, k_t_hz_per_rad_s: float, f_min_hz: float, f_max_hz: float) -> None:
        """New constants; the filter state is kept."""
        self.k_t = k_t_hz_per_rad_s
        self.f_min = f_min_hz
        self.f_max = f_max_hz
        self._f_cached = -1.0
        self.f_c = f_min_hz
        self._alpha = 0.0

    def cutoff_hz(self, v_abs: float) -> float:
        """f_c of eq. (2) for a commanded speed |v| [rad/s]."""
        f = self.k_t * v_abs
        return self.f_min if f < self.f_min else (self.f_max if f > self.f_max else f)

    def update(self, x: float, v_abs: float = 0.0) -> float:
        """Filter one sample ``x`` with the cut-off set by ``v_abs`` = |commanded velocity|."""
        f = self.k_t * v_abs
        f = self.f_min if f < self.f_min else (self.f_max if f > self.f_max else f)
        if f != self._f_cached:
            self._f_cached = f
            self.f_c = f
            self._alpha = 1.0 - math.exp(-TWO_PI * f * self.dt)
        self.y += self._alpha * (x - self.y)
        return self.y
