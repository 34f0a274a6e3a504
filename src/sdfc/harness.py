"""In-process lock-step wiring of plant, drivers, trajectory and kinematics (no ROS).

One :meth:`Harness.step` is one 1 ms tick in exactly the order the ROS graph keeps
(docs/INTERFACES.md, "Lock-step tick order"), so an in-process run and a lock-step ROS run of
the same seed give the same numbers:

1. the plant's sensor frames for tick k (Hall codes, current magnitudes);
2. the setpoints of tick k (trajectory evaluated at t = k ms);
3. every joint's firmware tick, with the M_k/G_k that the kinematics computed at tick k-1
   when (k-1) is on the 20-tick grid (section 3.3), else the ones it already holds, and with
   ``feedforward_fn``'s currents when given (from the Hall positions before tick k and the
   setpoints of tick k; on the graph: model_feedforward_node, from driver_state(k-1));
4. the kinematics update from the sensed (Hall) pose of tick k when k is on the grid;
5. the plant advances one tick with the drivers' PWM duties.

Control code sees only sensor frames and commands; ground truth goes to the RunLog only.
"""
from __future__ import annotations

from typing import Callable, Sequence

from sdfc import bus
from sdfc.description import JOINTS
from sdfc.runlog import RunLog

SetpointFn = Callable[[int], tuple[Sequence[float], Sequence[float], Sequence[float]]]


class Kinematics:
    """The robot controller's 50 Hz task: normalised M_k, G_k (eq. 7, 8, section 4.1) of a pose."""

    def __init__(self, chain, normalisers: dict):
        from sdfc import model

        self._model = model
        self.chain = chain
        self.P_M = [normalisers[j][0] for j in JOINTS]
        self.P_G = [normalisers[j][1] for j in JOINTS]

    def __call__(self, q: Sequence[float]) -> tuple[list[int], list[int]]:
        M, G = self._model.mk_gk(self.chain, q)
        return self._model.normalise(M, self.P_M), self._model.normalise(G, self.P_G)


class Harness:
    """Plant + 7 firmware instances + setpoint source + kinematics, stepped tick by tick.

    ``feedforward_fn(tick, q_hall, q_d, qd_d, qdd_d) -> list of 7 currents [A]`` (optional) is an
    external current feedforward in place of the SDFC (used by the ``model`` compensator).
    """

    def __init__(self, plant, firmwares: Sequence, kinematics: Kinematics | None,
                 setpoint_fn: SetpointFn, log: RunLog | None = None,
                 kinematics_period_ticks: int = bus.KINEMATICS_PERIOD_TICKS,
                 feedforward_fn=None, record_every: int = 1):
        self.plant = plant
        self.firmwares = list(firmwares)
        self.kinematics = kinematics
        self.setpoint_fn = setpoint_fn
        self.log = log
        self.period = kinematics_period_ticks
        self.feedforward_fn = feedforward_fn
        self.record_every = record_every
        self._pending_dynamics = None  # (M_k, G_k) computed at tick k-1, applied at tick k
        self.last_outputs = None

    @property
    def tick(self) -> int:
        return self.plant.tick

    def step(self) -> None:
        k = self.plant.tick
        frames = self.plant.sensor_frames()
        q_d, qd_d, qdd_d = self.setpoint_fn(k)
        if self._pending_dynamics is not None:
            M_k, G_k = self._pending_dynamics
            for fw, m, g in zip(self.firmwares, M_k, G_k):
                fw.set_dynamics(m, g)
            self._pending_dynamics = None
        ff = None
        if self.feedforward_fn is not None:
            q_hall = [fw.q_hall_rad for fw in self.firmwares]
            ff = self.feedforward_fn(k, q_hall, q_d, qd_d, qdd_d)
        outs = []
        for j, fw in enumerate(self.firmwares):
            fr = frames[j]
            if ff is None:
                outs.append(fw.tick(fr.hall_code, fr.current_a, q_d[j], qd_d[j], qdd_d[j]))
            else:
                outs.append(fw.tick(fr.hall_code, fr.current_a, q_d[j], qd_d[j], qdd_d[j], i_ff_a=ff[j]))
        self.last_outputs = outs
        if self.kinematics is not None and k % self.period == 0:
            q_sensed = [o.q_hall_rad for o in outs]
            M_k, G_k = self.kinematics(q_sensed)
            self._pending_dynamics = (M_k, G_k)
            if self.log is not None:
                self.log.append("dynamics", bus.pack_dynamics(k, M_k, G_k, q_sensed))
        if self.log is not None and k % self.record_every == 0:
            self._record(k, frames, q_d, qd_d, qdd_d, outs)
        self.plant.step([o.duty for o in outs])

    def _record(self, k, frames, q_d, qd_d, qdd_d, outs) -> None:
        log = self.log
        log.append("sensor_frames", bus.pack_sensor_frames(k, [f.hall_code for f in frames],
                                                           [f.current_a for f in frames]))
        log.append("setpoints", bus.pack_setpoints(k, q_d, qd_d, qdd_d))
        log.append("driver_state", bus.pack_driver_state(k, [
            bus.DriverState(j, o.q_hall_rad, o.qd_filtered_rad_s, o.i_servo_a, o.i_sdfc_a, o.i_total_a,
                            o.i_measured_a, o.duty, int(o.status)) for j, o in enumerate(outs)]))
        t = self.plant.truth()
        log.append("ground_truth", bus.pack_ground_truth(k, t.q, t.qd, t.i_motor_a, t.tau_motor_joint_nm))

    def run(self, n_ticks: int, progress: Callable[[int], None] | None = None) -> None:
        for i in range(n_ticks):
            self.step()
            if progress is not None and i % 1000 == 0:
                progress(i)
