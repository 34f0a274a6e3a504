"""One current sensor per motor: magnitude only (section 2.1: the sign is not measured).

reading = ADC(g |i| + offset + drift*t + noise),  noise ~ N(0, sigma^2)                     (C1)

ADC: ``adc_bits`` over [0, full scale], round to the nearest code, clipped at both ends, in
amperes. g is the sensor's gain (``current_gain_ratio``, 1 = exact: the product is then |i| to the
bit). ``drift`` [A/s] is a fault (offset drift), 0 by default; t is the sim time [s].
"""
from __future__ import annotations

from sdfc.plant.params import CurrentSensorParams


class CurrentSensor:
    """Current-magnitude reading [A] of one motor."""

    __slots__ = ("gain", "offset_a", "noise_a", "lsb_a", "max_code", "drift_a_per_s")

    def __init__(self, p: CurrentSensorParams):
        self.gain = p.current_gain_ratio
        self.offset_a = p.current_offset_a
        self.noise_a = p.current_noise_a
        self.max_code = (1 << p.adc_bits) - 1
        self.lsb_a = p.adc_full_scale_a / self.max_code
        self.drift_a_per_s = 0.0

    def read(self, current_a: float, unit_noise: float, t_s: float) -> float:
        """(C1) for the signed winding current [A], a standard-normal sample and sim time [s]."""
        x = (current_a if current_a >= 0.0 else -current_a) * self.gain + self.offset_a + self.noise_a * unit_noise
        if self.drift_a_per_s:
            x += self.drift_a_per_s * t_s
        code = round(x / self.lsb_a)
        if code < 0:
            code = 0
        elif code > self.max_code:
            code = self.max_code
        return code * self.lsb_a
