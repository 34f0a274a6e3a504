"""The trajectory plan: what the trajectory node sends and every driver samples itself each tick.

The paper's robot controller generates trajectories in its non-real-time task and a bridge hands
them to the 1 ms real-time side (section 5.3, Figure 14). Here the trajectory node plans a goal
once (:class:`sdfc.trajectory.Trajectory`: segments of constant-acceleration phases, exact in
closed form) and publishes the plan; each driver keeps the plans it received in a
:class:`PlanBuffer` and evaluates ``q_d, qd_d, qdd_d`` of tick k itself, so no setpoint message
crosses the network per tick, and a driver and an in-process run evaluate the very same floats.

Wire layout (:func:`pack`, :func:`unpack`; a list of float64, integers exactly representable)::

    [plan_id, epoch, t_begin_s, q_hold_rad x 7, n_segments, segment x n_segments]
    segment = [kind, t_start_s, q_start_rad x 7, delta_rad x 7, decel_1_s2, duration_s, s_end,
               q_end_rad x 7, n_phases, (t0_s, s0, v0_1_s, a_1_s2) x n_phases]

``kind``: 0 move, 1 dwell, 2 stop. ``plan_id`` grows by one per plan a trajectory node sends,
from the node's start time in microseconds since the Unix epoch (< 2**53, exact as a float64), so
that a restarted node's plans are newer than its predecessor's;
``epoch`` is the simulator epoch (reset count) the plan belongs to.

Rule of the buffer: a plan replaces everything that starts at or after its ``t_begin`` (a newer
goal, a stop, a hold supersede what was planned from then on); tick k is sampled from the newest
plan whose ``t_begin <= k * 1 ms``. Plans that can no longer be sampled are dropped.
"""
from __future__ import annotations

import bisect
import math
from typing import Sequence

from sdfc.errors import FrameError
from sdfc.trajectory import N_JOINTS, TICK_S, Segment, Trajectory, _Phase

TOPIC = "/sdfc/trajectory/plan"   # trajectory node -> drivers (transient local, reliable)
TOPIC_ACK = "/sdfc/trajectory/plan_ack"   # drivers -> orchestrators: [plan_id, joint_index...] on receipt
KINDS = ("move", "dwell", "stop")
_SEG_FIXED = 1 + 1 + 2 * N_JOINTS + 3 + N_JOINTS + 1   # kind .. n_phases


def trajectory_to_floats(traj: Trajectory) -> list[float]:
    """The trajectory's exact state as floats (:func:`trajectory_from_floats` restores it)."""
    out = [traj.t_begin, *traj.q_hold, float(len(traj.segments))]
    for s in traj.segments:
        out += [float(KINDS.index(s.kind)), s.t_start, *s.q_start, *s.delta, s.decel, s.duration, s.s_end,
                *s.q_end, float(len(s.phases))]
        for p in s.phases:
            out += [p.t0, p.s0, p.v0, p.a]
    return out


def _restore_segment(kind: str, t_start: float, q_start, delta, decel: float, duration: float, s_end: float,
                     q_end, phases: list[_Phase]) -> Segment:
    seg = Segment.__new__(Segment)
    seg.t_start, seg.q_start, seg.delta, seg.decel, seg.kind = t_start, tuple(q_start), tuple(delta), decel, kind
    seg.phases = tuple(phases)
    seg._phase_t0 = [p.t0 for p in phases]
    seg.duration, seg.s_end = duration, s_end
    seg.t_end = seg.t_start + duration
    seg.q_end = tuple(q_end)
    return seg


def trajectory_from_floats(data: Sequence[float]) -> tuple[Trajectory, int]:
    """(trajectory, number of floats read) from :func:`trajectory_to_floats`'s layout; FrameError
    on a malformed or non-finite array."""
    data = list(data)

    def take(i, n, what):
        if i + n > len(data):
            raise FrameError(f"plan: truncated in {what} (length {len(data)})")
        return data[i:i + n]

    if not all(math.isfinite(v) for v in data):
        raise FrameError("plan: a value is not finite")
    t_begin, = take(0, 1, "t_begin")
    q_hold = take(1, N_JOINTS, "q_hold")
    i = 1 + N_JOINTS
    n_seg, = take(i, 1, "n_segments")
    if n_seg != int(n_seg) or not 0 <= n_seg <= 10_000:
        raise FrameError(f"plan: n_segments {n_seg!r} is not a count")
    i += 1
    segments = []
    for _ in range(int(n_seg)):
        head = take(i, _SEG_FIXED, "segment")
        kind_i = head[0]
        if kind_i not in (0.0, 1.0, 2.0):
            raise FrameError(f"plan: segment kind {kind_i!r} is not 0, 1 or 2")
        t_start = head[1]
        q_start = head[2:2 + N_JOINTS]
        delta = head[2 + N_JOINTS:2 + 2 * N_JOINTS]
        decel, duration, s_end = head[2 + 2 * N_JOINTS:5 + 2 * N_JOINTS]
        q_end = head[5 + 2 * N_JOINTS:5 + 3 * N_JOINTS]
        n_ph = head[-1]
        if n_ph != int(n_ph) or not 0 <= n_ph <= 100:
            raise FrameError(f"plan: n_phases {n_ph!r} is not a count")
        i += _SEG_FIXED
        raw = take(i, 4 * int(n_ph), "phases")
        i += 4 * int(n_ph)
        phases = [_Phase(*raw[4 * k:4 * k + 4]) for k in range(int(n_ph))]
        if duration < 0.0 or (n_ph and phases[0].t0 != 0.0):
            raise FrameError("plan: a segment's duration or first phase is inconsistent")
        segments.append(_restore_segment(KINDS[int(kind_i)], t_start, q_start, delta, decel, duration, s_end,
                                         q_end, phases))
    starts = [s.t_start for s in segments]
    if starts != sorted(starts):   # (a continuation plan may hold segments that began before t_begin)
        raise FrameError("plan: segments are not in time order")
    return Trajectory(q_hold, t_begin, segments), i


def pack(plan_id: int, epoch: int, traj: Trajectory) -> list[float]:
    """``[plan_id, epoch, trajectory floats...]`` (module docstring)."""
    return [float(plan_id), float(epoch)] + trajectory_to_floats(traj)


def unpack(data: Sequence[float]) -> tuple[int, int, Trajectory]:
    """(plan_id, epoch, trajectory); FrameError says what is wrong."""
    if len(data) < 3 + N_JOINTS + 1:
        raise FrameError(f"plan: length {len(data)} is too short")
    plan_id, epoch = data[0], data[1]
    for name, v in (("plan_id", plan_id), ("epoch", epoch)):
        if not math.isfinite(v) or v != int(v) or v < 0:
            raise FrameError(f"plan: {name} {v!r} is not a non-negative integer")
    traj, n = trajectory_from_floats(data[2:])
    if 2 + n != len(data):
        raise FrameError(f"plan: {len(data) - 2 - n} trailing values")
    return int(plan_id), int(epoch), traj


class PlanBuffer:
    """The plans a driver holds, sampled per tick (the RT side of the paper's RT/non-RT bridge).

    Starts holding ``q_initial`` [rad] (the power-up posture) until the first plan. ``add`` and
    ``sample_tick`` are O(number of plans held), which is one or two in steady state.
    """

    def __init__(self, q_initial: Sequence[float]):
        self.q_initial = tuple(float(x) for x in q_initial)
        self.reset()

    def reset(self) -> None:
        """Back to holding the initial posture (a new simulator epoch)."""
        self._plans: list[Trajectory] = [Trajectory(self.q_initial, 0.0)]
        self._begins = [0.0]
        self.last_plan_id = -1
        self.plans_received = 0
        self.plans_late = 0        # arrived after their t_begin had been sampled
        self._last_sampled_t = -math.inf

    def add(self, plan_id: int, traj: Trajectory) -> bool:
        """Take a plan; False (ignored) for a plan id not newer than the last one."""
        if plan_id <= self.last_plan_id:
            return False
        self.last_plan_id = plan_id
        self.plans_received += 1
        if traj.t_begin <= self._last_sampled_t:
            self.plans_late += 1
        i = bisect.bisect_left(self._begins, traj.t_begin)
        del self._plans[i:], self._begins[i:]
        self._plans.append(traj)
        self._begins.append(traj.t_begin)
        return True

    def trajectory_at(self, t: float) -> Trajectory:
        """The plan in force at time ``t`` [s]; plans before it are dropped."""
        i = bisect.bisect_right(self._begins, t) - 1
        if i < 0:
            i = 0
        if i > 0:
            del self._plans[:i], self._begins[:i]
        return self._plans[0]

    def sample_tick(self, k: int) -> tuple[list[float], list[float], list[float]]:
        """``(q_d, qd_d, qdd_d)`` of tick ``k`` (t = k ms), lists of 7 [rad, rad/s, rad/s^2]."""
        t = k * TICK_S
        self._last_sampled_t = t
        return self.trajectory_at(t).sample(t)
