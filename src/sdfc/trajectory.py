"""Trajectory generator: synchronised trapezoidal joint profiles along straight joint-space lines.

ROS-free. The robot controller's non-real-time task (section 5.3) that gives every 1 ms tick the
setpoints ``q_d, qd_d, qdd_d`` used by the drivers and by the SDFC, eq. (12).

Shape of a motion (section 6.1: "linear interpolation", acceleration 0.5 s, deceleration 1 s,
speed a fraction of 60 deg/s):

* A *segment* moves all joints along the straight line ``q(t) = q_start + delta * s(t)`` in joint
  space, where ``s`` is one scalar path parameter with a trapezoidal rate profile (accelerate,
  cruise, decelerate) from rest to rest. All joints therefore start and arrive together; the joint
  that needs the longest time at its speed sets the duration and the others are scaled.
* ``s`` has piecewise-constant acceleration, so ``q_d``, ``qd_d``, ``qdd_d`` are evaluated exactly
  in closed form at any time (no integration, no drift).
* A trajectory is a chain of segments. Each segment rests at its waypoint, so ``q_d`` and ``qd_d``
  are continuous at every join (``qdd_d`` steps, as in any trapezoid).
* Replacing a goal while moving (:meth:`TrajectoryGenerator.plan` with the running trajectory), a
  stop (:meth:`Trajectory.stopped`) and a hold (:meth:`Trajectory.held`) start from the current
  desired state. A replacement or a stop first *decelerates along the current line at the current
  segment's own deceleration* until rest (a segment whose initial velocity is non-zero), then the
  new goal's segments start from that point at rest. This is exact and simple, keeps ``q_d`` and
  ``qd_d`` continuous, never leaves the current segment's span (so never the work range), and
  never exceeds the running segment's limits; the price is a brief stop when the new goal lies
  ahead on the same line. A hold freezes ``q_d`` at once (``qd_d`` steps to 0; use a stop for a
  smooth halt).

Two ramp kinds: :class:`RampTimes` (accel and decel durations from rest to the segment's peak
speed, the paper's way) and :class:`RampAccels` (accel and decel limits per joint [rad/s^2]).
Timed goals (waypoints with ``time_from_start``, as trajectory_msgs/JointTrajectory gives them)
make each segment arrive exactly at its time; a segment that cannot fit its time within the
ramps and the joint limits is rejected with the reason. Untimed goals move at a speed fraction
of the nominal 60 deg/s.

Every goal is validated before any motion; :class:`sdfc.errors.TrajectoryError` says why not.
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import Sequence

from sdfc.description import JOINTS
from sdfc.errors import TrajectoryError

N_JOINTS = len(JOINTS)
TICK_S = 0.001  # one bus tick [s]; tick k is at t = k * TICK_S
NOMINAL_SPEED_RAD_S = math.radians(60.0)  # section 6.1.1: speed fractions are of 60 deg/s
DEFAULT_MAX_ACCELERATION_RAD_S2 = 4.0     # ~2x experiment 1's 60 deg/s in 0.5 s; config, not paper
_REL_TOL = 1e-9                           # slack on limit checks against float rounding

Vector = tuple[float, ...]


# --- limits and ramps ----------------------------------------------------------------------------
@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits, J1..J7 order: work range [rad], speed [rad/s], acceleration [rad/s^2]."""

    q_min: Vector
    q_max: Vector
    qd_max: Vector
    qdd_max: Vector

    def __post_init__(self):
        for name in ("q_min", "q_max", "qd_max", "qdd_max"):
            v = getattr(self, name)
            if len(v) != N_JOINTS or not all(math.isfinite(x) for x in v):
                raise TrajectoryError(f"JointLimits.{name} must be {N_JOINTS} finite numbers, got {v!r}")
        for j, lo, hi, vd, va in zip(JOINTS, self.q_min, self.q_max, self.qd_max, self.qdd_max):
            if not lo < hi:
                raise TrajectoryError(f"JointLimits: {j} work range min {lo} must be < max {hi}")
            if vd <= 0 or va <= 0:
                raise TrajectoryError(f"JointLimits: {j} speed and acceleration limits must be > 0")

    @classmethod
    def from_description(cls, qdd_max_rad_s2: Sequence[float] | float = DEFAULT_MAX_ACCELERATION_RAD_S2,
                         ) -> "JointLimits":
        """Work ranges (Table 8) and joint speed limits (Table 2) from sdfc_description;
        acceleration limits [rad/s^2] given (one value for all joints or 7)."""
        from sdfc import description

        ranges = description.load_work_ranges()
        motors = description.load_motors()
        if isinstance(qdd_max_rad_s2, (int, float)):
            qdd_max_rad_s2 = [float(qdd_max_rad_s2)] * N_JOINTS
        return cls(q_min=tuple(ranges[j][0] for j in JOINTS), q_max=tuple(ranges[j][1] for j in JOINTS),
                   qd_max=tuple(motors[j].max_joint_speed_rad_s for j in JOINTS),
                   qdd_max=tuple(float(a) for a in qdd_max_rad_s2))


@dataclass(frozen=True)
class RampTimes:
    """Accelerate from rest to the segment's peak speed in ``accel_s`` [s], decelerate from it to
    rest in ``decel_s`` [s] (experiment 1: 0.5 s and 1 s)."""

    accel_s: float = 0.5
    decel_s: float = 1.0

    def __post_init__(self):
        for name in ("accel_s", "decel_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise TrajectoryError(f"RampTimes.{name} must be a finite time > 0 s, got {v!r}")


@dataclass(frozen=True)
class RampAccels:
    """Accelerate and decelerate at these per-joint rates [rad/s^2] (the slowest joint of a
    segment sets the path's rate; the others are scaled)."""

    accel_rad_s2: Vector
    decel_rad_s2: Vector

    def __post_init__(self):
        for name in ("accel_rad_s2", "decel_rad_s2"):
            v = getattr(self, name)
            if len(v) != N_JOINTS or not all(math.isfinite(x) and x > 0 for x in v):
                raise TrajectoryError(f"RampAccels.{name} must be {N_JOINTS} finite rates > 0, got {v!r}")


Ramp = RampTimes | RampAccels


# --- goals -----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Goal:
    """A validated goal: waypoints in J1..J7 order [rad]; ``times_s`` = each waypoint's time from
    the goal's start [s] (strictly increasing), or None to move at ``speed_fraction`` of 60 deg/s."""

    positions: tuple[Vector, ...]
    times_s: Vector | None = None
    speed_fraction: float = 1.0
    ramp: Ramp | None = None  # None: the generator's default ramp


# --- segments ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Phase:
    t0: float   # phase start, from the segment start [s]
    s0: float   # path parameter at t0
    v0: float   # path rate at t0 [1/s]
    a: float    # constant path acceleration [1/s^2]


class Segment:
    """``q(t) = q_start + delta * s(t - t_start)``: a straight joint-space line with a scalar path
    profile of constant-acceleration phases, ending at rest at ``q_end``.

    ``decel`` [1/s^2] is the path deceleration a stop from inside this segment uses.
    """

    def __init__(self, t_start: float, q_start: Sequence[float], delta: Sequence[float], v0: float,
                 phases: Sequence[tuple[float, float]], decel: float, q_end: Sequence[float] | None = None,
                 kind: str = "move"):
        self.t_start = float(t_start)
        self.q_start = tuple(float(x) for x in q_start)
        self.delta = tuple(float(x) for x in delta)
        self.decel = float(decel)
        self.kind = kind
        built = []
        t = s = 0.0
        v = float(v0)
        for dur, a in phases:
            if dur <= 0.0:
                continue
            built.append(_Phase(t, s, v, a))
            s += v * dur + 0.5 * a * dur * dur
            v += a * dur
            t += dur
        self.phases = tuple(built)
        self._phase_t0 = [p.t0 for p in built]
        self.duration = t
        self.s_end = s
        self.t_end = self.t_start + t
        if q_end is None:
            q_end = [q0 + d * s for q0, d in zip(self.q_start, self.delta)]
        self.q_end = tuple(float(x) for x in q_end)

    @property
    def t_accel_end(self) -> float:
        """Time [s] the acceleration ends (period I -> II of section 6.2); t_start if none."""
        return self.t_start + sum(p_dur for p_dur, a in self._durations() if a > 0.0)

    @property
    def t_decel_start(self) -> float:
        """Time [s] the final deceleration starts (period II -> III); t_end if none."""
        last = self.phases[-1] if self.phases else None
        return self.t_start + last.t0 if last is not None and last.a < 0.0 else self.t_end

    def _durations(self):
        ends = [p.t0 for p in self.phases[1:]] + [self.duration]
        return [(e - p.t0, p.a) for p, e in zip(self.phases, ends)]

    def path_state(self, tau: float) -> tuple[float, float, float]:
        """(s, s', s'') at ``tau`` [s] from the segment start, 0 <= tau < duration."""
        p = self.phases[max(0, bisect.bisect_right(self._phase_t0, tau) - 1)]
        dt = tau - p.t0
        return p.s0 + p.v0 * dt + 0.5 * p.a * dt * dt, p.v0 + p.a * dt, p.a

    def sample(self, t: float) -> tuple[list[float], list[float], list[float]]:
        tau = t - self.t_start
        if tau >= self.duration:
            return list(self.q_end), [0.0] * N_JOINTS, [0.0] * N_JOINTS
        s, sd, sdd = self.path_state(max(tau, 0.0))
        return ([q0 + d * s for q0, d in zip(self.q_start, self.delta)],
                [d * sd for d in self.delta], [d * sdd for d in self.delta])

    def stop_segment(self, t: float) -> "Segment | None":
        """Decelerate to rest from this segment's state at ``t`` along the same line at ``decel``
        (None when it is at rest there)."""
        tau = t - self.t_start
        if tau >= self.duration:
            return None
        s, sd, _ = self.path_state(max(tau, 0.0))
        if sd <= 0.0:
            return None
        q = [q0 + d * s for q0, d in zip(self.q_start, self.delta)]
        return Segment(t, q, self.delta, sd, [(sd / self.decel, -self.decel)], self.decel, kind="stop")


class Trajectory:
    """Setpoints from ``t_begin`` on: holds ``q_hold`` until the first segment, runs the chain of
    contiguous segments, then holds the last segment's end. Evaluated exactly at any time."""

    def __init__(self, q_hold: Sequence[float], t_begin: float = 0.0, segments: Sequence[Segment] = ()):
        self.q_hold = tuple(float(x) for x in q_hold)
        if len(self.q_hold) != N_JOINTS:
            raise TrajectoryError(f"Trajectory needs {N_JOINTS} positions, got {len(self.q_hold)}")
        self.t_begin = float(t_begin)
        self.segments = tuple(segments)
        self._starts = [s.t_start for s in self.segments]

    @property
    def t_end(self) -> float:
        """Time [s] at which the last segment ends at rest (``t_begin`` when there is none)."""
        return self.segments[-1].t_end if self.segments else self.t_begin

    @property
    def duration(self) -> float:
        return self.t_end - self.t_begin

    @property
    def q_final(self) -> Vector:
        return self.segments[-1].q_end if self.segments else self.q_hold

    def _segment_at(self, t: float) -> Segment | None:
        i = bisect.bisect_right(self._starts, t) - 1
        return self.segments[i] if i >= 0 else None

    def sample(self, t: float) -> tuple[list[float], list[float], list[float]]:
        """``(q_d [rad], qd_d [rad/s], qdd_d [rad/s^2])`` at time ``t`` [s], lists of 7."""
        seg = self._segment_at(t)
        if seg is None:
            return list(self.q_hold), [0.0] * N_JOINTS, [0.0] * N_JOINTS
        return seg.sample(t)

    def sample_tick(self, k: int) -> tuple[list[float], list[float], list[float]]:
        """Setpoints of bus tick ``k``: the profile at t = k ms (docs/INTERFACES.md)."""
        return self.sample(k * TICK_S)

    def is_moving(self, t: float) -> bool:
        return t < self.t_end

    def progress(self, t: float) -> float:
        """Fraction 0..1 of the trajectory's time elapsed at ``t``."""
        if self.duration <= 0.0:
            return 1.0
        return min(1.0, max(0.0, (t - self.t_begin) / self.duration))

    def time_remaining(self, t: float) -> float:
        return max(0.0, self.t_end - t)

    def stopped(self, t: float) -> "Trajectory":
        """From ``t`` on: decelerate to rest at the running segment's deceleration, then hold."""
        q, _, _ = self.sample(t)
        seg = self._segment_at(t)
        stop = seg.stop_segment(t) if seg is not None else None
        return Trajectory(q, t, [stop] if stop is not None else [])

    def held(self, t: float) -> "Trajectory":
        """From ``t`` on: hold the desired position of ``t`` (velocity steps to zero)."""
        return Trajectory(self.sample(t)[0], t)


# --- the generator ------------------------------------------------------------------------------
class TrajectoryGenerator:
    """Validates goals against ``limits`` and plans them as synchronised trapezoid chains."""

    def __init__(self, limits: JointLimits, ramp: Ramp | None = None,
                 nominal_speed_rad_s: float = NOMINAL_SPEED_RAD_S):
        if not (math.isfinite(nominal_speed_rad_s) and nominal_speed_rad_s > 0):
            raise TrajectoryError(f"nominal speed must be > 0 rad/s, got {nominal_speed_rad_s!r}")
        self.limits = limits
        self.ramp = ramp if ramp is not None else RampTimes()
        self.nominal_speed_rad_s = float(nominal_speed_rad_s)

    # validation ---------------------------------------------------------------------------------
    def make_goal(self, joint_names: Sequence[str], positions: Sequence[Sequence[float]],
                  times_s: Sequence[float] | None = None,
                  velocities: Sequence[Sequence[float]] | None = None,
                  accelerations: Sequence[Sequence[float]] | None = None,
                  speed_fraction: float = 1.0, ramp: Ramp | None = None) -> Goal:
        """Check a goal given by joint names (any order) and reorder it to J1..J7.

        ``times_s``: each waypoint's time from start [s], strictly increasing and > 0, or None
        (or all zero, as an unset JointTrajectory.time_from_start) for speed-fraction motion.
        ``velocities`` / ``accelerations`` per waypoint may be empty or zero (each segment rests
        at its waypoint); they are checked for NaN and limits first. Raises TrajectoryError.
        """
        names = list(joint_names)
        seen = set()
        for n in names:
            if n not in JOINTS:
                raise TrajectoryError(f"unknown joint name {n!r} (the arm has {', '.join(JOINTS)})")
            if n in seen:
                raise TrajectoryError(f"joint name {n!r} is given twice")
            seen.add(n)
        missing = [j for j in JOINTS if j not in seen]
        if missing:
            raise TrajectoryError(f"missing joint names {', '.join(missing)} (a goal must name all {N_JOINTS} joints)")
        order = [names.index(j) for j in JOINTS]
        if len(positions) == 0:
            raise TrajectoryError("goal has no points")
        lim = self.limits
        out = []
        for i, p in enumerate(positions):
            p = list(p)
            if len(p) != len(names):
                raise TrajectoryError(f"point {i}: {len(p)} positions for {len(names)} joint names")
            for j, v in zip(names, p):
                if not _finite(v):
                    raise TrajectoryError(f"point {i}: {j} position {v!r} is not a finite number")
            for what, rows, cap, unit in (("velocity", velocities, lim.qd_max, "rad/s"),
                                          ("acceleration", accelerations, lim.qdd_max, "rad/s^2")):
                row = list(rows[i]) if rows is not None and i < len(rows) and rows[i] is not None else []
                if not row:
                    continue
                if len(row) != len(names):
                    raise TrajectoryError(f"point {i}: {len(row)} {what} values for {len(names)} joint names")
                for j, v in zip(names, row):
                    if not _finite(v):
                        raise TrajectoryError(f"point {i}: {j} {what} {v!r} is not a finite number")
                    k = JOINTS.index(j)
                    if abs(v) > cap[k]:
                        raise TrajectoryError(f"point {i}: {j} {what} {v:.6g} {unit} is beyond its limit "
                                              f"{cap[k]:.6g} {unit}")
                if any(v != 0.0 for v in row):
                    raise TrajectoryError(f"point {i}: non-zero {what} values are not supported (each segment "
                                          f"is a trapezoid that rests at its waypoint); leave them empty or zero")
            q = tuple(float(p[k]) for k in order)
            for k, j in enumerate(JOINTS):
                if not lim.q_min[k] <= q[k] <= lim.q_max[k]:
                    raise TrajectoryError(
                        f"point {i}: {j} position {math.degrees(q[k]):.4g} deg is outside its work range "
                        f"{math.degrees(lim.q_min[k]):.4g} .. {math.degrees(lim.q_max[k]):.4g} deg")
            out.append(q)
        times = None
        if times_s is not None:
            ts = [float(t) for t in times_s]
            if len(ts) != len(out):
                raise TrajectoryError(f"{len(ts)} times for {len(out)} points")
            for i, t in enumerate(ts):
                if not math.isfinite(t):
                    raise TrajectoryError(f"point {i}: time_from_start {t!r} is not finite")
            if any(t != 0.0 for t in ts):
                prev = 0.0
                for i, t in enumerate(ts):
                    if not t > prev:
                        raise TrajectoryError(
                            f"point {i}: time_from_start {t:.6g} s is not after {'the start' if i == 0 else f'point {i - 1} ({prev:.6g} s)'} "
                            f"(times must increase strictly; all zero means speed-fraction motion)")
                    prev = t
                times = tuple(ts)
        if not (_finite(speed_fraction) and speed_fraction > 0):
            raise TrajectoryError(f"speed fraction must be a finite number > 0, got {speed_fraction!r}")
        return Goal(tuple(out), times, float(speed_fraction), ramp)

    # planning -----------------------------------------------------------------------------------
    def plan(self, goal: Goal, t0: float, current: Trajectory | Sequence[float]) -> Trajectory:
        """Plan ``goal`` starting at time ``t0`` [s] from ``current``'s desired state at ``t0``
        (a running Trajectory, or a position at rest). Raises TrajectoryError (no motion)."""
        if isinstance(current, Trajectory):
            q_now, _, _ = current.sample(t0)
            stop = current.stopped(t0)
        else:
            q_now = [float(x) for x in current]
            if len(q_now) != N_JOINTS:
                raise TrajectoryError(f"start position needs {N_JOINTS} values, got {len(q_now)}")
            stop = Trajectory(q_now, t0)
        ramp = goal.ramp if goal.ramp is not None else self.ramp
        segments = list(stop.segments)  # deceleration to rest from the current velocity, if any
        t = stop.t_end
        q = stop.q_final
        for i, target in enumerate(goal.positions):
            duration = None
            if goal.times_s is not None:
                duration = t0 + goal.times_s[i] - t
                if duration <= 0.0:
                    raise TrajectoryError(
                        f"segment {i} (to point {i}): no time left: it must end {goal.times_s[i]:.6g} s after "
                        f"the start but the previous motion ends at {t - t0:.6g} s")
            seg = self._segment(i, t, q, target, ramp, goal.speed_fraction, duration)
            if seg.duration > 0.0:  # an untimed point equal to the previous one adds nothing
                segments.append(seg)
                t, q = seg.t_end, seg.q_end
        return Trajectory(q_now, t0, segments)

    def _segment(self, i: int, t: float, q0: Vector, q1: Vector, ramp: Ramp, fraction: float,
                 duration: float | None) -> Segment:
        delta = [b - a for a, b in zip(q0, q1)]
        moving = [k for k in range(N_JOINTS) if delta[k] != 0.0]
        where = f"segment {i} (to point {i})"
        if not moving:  # a dwell: hold the waypoint for its time
            return Segment(t, q0, delta, 0.0, [(duration or 0.0, 0.0)], 1.0, q_end=q1, kind="dwell")
        lim = self.limits
        # path-rate caps: s' <= v_j / |delta_j| for every joint, the slowest joint decides
        if isinstance(ramp, RampTimes):
            Ta, Td = ramp.accel_s, ramp.decel_s
            if duration is None:
                V = min(min(fraction * self.nominal_speed_rad_s, lim.qd_max[k]) / abs(delta[k]) for k in moving)
                V = min(V, 2.0 / (Ta + Td))  # too short to reach the speed: triangle, same ramp times
            else:
                if duration < Ta + Td:
                    raise TrajectoryError(f"{where}: duration {duration:.6g} s is shorter than accel time + "
                                          f"decel time = {Ta + Td:.6g} s")
                V = 1.0 / (duration - 0.5 * (Ta + Td))
            A, D = V / Ta, V / Td
        else:
            A = min(ramp.accel_rad_s2[k] / abs(delta[k]) for k in moving)
            D = min(ramp.decel_rad_s2[k] / abs(delta[k]) for k in moving)
            kk = 1.0 / A + 1.0 / D
            if duration is None:
                V = min(min(fraction * self.nominal_speed_rad_s, lim.qd_max[k]) / abs(delta[k]) for k in moving)
                V = min(V, math.sqrt(2.0 / kk))  # too short to reach the speed: triangle
            else:
                disc = duration * duration - 2.0 * kk
                if disc < 0.0:
                    raise TrajectoryError(f"{where}: duration {duration:.6g} s is shorter than the "
                                          f"{math.sqrt(2.0 * kk):.6g} s the acceleration limits need")
                V = 2.0 / (duration + math.sqrt(disc))  # slowest trapezoid that ends exactly on time
            Ta, Td = V / A, V / D
        Tc = max(0.0, 1.0 / V - 0.5 * (Ta + Td))  # s(T) = V * (Ta/2 + Tc + Td/2) = 1
        for k in moving:
            qd_peak = abs(delta[k]) * V
            if qd_peak > lim.qd_max[k] * (1 + _REL_TOL):
                raise TrajectoryError(f"{where}: {JOINTS[k]} would need {qd_peak:.6g} rad/s, beyond its "
                                      f"velocity limit {lim.qd_max[k]:.6g} rad/s")
            qdd_peak = abs(delta[k]) * max(A, D)
            if qdd_peak > lim.qdd_max[k] * (1 + _REL_TOL):
                raise TrajectoryError(f"{where}: {JOINTS[k]} would need {qdd_peak:.6g} rad/s^2, beyond its "
                                      f"acceleration limit {lim.qdd_max[k]:.6g} rad/s^2")
        if duration is not None:  # the float sum of phases may differ from duration by rounding
            Tc = max(0.0, duration - Ta - Td)
        return Segment(t, q0, delta, 0.0, [(Ta, A), (Tc, 0.0), (Td, -D)], D, q_end=q1)


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
