"""The paper's experiments (section 4.3 and 6) on the simulated arm, in-process (ROS-free).

A :class:`Session` is one simulated arm driven by seven emulated drivers under one compensator
(:mod:`sdfc.compensators`): ``sdfc`` (eq. 12 plus the project's extensions, with the tuned gains),
``none`` (the low-gain servo loops alone, with velocity feedforward), ``model`` (the full
rigid-body model, Pinocchio RNEA with the URDF's parameters, as a current feedforward in place of
the SDFC: what a user would pick instead) or ``sdfc-paper`` (the paper's system exactly: eq. (12),
the paper profile's firmware and the gains tuned with it). Sessions move
the arm with the trajectory generator and write ``move`` / ``measure`` events into the RunLog
from which :mod:`sdfc.metrics` computes the figures.

Experiments:
  phase        Figure 12: J1 0 -> 90 deg at 60 deg/s, the dynamic error and the delay.
  single-axis  experiment 1: random targets per joint in Table 8's range, accel 0.5 s,
               decel 1 s, speeds 20-100 % of 60 deg/s in 10 % steps; steady-state errors.
  multi-axis   experiment 2: P1 -> P2 -> P3 -> P4 cycles at 60 deg/s; steady-state errors.
  efficiency   experiment 3: each joint 0 -> 90 deg at 60 deg/s (J2: 0 -> -90 deg, its range),
               E of eq. (16) in periods I (accel), II (constant speed), III (decel).

In-service adaptation (``friction_adaptation=True``, ``--friction-adaptation``: the friction scale
lambda; ``gravity_adaptation=True``, ``--gravity-adaptation``: the gravity scale mu; the project's
extension, joint_firmware.py step 8a): the experiment's arm first goes through
:func:`service_warm_up` with the adaptation on, and what each joint's firmware learned is carried
into the experiment's drivers, as a driver keeps what it learned while powered (or a user writes
it into the ``friction_scale`` / ``gravity_scale`` parameters); the adaptation stays on during the
experiment. The warm-up is its own motion (no experiment's targets) on a separate
session of the same arm (same plant file and seed); its log is not in the experiment's.
"""
from __future__ import annotations

import math
import pathlib
import random
import time
from dataclasses import dataclass, field

from sdfc import bus, compensators, description, metrics
from sdfc import trajectory as tj
from sdfc.description import JOINTS
from sdfc.errors import ConfigError
from sdfc.harness import Harness, Kinematics
from sdfc.rigid_body_feedforward import RigidBodyFeedforward
from sdfc.runlog import RunLog

COMPENSATORS = compensators.COMPENSATORS
EXPERIMENTS = ("phase", "single-axis", "multi-axis", "efficiency")
TICK_S = bus.TICK_S
SETTLE_S = 1.0     # wait after a trajectory ends before measuring the steady state [s]
MEASURE_S = 0.2    # steady-state window [s]
# in-service adaptation: the rates when on [1/s] (compensators.py; the warm-up gives each joint
# 1.7-3.7 s of steady motion) and the warm-up's motion
FRICTION_ADAPT_RATE_PER_S = compensators.FRICTION_ADAPT_RATE_PER_S
GRAVITY_ADAPT_RATE_PER_S = compensators.GRAVITY_ADAPT_RATE_PER_S
WARM_UP_SWING_DEG = 90.0     # each joint from home to +this, to -this and back, within its range
WARM_UP_SPEED_FRACTION = 0.75   # of 60 deg/s: 45 deg/s, a speed no experiment of the paper's moves at
WARM_UP_MARGIN_DEG = 5.0     # kept from the work range's ends


def default_gains_path(compensator: str = "sdfc") -> pathlib.Path:
    """The committed SDFC gains (SI, Table 6's layout) written by ``sdfc tune``: the tuned ones,
    or for ``sdfc-paper`` the paper profile's (``sdfc tune --compensator sdfc-paper``)."""
    return compensators.gains_file(compensator)


@dataclass
class Session:
    """One simulated arm + drivers + controller, stepped in-process in lock-step.

    ``gains_path`` None: the compensator's committed gains file when present
    (:func:`sdfc.compensators.default_gains_path`), else Table 6. ``firmware_overrides``
    ({joint or "*": {field: value}}) apply on top of the compensator's own firmware fields
    (:func:`sdfc.compensators.firmware_overrides`, e.g. the paper profile).
    """

    compensator: str = "sdfc"
    seed: int = 0
    keyframe: str = "home"
    gains_path: pathlib.Path | None = None
    firmware_overrides: dict = field(default_factory=dict)
    plant_params: object = None
    record_every: int = 1

    def __post_init__(self):
        from sdfc.firmware import config as fw_config
        from sdfc.firmware.kernel import make_firmware
        from sdfc.plant.arm import ArmPlant
        from sdfc import urdf

        profile = compensators.firmware_overrides(self.compensator)   # ConfigError if unknown
        gains = self.gains_path
        if gains is None:
            gains = compensators.default_gains_path(self.compensator)
        self.gains_path = gains
        self.plant = ArmPlant(self.plant_params, seed=self.seed, keyframe=self.keyframe)
        self.motors = description.load_motors()
        # homing reference: what a driver knows at power-up, the posture the arm was started in (its
        # keyframe, as driver_node's initial_keyframe), never the simulator's truth; with the Hall
        # code each firmware takes the nearest count that matches it
        q0 = list(description.load_postures()[self.keyframe])
        frames = self.plant.sensor_frames()
        self.firmwares = []
        for j, name in enumerate(JOINTS):
            over = dict(profile)
            over.update(self.firmware_overrides.get(name, {}))
            over.update(self.firmware_overrides.get("*", {}))
            if not compensators.sdfc_enabled(self.compensator):
                over["sdfc_enabled"] = False
            cfg = fw_config.load(name, overrides=over, gains_path=gains)
            fw = make_firmware(cfg)   # compiled when available (bit-identical to JointFirmware)
            fw.home(q0[j], frames[j].hall_code)
            self.firmwares.append(fw)
        chain = urdf.load_chain(description.urdf_path())
        self.kinematics = Kinematics(chain, description.load_normalisers())
        self.generator = tj.TrajectoryGenerator(tj.JointLimits.from_description(), tj.RampTimes(0.5, 1.0))
        self.q_home = list(q0)
        self.traj = tj.Trajectory([fw.q_hall_rad for fw in self.firmwares], 0.0)
        self.log = RunLog(meta={"compensator": self.compensator, "seed": self.seed,
                                "keyframe": self.keyframe, "gains": description.display_path(gains) if gains else "table6"})
        ff = None
        if self.compensator == "model":   # the same identified friction as the SDFC's (the gains file's)
            ff = RigidBodyFeedforward(self.motors, gains=description.load_sdfc_gains(gains) if gains
                                      else description.gains_from_table6())
        self.harness = Harness(self.plant, self.firmwares, self.kinematics, self._setpoints, self.log,
                               feedforward_fn=ff, record_every=self.record_every)

    def _setpoints(self, k: int):
        return self.traj.sample(k * TICK_S)

    @property
    def tick(self) -> int:
        return self.plant.tick

    def run_for(self, seconds: float) -> None:
        self.harness.run(int(round(seconds / TICK_S)))

    def move(self, target: list[float], speed_fraction: float = 1.0, joint: str | None = None,
             ramp: tj.Ramp | None = None) -> dict:
        """Plan a move to ``target`` [rad, 7 joints] from the current desired state, starting at
        the current tick, run it to its end, and log a ``move`` event with its periods."""
        k0 = self.tick
        goal = self.generator.make_goal(JOINTS, [target], speed_fraction=speed_fraction, ramp=ramp)
        self.traj = self.generator.plan(goal, k0 * TICK_S, self.traj)
        if not self.traj.segments or self.traj.segments[-1].t_end <= k0 * TICK_S:
            ev = {"joint": joint, "start": k0, "accel_end": k0, "decel_start": k0, "end": k0,
                  "target_rad": list(target), "speed_fraction": speed_fraction}
            self.log.event(k0, "move", **ev)
            return ev  # already there: nothing to move
        seg = self.traj.segments[-1]

        def tick_of(t):
            return int(math.ceil(t / TICK_S - 1e-9))
        ev = {"joint": joint, "start": tick_of(seg.t_start), "accel_end": tick_of(seg.t_accel_end),
              "decel_start": tick_of(seg.t_decel_start), "end": tick_of(seg.t_end),
              "target_rad": list(target), "speed_fraction": speed_fraction}
        self.log.event(k0, "move", **ev)
        self.harness.run(ev["end"] - self.tick)
        return ev

    def measure(self, joints, target: list[float], settle_s: float = SETTLE_S,
                window_s: float = MEASURE_S) -> None:
        """Wait ``settle_s`` then log a steady-state window of ``window_s`` for ``joints``."""
        self.run_for(settle_s)
        k = self.tick
        self.run_for(window_s)
        self.log.event(k, "measure", joints=list(joints), **{"from": k, "to": self.tick},
                       target_rad={j: target[JOINTS.index(j)] for j in joints})


# --- the experiments ---------------------------------------------------------------------------
def _deg(v):
    return [math.radians(x) for x in v]


def run_phase(session: Session, joint: str = "J1", distance_deg: float = 90.0) -> dict:
    """Figure 12: one joint 0 -> 90 deg at 60 deg/s (accel 0.5 s, decel 1 s)."""
    session.run_for(0.5)
    target = list(session.traj.q_final)
    j = JOINTS.index(joint)
    # from the homing posture: with a measured Hall phase the drivers report the sector's centre,
    # up to half a count off it, and J1's 90 deg is the end of its range
    target[j] = session.q_home[j] + math.radians(distance_deg)
    session.move(target, 1.0, joint)
    session.measure([joint], target)
    return {joint: metrics.phase(session.log, joint) | metrics.accuracy(session.log, joint)}


def run_efficiency(session: Session, joints=JOINTS) -> dict:
    """Experiment 3: each joint 0 -> 90 deg at 60 deg/s from home (J2 to -90 deg: its range)."""
    ranges = description.load_work_ranges()
    out = {}
    session.run_for(0.5)
    for joint in joints:
        j = JOINTS.index(joint)
        target = list(session.q_home)
        lo, hi = ranges[joint]
        sign = 1.0 if hi >= math.radians(90.0) else -1.0
        target[j] = sign * math.radians(90.0)
        session.move(target, 1.0, joint)
        session.measure([joint], target, settle_s=0.5)
        ev = metrics.moves(session.log, joint)[-1]
        out[joint] = metrics.efficiency(_only(session.log, ev), joint)
        home = list(session.q_home)
        session.move(home, 1.0, None)
        session.run_for(0.3)
    return out


def _only(log: RunLog, ev: dict) -> RunLog:
    """A view of ``log`` whose events are just ``ev`` (metrics take a joint's first move)."""
    view = RunLog(meta=log.meta, events=[ev], _streams=log._streams)
    return view


def single_axis_targets(seed: int, joints=JOINTS, n_targets: int = 20) -> dict:
    """Experiment 1's random targets [rad] and speed fractions per joint, from the seed."""
    rng = random.Random(seed)
    ranges = description.load_work_ranges()
    plan = {}
    for joint in joints:
        lo, hi = ranges[joint]
        plan[joint] = [(rng.uniform(lo, hi), rng.choice([0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0]))
                       for _ in range(n_targets)]
    return plan


def run_single_axis(session: Session, joints=JOINTS, n_targets: int = 20) -> dict:
    """Experiment 1: per joint, n random targets in its range; the others hold at home."""
    plan = single_axis_targets(session.seed, joints, n_targets)
    session.run_for(0.5)
    out = {}
    for joint in joints:
        j = JOINTS.index(joint)
        for q_t, frac in plan[joint]:
            target = list(session.q_home)
            target[j] = q_t
            session.move(target, frac, joint)
            session.measure([joint], target)
        out[joint] = metrics.accuracy(session.log, joint)
        session.move(list(session.q_home), 1.0, None)
    return out


def run_multi_axis(session: Session, cycles: int = 100) -> dict:
    """Experiment 2: P1 -> P2 -> P3 -> P4, ``cycles`` times at 60 deg/s; every joint measured."""
    postures = description.load_postures()
    session.run_for(0.5)
    for _ in range(cycles):
        for name in ("P1", "P2", "P3", "P4"):
            target = postures[name]
            session.move(target, 1.0, None)
            session.measure(JOINTS, target)
    return {j: metrics.accuracy(session.log, j) for j in JOINTS}


def service_warm_up(session: Session, swing_deg: float = WARM_UP_SWING_DEG,
                    speed_fraction: float = WARM_UP_SPEED_FRACTION) -> float:
    """A service motion before the measurement [returns its length, s of sim time]: one joint at a
    time (the others hold at home, as in experiment 1), home -> home + swing -> home - swing -> home
    at ``speed_fraction`` of 60 deg/s, each end within the work range less WARM_UP_MARGIN_DEG. Both
    directions over the same angles at the same speed: what goes with the angle (gravity, a cable)
    and not with the direction is told apart from friction by the adaptation. (A path that does not
    retrace itself does not cancel it: after two of experiment 2's P1-P4 cycles J2's scale on twin_v2
    is 1.21 against 1.04 from this motion, the other joints within 0.05 of it.)"""
    ranges = description.load_work_ranges()
    swing, margin = math.radians(swing_deg), math.radians(WARM_UP_MARGIN_DEG)
    k0 = session.tick
    session.run_for(0.5)
    for j, joint in enumerate(JOINTS):
        lo, hi = ranges[joint]
        home = list(session.q_home)
        for q in (min(home[j] + swing, hi - margin), max(home[j] - swing, lo + margin), home[j]):
            target = list(home)
            target[j] = q
            session.move(target, speed_fraction, joint)
            session.run_for(0.3)
    return (session.tick - k0) * TICK_S


def adaptation_overrides(friction: bool = True, gravity: bool = False, scales: dict | None = None) -> dict:
    """Session.firmware_overrides that turn the in-service adaptation on (the friction scale, the
    gravity scale or both), each joint starting from ``scales`` ({"friction_scale": {joint: lambda},
    "gravity_scale": {joint: mu}}; 1 where not given)."""
    on = {}
    if friction:
        on["friction_adapt_rate_per_s"] = FRICTION_ADAPT_RATE_PER_S
    if gravity:
        on["gravity_adapt_rate_per_s"] = GRAVITY_ADAPT_RATE_PER_S
    over: dict = {"*": on}
    for field_name, per_joint in (scales or {}).items():
        for joint, value in per_joint.items():
            over.setdefault(joint, {})[field_name] = float(value)
    return over


def learned_scales(session: Session) -> dict:
    """Each joint's friction scale lambda and gravity scale mu now, as its firmware has them."""
    return {"friction_scale": {j: fw.friction_scale for j, fw in zip(JOINTS, session.firmwares)},
            "gravity_scale": {j: fw.gravity_scale for j, fw in zip(JOINTS, session.firmwares)}}


RUNNERS = {"phase": run_phase, "single-axis": run_single_axis, "multi-axis": run_multi_axis,
           "efficiency": run_efficiency}


def run(name: str, compensator: str = "sdfc", seed: int = 0, gains_path=None, plant_file=None,
        friction_adaptation: bool = False, gravity_adaptation: bool = False, **kwargs) -> tuple[dict, RunLog]:
    """Run one experiment in-process; returns (report dict in report.json's schema, RunLog).

    ``plant_file``: a plant file merged over sim.yaml (``--plant FILE``, :meth:`PlantParams.load`);
    the report's ``plant_file`` is its path and sha256 (None: sim.yaml's arm).
    ``friction_adaptation`` / ``gravity_adaptation``: the in-service adaptation after a warm-up
    (module docstring); the report's ``adaptation`` holds what was on, the rates, the warm-up's
    length and lambda, mu per joint after the warm-up and at the end. Only for the ``sdfc``
    compensator (the paper's system has no such term; ``none`` and ``model`` no SDFC)."""
    from sdfc.plant.params import file_info, load_plant

    if name not in RUNNERS:
        raise ConfigError(f"experiment: must be one of {', '.join(EXPERIMENTS)}, got {name!r}")
    if (friction_adaptation or gravity_adaptation) and compensator != "sdfc":
        flag = "--friction-adaptation" if friction_adaptation else "--gravity-adaptation"
        raise ConfigError(f"{flag} is an extension of the project's SDFC (compensator sdfc), not of {compensator!r}")
    t0 = time.perf_counter()
    plant = load_plant(plant_file)
    adaptation = None
    overrides = {}
    if friction_adaptation or gravity_adaptation:
        warm = Session(compensator=compensator, seed=seed, gains_path=gains_path, plant_params=plant,
                       firmware_overrides=adaptation_overrides(friction_adaptation, gravity_adaptation))
        warm_s = service_warm_up(warm)
        learned = learned_scales(warm)
        overrides = adaptation_overrides(friction_adaptation, gravity_adaptation, learned)
        adaptation = {"friction": friction_adaptation, "gravity": gravity_adaptation,
                      "friction_rate_per_s": FRICTION_ADAPT_RATE_PER_S if friction_adaptation else 0.0,
                      "gravity_rate_per_s": GRAVITY_ADAPT_RATE_PER_S if gravity_adaptation else 0.0,
                      "warm_up_sim_s": warm_s, "after_warm_up": learned}
    session = Session(compensator=compensator, seed=seed, gains_path=gains_path, plant_params=plant,
                      firmware_overrides=overrides)
    joints = RUNNERS[name](session, **kwargs)
    report = {"experiment": name, "compensator": compensator, "mode": "inprocess", "seed": seed,
              "sim_seconds": session.tick * TICK_S, "wall_seconds": time.perf_counter() - t0,
              "gains": session.log.meta["gains"], "plant_file": file_info(plant_file), "joints": joints}
    if adaptation is not None:
        adaptation["at_end"] = learned_scales(session)
        report["adaptation"] = adaptation
    session.log.meta.update({k: v for k, v in report.items() if k != "joints"})
    return report, session.log
