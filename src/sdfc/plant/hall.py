"""Three digital Hall sensors of one motor (docs/INTERFACES.md, "Plant").

Electrical angle theta_e = pole_pairs * gear_ratio * q + pi/6 (mod 2*pi); sector s =
floor(theta_e / (pi/3)) in 0..5 gives the code ``A | B << 1 | C << 2`` from :data:`SECTOR_CODES`,
so positive joint motion runs 1 -> 3 -> 2 -> 6 -> 4 -> 5 -> 1 and q = n * resolution is the
centre of a sector. In sector units u = q / resolution + 1/2 (resolution = 2*pi / (6 p r)).

Each of the 6*p edges of one motor revolution is displaced by a fixed error (uniform within
+- ``hall_edge_error`` of a sector, drawn once from the plant's seed): sensor placement and
magnet pole irregularities.

Joint zero (issue 13): with ``phase_offset`` phi (fraction of a sector, [0, 1)) the joint's zero is
not at a sector centre: every edge moves by phi * resolution, u = q / resolution + 1/2 - phi, and
the code changes at q = (n + 1/2 + phi + edge error) * resolution. Valid codes only; 000 and 111 come from injected faults only
(:meth:`HallSensor.code` with a stuck line or a glitch).
"""
from __future__ import annotations

import math

from sdfc.errors import ConfigError

SECTOR_CODES = (1, 3, 2, 6, 4, 5)   # code of sector 0..5, positive direction
CODE_TO_SECTOR = {c: s for s, c in enumerate(SECTOR_CODES)}
LINE_NAMES = ("A", "B", "C")


class HallSensor:
    """Hall code of one joint from its true angle q [rad]."""

    __slots__ = ("resolution_rad", "edges_per_rev", "edge_errors", "_inv_res", "stuck_mask", "stuck_value",
                 "_lo", "_hi", "_code", "phase_offset")

    def __init__(self, pole_pairs: int, gear_ratio: float, edge_errors: list[float], phase_offset: float = 0.0):
        """edge_errors: 6*pole_pairs offsets, fraction of a sector, edge k = start of sector k;
        phase_offset: the sectors' shift against the joint zero, fraction of a sector in [0, 1)."""
        if not 0.0 <= phase_offset < 1.0:
            raise ConfigError(f"hall phase offset: must be in [0, 1) of a sector, got {phase_offset!r}")
        self.phase_offset = phase_offset
        self.edges_per_rev = 6 * pole_pairs
        if len(edge_errors) != self.edges_per_rev:
            raise ConfigError(f"need {self.edges_per_rev} edge errors, got {len(edge_errors)}")
        self.resolution_rad = 2.0 * math.pi / (self.edges_per_rev * gear_ratio)
        self._inv_res = 1.0 / self.resolution_rad
        self.edge_errors = list(edge_errors)
        self.stuck_mask = 0     # fault: bits forced ...
        self.stuck_value = 0    # ... to these values
        self._lo = self._hi = 0.0   # cache: q in [_lo, _hi) has the valid code _code
        self._code = 0

    def sector_index(self, q: float) -> int:
        """Unwrapped sector count n (sector n is centred on q = (n + phase_offset)*resolution, edge errors
        applied)."""
        u = q * self._inv_res + 0.5
        if self.phase_offset:
            u = u - self.phase_offset
        n = math.floor(u)
        frac = u - n
        errs = self.edge_errors
        m = n % self.edges_per_rev
        if frac < errs[m]:
            return n - 1
        if frac >= 1.0 + errs[(m + 1) % self.edges_per_rev]:
            return n + 1
        return n

    def sector_bounds(self, q: float) -> tuple[float, float, int]:
        """(lo, hi, code) of the sector at joint angle q [rad]: the valid code (no fault) holds for
        q in [lo, hi) [rad], edge errors applied. Callers cache it (:meth:`code`, ArmPlant)."""
        n = self.sector_index(q)
        res = self.resolution_rad
        errs = self.edge_errors
        m = n % self.edges_per_rev
        phi = self.phase_offset
        if phi:
            return ((n - 0.5 + errs[m] + phi) * res, (n + 0.5 + errs[(m + 1) % self.edges_per_rev] + phi) * res,
                    SECTOR_CODES[n % 6])
        return ((n - 0.5 + errs[m]) * res, (n + 0.5 + errs[(m + 1) % self.edges_per_rev]) * res,
                SECTOR_CODES[n % 6])

    def code(self, q: float) -> int:
        """Hall code 0..7 at joint angle q [rad] (stuck-line fault applied)."""
        if self._lo <= q < self._hi:   # still in the sector of the last call (the usual case)
            c = self._code
        else:
            self._lo, self._hi, c = self.sector_bounds(q)
            self._code = c
        if self.stuck_mask:
            c = (c & ~self.stuck_mask) | (self.stuck_value & self.stuck_mask)
        return c

    def set_stuck(self, line: int | None, value: int = 0) -> None:
        """Fault: Hall line 0/1/2 (A/B/C) stuck at value 0/1; ``None`` clears."""
        if line is None:
            self.stuck_mask = self.stuck_value = 0
            return
        if line not in (0, 1, 2) or value not in (0, 1):
            raise ConfigError(f"stuck Hall line must be 0..2 with value 0/1, got line={line!r} value={value!r}")
        self.stuck_mask = 1 << line
        self.stuck_value = value << line
