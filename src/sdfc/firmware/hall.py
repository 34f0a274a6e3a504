"""Hall decoding (3-bit code -> sector -> signed count) and edge-timing velocity.

Hall geometry (docs/INTERFACES.md): ``code = A | B << 1 | C << 2``; positive joint motion runs
the valid codes 1 -> 3 -> 2 -> 6 -> 4 -> 5 -> 1, i.e. sectors 0..5. The firmware's position is
``q_hall = count * resolution + origin`` with ``count`` the signed number of sector steps (count =
sector mod 6) and ``origin`` set at homing so that the sector the joint stands in is at the homing
angle q0 (:meth:`HallDecoder.home`): the Hall sectors' phase to the joint zero (where the magnet
sits on the shaft) is not known to the driver, so the code says nothing absolute below a sector,
and the sector the arm stands in is taken to be where the arm is known to stand. (With the sectors
centred on q = n * resolution, sim.yaml's arm, the origin is 0 at every keyframe.)

Per tick the decoder sees one code (the firmware samples the Hall lines once per 1 ms tick):

* a change of +-1 sector is one step (an edge);
* codes 0 and 7 are invalid (a broken wire or a glitch): flagged, counted, no motion;
* a change of 3 sectors is ambiguous (+3 or -3): flagged, counted, no motion;
* a change of 2 sectors is impossible at low speed: flagged, counted, no motion, unless
  ``accept_double_step`` and the velocity hint says at least half an edge per tick in that
  direction (fast joints such as J6 at 60 deg/s see ~1 edge per ms, so two edges can fall in
  one tick); accepted double steps are counted separately.

After an invalid jump the new sector becomes the reference (the count is not changed), so one
glitch costs at most 3 counts of absolute position; too many errors within a window latch the
Hall fault (``error_limit`` errors within ``error_window_ticks``).
"""
from __future__ import annotations

import math
from collections import deque

from sdfc.errors import FirmwareError

# sector of each 3-bit code; -1 = invalid (000, 111)
SECTOR_OF_CODE = (-1, 0, 2, 1, 4, 5, 3, -1)
# code of each sector 0..5 (positive motion order)
CODE_OF_SECTOR = (1, 3, 2, 6, 4, 5)


def sector_of_code(code: int) -> int:
    """Sector 0..5 of a valid code, -1 for 0, 7 or anything outside 0..7."""
    return SECTOR_OF_CODE[code] if 0 <= code <= 7 else -1


def code_of_count(count: int) -> int:
    """The Hall code seen at joint angle count * resolution (sector centre)."""
    return CODE_OF_SECTOR[count % 6]


class HallDecoder:
    """Signed Hall position count with error detection. One :meth:`update` per tick."""

    def __init__(self, resolution_rad: float, dt_s: float, accept_double_step: bool,
                 error_limit: int, error_window_ticks: int):
        self.resolution_rad = resolution_rad
        self.dt_s = dt_s
        self.accept_double_step = accept_double_step
        self.error_limit = error_limit
        self.error_window_ticks = error_window_ticks
        self.count = 0
        self.sector = -1
        self.origin_rad = 0.0        # position of count 0 [rad] (home)
        self.invalid_count = 0       # invalid codes seen since construction
        self.jump_count = 0          # impossible jumps seen since construction
        self.double_step_count = 0   # +-2 jumps accepted as two steps
        self.gap_steps = 0           # steps counted across ticks an emulated driver missed
        self.invalid = False         # this tick's code was invalid
        self.jump = False            # this tick's code was an impossible jump
        self._errors: deque[int] = deque()  # ticks of recent errors
        self._tick = 0

    def home(self, q0_rad: float, code: int, on_grid: bool = False, phase_sectors: float | None = None) -> None:
        """Set the count to the one nearest q0 whose sector matches ``code``, and the origin so that
        this count's position is q0 (a q0 within 1e-9 of a count of the grid: origin 0). With
        ``on_grid`` the origin is 0 (the count's own grid point): a driver re-homing on a running
        arm from its predecessor's last angles, which the code corrects by up to 3 sectors of
        motion meanwhile (driver_node's rejoin; the predecessor's origin is not known to it).

        Before, the position was the count's own grid point, which assumes the sectors centred on
        q = n * resolution: with the sectors at a phase o (fraction of a sector) to the joint zero,
        that was o of a count off (up to a whole one); taking q0 for the sector the joint stands in
        keeps it within half a count.

        ``phase_sectors`` (a commissioning measurement, ``sdfc tune --hall-calibration``; None: not
        measured): the sector with the code of count n is centred on (n + phase_sectors) *
        resolution [rad], phase in [-3, 3] sectors (the code pattern repeats every 6). Then the count
        is the one nearest q0 with the code's sector and its position is that sector's centre (origin
        phase * resolution): q0 needs to be right within +-3 sectors only, and ``on_grid`` changes
        nothing (the predecessor's origin was the same)."""
        s = sector_of_code(code)
        if s < 0:
            raise FirmwareError(f"cannot home on invalid Hall code {code!r} (valid: 1..6)")
        if not math.isfinite(q0_rad):
            raise FirmwareError(f"cannot home at non-finite angle {q0_rad!r} rad")
        if phase_sectors is not None:   # the sectors' measured phase: each count at its sector's centre
            n = round(q0_rad / self.resolution_rad - phase_sectors)
            n += ((s - n) % 6 + 3) % 6 - 3
            self.count = n
            self.origin_rad = phase_sectors * self.resolution_rad
            self.sector = s
            self.invalid = self.jump = False
            return
        n = round(q0_rad / self.resolution_rad)
        n += ((s - n) % 6 + 3) % 6 - 3  # nearest n' = n + d with n' = s (mod 6), d in -3..2
        frac = q0_rad / self.resolution_rad - n
        self.count = n
        self.origin_rad = frac * self.resolution_rad if (not on_grid and (frac > 1e-9 or frac < -1e-9)) else 0.0
        self.sector = s
        self.invalid = self.jump = False

    def clear_errors(self) -> None:
        """Forget the error window (after a fault reset)."""
        self._errors.clear()

    @property
    def fault(self) -> bool:
        """True when the errors within the window reached the limit."""
        return len(self._errors) >= self.error_limit

    def _error(self) -> None:
        self._errors.append(self._tick)

    def update(self, code: int, v_hint_rad_s: float = 0.0, elapsed_ticks: int = 1) -> int:
        """Decode one tick's code; returns the signed number of steps counted (0, +-1, +-2, +-3).

        ``v_hint_rad_s`` (the current velocity estimate) decides whether a +-2 jump is plausible.
        ``elapsed_ticks`` > 1: the code is the first one sampled after ticks the driver missed (an
        emulated driver that was late: a timing fault, counted by the wiring, never a sensor fault):
        a change of 2 sectors is two steps the short way, one of 3 sectors three steps in the
        direction of the velocity hint (none at rest), and neither counts as a Hall error.
        """
        s = self._sample(code, elapsed_ticks)
        if s < 0:
            return 0
        d = (s - self.sector) % 6
        if d == 0:
            return 0
        if elapsed_ticks > 1:   # sectors passed while the driver was late: motion, not an error
            step = (0, 1, 2, 3 if v_hint_rad_s > 0.0 else -3 if v_hint_rad_s < 0.0 else 0, -2, -1)[d]
            self.gap_steps += abs(step)
        elif d == 1 or d == 5:
            step = 1 if d == 1 else -1
        else:
            step = 2 if d == 2 else -2
            plausible = (d != 3 and self.accept_double_step
                         and v_hint_rad_s * step > 0.0
                         and abs(v_hint_rad_s) * self.dt_s >= 0.5 * self.resolution_rad)
            if not plausible:
                self.jump = True
                self.jump_count += 1
                self._error()
                self.sector = s  # new reference, no motion counted
                return 0
            self.double_step_count += 1
        self.sector = s
        self.count += step
        return step

    def _sample(self, code: int, elapsed_ticks: int) -> int:
        """Advance the error window by the ticks elapsed; the code's sector, -1 (flagged and
        counted) for an invalid code."""
        self._tick += elapsed_ticks
        errs = self._errors
        while errs and self._tick - errs[0] >= self.error_window_ticks:
            errs.popleft()
        self.invalid = self.jump = False
        s = SECTOR_OF_CODE[code] if 0 <= code <= 7 else -1
        if s < 0:
            self.invalid = True
            self.invalid_count += 1
            self._error()
        return s


class EdgeVelocity:
    """Velocity from the time between Hall edges [rad/s] (the low-speed estimate of section 2.1).

    At an edge: v = steps * resolution / (time since the previous edge). Between edges the
    estimate holds; once the time since the last edge exceeds the last interval, the joint is
    known to be slower than that, so |v| decays as resolution / (time since the last edge).
    After ``timeout_s`` without an edge v = 0. An edge in the opposite direction of the previous
    one (a reversal inside a sector) gives v = 0: the joint crossed the same boundary back.
    Times are in whole ticks: the Hall code is sampled once per tick.
    """

    def __init__(self, resolution_rad: float, dt_s: float, timeout_s: float):
        self.resolution_rad = resolution_rad
        self.dt_s = dt_s
        self.timeout_s = timeout_s
        self.reset()

    def reset(self) -> None:
        self.v_rad_s = 0.0
        self._ticks_since_edge = 0
        self._last_interval_s = math.inf  # no interval known: no decay until the timeout
        self._last_interval_ticks = 0
        self._last_steps = 0
        self._last_dir = 0

    def speed_interval_rad_s(self) -> tuple[float, float]:
        """(lo, hi) [rad/s]: the velocities the edge timing allows right now (signed, loose).

        Only upper bounds of the speed are trusted (a joint may stop right after an edge, and
        long intervals at low speed hide a deceleration):

        * no longer after an edge than the last interval of m ticks: between 0 and
          steps*resolution/((m-1)*dt) in the motion's direction (edge times are known to a tick);
        * later: the joint moved less than one sector since the last edge, so
          |v| < resolution/(t - dt) (either direction, it may have reversed);
        * after the timeout: standing still, (0, 0).
        """
        n = self._ticks_since_edge
        dt = self.dt_s
        t = n * dt
        if t > self.timeout_s:
            return 0.0, 0.0
        if t <= self._last_interval_s and self._last_interval_ticks > 0:
            m = self._last_interval_ticks
            fast = self._last_steps * self.resolution_rad / ((m - 1) * dt if m > 1 else 0.5 * dt)
            return (0.0, fast) if fast > 0.0 else (fast, 0.0)
        b = self.resolution_rad / (t - dt) if n > 1 else self.resolution_rad / (0.5 * dt)
        return -b, b

    def update(self, steps: int) -> float:
        """One tick with ``steps`` (signed edges this tick); returns the estimate [rad/s]."""
        self._ticks_since_edge += 1
        t = self._ticks_since_edge * self.dt_s
        if steps:
            direction = 1 if steps > 0 else -1
            if self._last_dir and direction != self._last_dir:
                self.v_rad_s = 0.0
                self._last_interval_s = math.inf
                self._last_interval_ticks = 0
            else:
                self.v_rad_s = steps * self.resolution_rad / t
                self._last_interval_s = t
                self._last_interval_ticks = self._ticks_since_edge
                self._last_steps = steps
            self._last_dir = direction
            self._ticks_since_edge = 0
        elif t > self.timeout_s:
            self.v_rad_s = 0.0
        elif t > self._last_interval_s:
            self.v_rad_s = self._last_dir * self.resolution_rad / t
        return self.v_rad_s
