"""The simulated arm: 7 Hall-sensored BLDC joints through harmonic drives, over MuJoCo.

One :meth:`ArmPlant.step` is one 1 ms tick (docs/INTERFACES.md, "Plant"):

1. per joint, the power stage + motor (:mod:`sdfc.plant.motor`) integrates the winding current
   exactly over the tick with the PWM duty and the motor speed at the start of the tick, and
   gives the mean torque with commutation ripple; at the joint: tau_m,j = r * eta * k_t * i (M3);
2. friction (:mod:`sdfc.plant.friction`): breakaway via MuJoCo ``dof_frictionloss``, Stribeck
   and asymmetry via ``qfrc_applied``, viscous via ``dof_damping``;
3. rotor inertia reflected through the gear, r^2 * J_rotor, as ``dof_armature``;
4. faults (external torque on a link, obstacle spring), then one ``mj_step`` (timestep 1 ms,
   the MJCF's integrator, implicit in damping) of the description's MJCF with distributed link
   inertia and its joint limits, so Coriolis, centripetal and gravity forces are MuJoCo's, not
   the SDFC's mass-point model.

:meth:`ArmPlant.sensor_frames` gives what the hardware gives at the start of the current tick:
Hall code (:mod:`sdfc.plant.hall`) and current magnitude reading (:mod:`sdfc.plant.current_sensor`).
:meth:`ArmPlant.truth` is ground truth, for evaluation only.

Determinism: every random quantity comes from numpy Generators seeded from ``seed`` through
``SeedSequence.spawn`` (Hall edge errors, sensor noise, fault randomness: independent streams);
noise for tick k is drawn whether or not the frames are read. No wall clock anywhere.

Speed (the plant runs 1000 ticks per simulated second): the per-joint models are the reference
(one module each, tested on their own); :meth:`ArmPlant.step` and :meth:`ArmPlant.sensor_frames`
run their equations inlined in one loop over the joints, with the models' own constants, in
the same floating-point operation order, so the results are bit-identical to calling the
models (test_plant_fast.py compares the loops with the models; test_plant_reference.py holds a
fixed run against a recorded reference, within a tolerance that last-bit CPU differences pass). Collision detection is skipped while no contact is
possible (:mod:`sdfc.plant.contact_guard`), again without changing a bit. Those loops are also
compiled (:mod:`sdfc.plant.kernel`, a C extension that runs them and ``mj_step`` without the
interpreter, bit-identical; ``kernel=`` / $SDFC_PLANT_KERNEL chooses, :attr:`ArmPlant.kernel`
tells): ``sensor_frames() + step()`` about 7 us per tick compiled (~140 simulated s per wall
s; ``mj_step`` itself ~5.3 us), about 16 us with the Python loops below, which stay the
reference and run whatever the kernel hands back (fault forces, Hall faults and drift, unusual
duty types, values Python would raise on). The Python code below touches the state only through
the plant's attributes, which the kernel updates the same way (see kernel.py).
"""
from __future__ import annotations

import copy
import dataclasses
import math
import struct
from dataclasses import dataclass
from math import dist
from typing import NamedTuple, Sequence

import mujoco
import numpy as np

from sdfc.description import JOINTS, scene_path
from sdfc.errors import ConfigError, PlantError
from sdfc.plant.compliance import compliance_consts, deflection
from sdfc.plant.contact_guard import ContactGuard
from sdfc.plant.current_sensor import CurrentSensor
from sdfc.plant.effects import any_effect, effect_consts, joint_tick
from sdfc.plant.friction import JointFriction
from sdfc.plant.hall import LINE_NAMES, HallSensor
from sdfc.plant.motor import BldcMotor
from sdfc.plant.params import TICK_S, PlantParams

N_JOINTS = len(JOINTS)
_NOISE_BLOCK = 1024  # ticks of sensor noise drawn at once
_DSBL_CONTACT = int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
_GUARD_RECHECK_TICKS = 20   # near a possible contact: collide this many ticks before bounding again
_JOINT_DOUBLES = struct.Struct(f"{N_JOINTS}d")   # one float64 per joint, native: MjData's layout


class SensorFrame(NamedTuple):
    """What one joint's hardware gives per tick: Hall code 0..7 and current magnitude [A] (>= 0)."""

    hall_code: int
    current_a: float


@dataclass(slots=True)
class GroundTruth:
    """Simulator truth at the start of tick ``tick`` (evaluation only; control code never reads it).

    Angles [rad], speeds [rad/s], accelerations [rad/s^2] (mean over the last tick), currents [A]
    (signed; ``i_motor_a`` instantaneous at t, ``i_motor_avg_a`` the mean over the last tick),
    torques at the joint [N*m], means over the last tick: ``tau_motor_joint_nm`` (motor through
    the gear), ``tau_friction_nm`` (all friction), ``tau_external_nm`` (faults: obstacle,
    external torque on a link, as generalised forces); issue-13 effects (zero while off):
    ``tau_cable_nm`` the cable harness torque (K1) over the last tick [N*m], ``gear_temperature_rise_k``
    the gear's dT of (H3) at t [K], ``gear_deflection_rad`` delta of (T1) at t: where the motor
    over the ratio (what the Hall sensors see) is against the link angle ``q`` [rad].
    """

    tick: int
    time_s: float
    q: list[float]
    qd: list[float]
    qdd: list[float]
    i_motor_a: list[float]
    i_motor_avg_a: list[float]
    tau_motor_joint_nm: list[float]
    tau_friction_nm: list[float]
    tau_external_nm: list[float]
    tau_cable_nm: list[float] = dataclasses.field(default_factory=lambda: [0.0] * N_JOINTS)
    gear_temperature_rise_k: list[float] = dataclasses.field(default_factory=lambda: [0.0] * N_JOINTS)
    gear_deflection_rad: list[float] = dataclasses.field(default_factory=lambda: [0.0] * N_JOINTS)


@dataclass
class Obstacle:
    """Fault: a stiff spring on one joint beyond ``position_rad`` on ``side`` (+1: q above it, -1: below)."""

    position_rad: float
    side: int = 1
    stiffness_nm_per_rad: float = 20000.0
    damping_nms: float = 30.0


class ArmPlant:
    """The 7-joint plant, one :meth:`step` per 1 ms tick. See module docstring.

    ``model`` / ``data`` are MuJoCo's, owned by the plant: read them freely; change the physics
    through :class:`PlantParams` (a new plant), not by writing to ``model`` afterwards, because
    the plant also steps a copy of the finished model (collision detection off, see
    :attr:`skip_idle_collision`). Faults go through the ``set_*`` methods."""

    def __init__(self, params: PlantParams | None = None, seed: int = 0, keyframe: str | Sequence[float] = "home",
                 kernel: str | None = None):
        """params: default :meth:`PlantParams.load` (sdfc_sim/config/sim.yaml); seed: int >= 0;
        keyframe: scene.xml keyframe name (home, P1..P4) or 7 joint angles [rad]; kernel: hot path,
        "compiled", "python" or "auto" (default: $SDFC_PLANT_KERNEL, else "auto": compiled when it
        can be built, else Python with one warning; :mod:`sdfc.plant.kernel`). Same results."""
        self.params = params if params is not None else PlantParams.load()
        self.params.validate()
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ConfigError(f"seed: must be a non-negative integer, got {seed!r}")
        self.seed = int(seed)
        self.keyframe = keyframe
        path = self.params.model_path or str(scene_path())
        try:
            self.model = mujoco.MjModel.from_xml_path(str(path))
        except (ValueError, FileNotFoundError) as exc:
            raise ConfigError(f"model_path: cannot load MJCF {path}: {exc}") from exc
        self._configure_model(path)
        self.data = mujoco.MjData(self.model)
        # MjData's fixed buffers, bound once (each attribute access builds a new numpy view)
        self._qpos = self.data.qpos
        self._qvel = self.data.qvel
        self._qfrc_applied = self.data.qfrc_applied

        seq = np.random.SeedSequence(self.seed)
        hall_seq, self._noise_seq, self._fault_seq = seq.spawn(3)
        hall_rng = np.random.default_rng(hall_seq)
        p = self.params
        # the per-joint models: their constants feed the flat hot loops below; the motor state
        # (winding current) lives in the plant (self._i, self._i_avg), not in these objects
        self._motors: list[BldcMotor] = []
        self.frictions: list[JointFriction] = []
        self.halls: list[HallSensor] = []
        self.current_sensors: list[CurrentSensor] = []
        for jp in p.joints:
            s, m = jp.spec, jp.motor
            limit = m.current_limit_a if m.current_limit_enabled else math.inf
            # this unit's k_t and R (MotorUnitParams; x 1.0 at the defaults, the same floats)
            k_t = s.k_t * jp.motor_unit.torque_constant_ratio
            self._motors.append(BldcMotor(k_t, m.resistance_ohm * jp.motor_unit.resistance_ratio, m.inductance_h,
                                          p.bus_voltage_v, limit,
                                          m.ripple_fraction, s.pole_pairs, TICK_S))
            self.frictions.append(JointFriction(jp.friction, s.gear_ratio))
            e = jp.hall.hall_edge_error
            errs = hall_rng.uniform(-e, e, 6 * s.pole_pairs).tolist()
            self.halls.append(HallSensor(s.pole_pairs, s.gear_ratio, errs, jp.hall.hall_phase_offset))
            self.current_sensors.append(CurrentSensor(jp.current_sensor))
        # issue-13 effects (effects.py): with all of them off the original loops run, unchanged
        self._effect_consts = [effect_consts(jp, h.resolution_rad) for jp, h in zip(p.joints, self.halls)]
        # (T1) compliance and transmission error (compliance.py): the sensors see q + delta
        self._compliance = [compliance_consts(jp, fx.delta_m) for jp, fx in zip(p.joints, self._effect_consts)]
        self._compliance_on = any(c is not None for c in self._compliance)
        self._armature = [jp.armature_kgm2 for jp in p.joints]
        self._effects_on = self._compliance_on or any(any_effect(jp) for jp in p.joints)
        self._apply_as_built()
        self._build_tick_constants()
        self._apply_friction_to_model()
        # contact guard: a copy of the finished model with collision detection off, stepped while
        # no contact is possible (contact_guard.py); so the model must not change after this point
        self._model_nocontact = copy.copy(self.model)
        self._model_nocontact.opt.disableflags |= _DSBL_CONTACT
        self._guard = ContactGuard(self.model)
        self._skip_idle_collision = True
        # Hall sector cache per joint, as HallSensor.code keeps it: (lo, hi, code), the valid code
        # for q in [lo, hi) [rad]; it lives here (one cache, updated on every frame read)
        self._hall_cache = [(0.0, 0.0, 0)] * N_JOINTS

        # faults (off by default); they persist across reset()
        self._glitch_rate_hz = [0.0] * N_JOINTS
        self._obstacles: list[Obstacle | None] = [None] * N_JOINTS
        self._ext_torque_nm = [0.0] * N_JOINTS
        self._drift_start_tick = [0] * N_JOINTS
        self._faults_on = False
        self._tau_ext_nonzero = False
        self._glitch_on = False        # some glitch rate > 0
        self._hall_stuck_on = False
        self._drift_on = False
        self.reset(keyframe)
        # the compiled hot path (kernel.py), bound to this plant's constants and state; None: Python
        from sdfc.plant import kernel as plant_kernel   # here: `python -m sdfc.plant.kernel` runs it as main
        self._kernel = plant_kernel.attach(self, kernel)
        self._kernel_step = self._kernel.step if self._kernel is not None else None
        self._kernel_frames = self._kernel.sensor_frames if self._kernel is not None else None

    @property
    def kernel(self) -> str:
        """Which hot path runs :meth:`step` and :meth:`sensor_frames`: "compiled" (the C kernel of
        :mod:`sdfc.plant.kernel`) or "python" (the reference loops below). Same results."""
        return "python" if self._kernel is None else "compiled"

    @property
    def motors(self) -> list[BldcMotor]:
        """The per-joint motor models, their ``i`` / ``i_avg`` [A] set to the plant's current state
        (a read-only view: the plant keeps the state itself, see :meth:`step`)."""
        for mot, i, i_avg in zip(self._motors, self._i, self._i_avg):
            mot.i, mot.i_avg = i, i_avg
        return self._motors

    @property
    def skip_idle_collision(self) -> bool:
        """True (default): MuJoCo's collision detection is skipped on ticks where no contact is
        possible (:mod:`sdfc.plant.contact_guard`); False: it runs on every tick. Same results."""
        return self._skip_idle_collision

    @skip_idle_collision.setter
    def skip_idle_collision(self, on: bool) -> None:
        self._skip_idle_collision = bool(on)
        self._guard_radius = 0.0
        self._guard_wait = 0

    def _build_tick_constants(self) -> None:
        """Per-joint constants of the loops in :meth:`step` and :meth:`sensor_frames`, taken from the
        per-joint models (the same floats, so the loops reproduce the models bit for bit)."""
        self._step_consts = []
        for jp, mot, fr in zip(self.params.joints, self._motors, self.frictions):
            r = jp.spec.gear_ratio
            lim = mot.current_limit_a
            self._step_consts.append((
                r, mot.bus_voltage_v, mot.k_t, mot.resistance_ohm, -lim, lim, mot._decay,
                mot._avg_gain,                                            # (M1), BldcMotor.advance
                mot.ripple_fraction, 6.0 * mot.pole_pairs, mot.dt,        # (M2), BldcMotor.ripple_factor
                r * jp.motor.efficiency * mot.k_t,                        # (M3)
                fr._inv_vs, fr.bias_nm, fr.bias_nm + fr._gap_pos, fr.bias_nm - fr._gap_neg,
                fr._gap_pos, fr._gap_neg))                                # (F1), JointFriction.applied
        # (C1), CurrentSensor.read; frames are interned: table[hall_code][adc_code] is the one
        # SensorFrame of that reading, shared by the joints with the same ADC (8 * 2^adc_bits slots)
        tables: dict[tuple, list] = {}
        self._sensor_consts = [(cs.offset_a, cs.lsb_a, cs.max_code,
                                tables.setdefault((cs.lsb_a, cs.max_code),
                                                  [[None] * (cs.max_code + 1) for _ in range(8)]), cs.gain)
                               for cs in self.current_sensors]
        self._noise_sigma = np.array([cs.noise_a for cs in self.current_sensors])

    # -- model set-up ---------------------------------------------------------------------------
    def _configure_model(self, path) -> None:
        m = self.model
        self._jnt = []
        self._dof = []
        self._qadr = []
        self._body = []
        for j in JOINTS:
            jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)
            if jid < 0:
                raise ConfigError(f"model_path: {path}: joint {j!r} not found")
            if m.jnt_type[jid] != mujoco.mjtJoint.mjJNT_HINGE:
                raise ConfigError(f"model_path: {path}: joint {j!r} is not a hinge")
            self._jnt.append(jid)
            self._dof.append(int(m.jnt_dofadr[jid]))
            self._qadr.append(int(m.jnt_qposadr[jid]))
            self._body.append(int(m.jnt_bodyid[jid]))
        if m.nv != N_JOINTS or self._dof != list(range(N_JOINTS)) or self._qadr != list(range(N_JOINTS)):
            raise ConfigError(f"model_path: {path}: expected exactly the 7 hinge joints J1..J7 in order "
                              f"(nv={m.nv}, dofs={self._dof})")
        if m.nu:
            raise ConfigError(f"model_path: {path}: has {m.nu} actuators; the plant drives qfrc_applied")
        if abs(m.opt.timestep - TICK_S) > 1e-12:
            raise ConfigError(f"model_path: {path}: timestep {m.opt.timestep} s, the plant needs {TICK_S} s "
                              "(one mj_step per tick)")
        if m.opt.integrator not in (mujoco.mjtIntegrator.mjINT_EULER, mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
                                    mujoco.mjtIntegrator.mjINT_IMPLICIT):
            raise ConfigError(f"model_path: {path}: integrator must treat damping implicitly "
                              "(Euler, implicitfast or implicit)")

    def _apply_friction_to_model(self) -> None:
        m, p = self.model, self.params
        for j, jp in enumerate(p.joints):
            fr = self.frictions[j]
            m.dof_armature[j] = jp.armature_kgm2          # r^2 * J_rotor
            m.dof_damping[j] = fr.viscous_nms             # b of (F1)
            # F0 of (F1); LuGre (L1) replaces the constraint by its bristle torque
            m.dof_frictionloss[j] = 0.0 if jp.dynamic_friction.dynamic_friction else fr.frictionloss_nm
            m.dof_solref[j] = (p.friction_timeconst_s, 1.0)
            m.dof_solimp[j] = (p.friction_impedance, p.friction_impedance, 0.001, 0.5, 2.0)
        m.opt.noslip_iterations = p.friction_noslip_iterations
        self._damping = m.dof_damping.tolist()
        self._base_damping = self._damping[:]
        self._base_frictionloss = m.dof_frictionloss.tolist()
        self._friction_rows_in_dof_order = bool(np.all(m.dof_frictionloss > 0.0)) and m.ntendon == 0

    def _apply_as_built(self) -> None:
        """The arm as built (issue 13, item 1): link masses and centres of mass off Table 3 / the
        MJCF by the seed-drawn tolerances plus the per-link offsets (:class:`AsBuiltParams`), in the
        MuJoCo model only; a link's rotational inertia scales with its mass. The uniform draws come
        from ``as_built_seed`` (its own stream: the noise seed does not change the arm)."""
        p, m = self.params, self.model
        offsets = [jp.as_built for jp in p.joints]
        if not (p.link_mass_tolerance or p.link_com_tolerance_m
                or any(o.link_mass_offset_kg or o.link_com_offset_x_m or o.link_com_offset_y_m or o.link_com_offset_z_m
                       for o in offsets)):
            return
        rng = np.random.default_rng(np.random.SeedSequence(p.as_built_seed, spawn_key=(13,)))
        u_mass = rng.uniform(-1.0, 1.0, N_JOINTS)
        u_com = rng.uniform(-1.0, 1.0, (N_JOINTS, 3))
        for j, o in enumerate(offsets):
            b = self._body[j]
            mass = float(m.body_mass[b])
            new = mass * (1.0 + p.link_mass_tolerance * float(u_mass[j])) + o.link_mass_offset_kg
            if not new > 0.0:
                raise ConfigError(f"plant.joints.{JOINTS[j]}.link_mass_offset_kg: the link's mass {mass:.4g} kg "
                                  f"would become {new:.4g} kg (must stay > 0)")
            if mass > 0.0:
                m.body_inertia[b] *= new / mass
            m.body_mass[b] = new
            m.body_ipos[b] += p.link_com_tolerance_m * u_com[j] + np.array(
                [o.link_com_offset_x_m, o.link_com_offset_y_m, o.link_com_offset_z_m])
        mujoco.mj_setConst(m, mujoco.MjData(m))   # subtree masses, invweights: from the new bodies

    # -- state -------------------------------------------------------------------------------------
    def reset(self, keyframe: str | Sequence[float] | None = None, seed: int | None = None) -> None:
        """Back to tick 0 at a keyframe name or 7 angles [rad] (default: the constructor's), at rest,
        zero current; sensor noise restarts from ``seed`` (default: the constructor's). Faults stay."""
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
                raise ConfigError(f"seed: must be a non-negative integer, got {seed!r}")
            seq = np.random.SeedSequence(int(seed))
            _, self._noise_seq, self._fault_seq = seq.spawn(3)
        kf = self.keyframe if keyframe is None else keyframe
        m, d = self.model, self.data
        if isinstance(kf, str):
            kid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, kf)
            if kid < 0:
                names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_KEY, i) for i in range(m.nkey)]
                raise ConfigError(f"keyframe: {kf!r} not in the scene (have {names})")
            mujoco.mj_resetDataKeyframe(m, d, kid)
            d.qvel[:] = 0.0
        else:
            q = [float(v) for v in kf]
            if len(q) != N_JOINTS or not all(math.isfinite(v) for v in q):
                raise ConfigError(f"keyframe: need {N_JOINTS} finite joint angles [rad], got {kf!r}")
            mujoco.mj_resetData(m, d)
            d.qpos[:] = q
        d.qfrc_applied[:] = 0.0
        d.xfrc_applied[:] = 0.0
        mujoco.mj_forward(m, d)
        self._q_geom = d.qpos.tolist()   # the configuration d.geom_xpos was computed at
        self._guard_q = self._q_geom     # centre and radius [rad] of the contact-free ball
        self._guard_radius = 0.0
        self._guard_wait = 0
        self._i = [0.0] * N_JOINTS       # winding current at the start of the tick [A], (M1)
        self._i_avg = [0.0] * N_JOINTS   # its mean over the last tick [A]
        self.tick = 0
        self._noise_rng = np.random.default_rng(self._noise_seq)
        self._fault_rng = np.random.default_rng(self._fault_seq)
        self._draw_noise_block()
        self._glitch_xor = [0] * N_JOINTS
        self._drift_start_tick = [0] * N_JOINTS
        self._frames_tick = -1
        self._frames: list[SensorFrame] = []
        self._qd_prev = d.qvel.tolist()
        self._tau_motor = [0.0] * N_JOINTS
        self._tau_applied_friction = [0.0] * N_JOINTS
        self._tau_ext = [0.0] * N_JOINTS
        # issue-13 effect state (effects.py): gear dT [K], LuGre z [rad], cable hysteresis h [N*m]
        self._gear_dtemp_k = [jp.harmonic_drive.initial_temperature_rise_k for jp in self.params.joints]
        self._lugre_z = [0.0] * N_JOINTS
        self._cable_h = [0.0] * N_JOINTS
        self._tau_cable = [0.0] * N_JOINTS
        # (T1): at power-up the gear is already wound by what holds the link (gravity, no motion)
        self._defl = [0.0] * N_JOINTS
        self._play = [0.0] * N_JOINTS
        if self._compliance_on:
            self._update_deflection(d.qfrc_bias.tolist())
        if self._effects_on:   # the model's friction back to its constructed values
            self._damping = self._base_damping[:]
            for model in (m, self._model_nocontact):
                model.dof_damping[:] = self._base_damping
                model.dof_frictionloss[:] = self._base_frictionloss
        self._draw_glitches()

    def _draw_noise_block(self) -> None:
        """Standard-normal sensor noise for the next _NOISE_BLOCK ticks (row = tick % block), and
        the same scaled by each sensor's sigma (numpy's float64 product is the scalar one): C-ordered
        float64 arrays (the compiled kernel reads the scaled rows in place; Python reads a row's list)."""
        self._noise_block = block = self._noise_rng.standard_normal((_NOISE_BLOCK, N_JOINTS))
        self._noise_scaled = block * self._noise_sigma

    def _draw_glitches(self) -> None:
        """Hall glitch draws for the tick that starts now (drawn whether or not frames are read)."""
        if self._glitch_on:
            u = self._fault_rng.random(2 * N_JOINTS).tolist()
            self._glitch_xor = [(1 << int(3.0 * u[N_JOINTS + j])) if u[j] < rate * TICK_S else 0
                                for j, rate in enumerate(self._glitch_rate_hz)]
        elif any(self._glitch_xor):
            self._glitch_xor = [0] * N_JOINTS
        self._update_frame_flags()

    def _update_frame_flags(self) -> None:
        glitching = any(self._glitch_xor)
        self._glitch_pending = self._glitch_on or glitching   # _draw_glitches at the next tick
        self._plain_frames = not (self._hall_stuck_on or self._drift_on or glitching)   # fast frames

    # -- the hardware's view -----------------------------------------------------------------------
    def sensor_frames(self) -> list[SensorFrame]:
        """Hall code and current reading of each joint at the start of the current tick.

        Per joint, inlined: :meth:`HallSensor.code` (with its sector cache) and
        :meth:`CurrentSensor.read` (C1); equal readings share one SensorFrame object. The compiled
        kernel runs this plain path when it is loaded (None from it: the code below runs)."""
        if self._kernel_frames is not None:
            frames = self._kernel_frames()
            if frames is not None:
                return frames
        tick = self.tick
        if self._frames_tick == tick:
            return self._frames
        if not self._plain_frames:
            return self._fault_frames()
        hall = self._hall_cache
        frames = [None] * N_JOINTS
        for j, (qj, i, noise, (lo, hi, c), (offset, lsb, max_code, table, gain)) in enumerate(zip(
                self._sensor_q(), self._i, self._noise_scaled[tick % _NOISE_BLOCK].tolist(), hall,
                self._sensor_consts)):
            if not lo <= qj < hi:   # left the sector of the last read
                lo, hi, c = hall[j] = self.halls[j].sector_bounds(qj)
            n = round(((i if i >= 0.0 else -i) * gain + offset + noise) / lsb)   # (C1): the ADC code
            if n < 0:
                n = 0
            elif n > max_code:
                n = max_code
            frame = table[c][n]
            if frame is None:
                frame = table[c][n] = SensorFrame(c, n * lsb)
            frames[j] = frame
        self._frames = frames
        self._frames_tick = tick
        return frames

    def _fault_frames(self) -> list[SensorFrame]:
        """:meth:`sensor_frames` while a Hall fault or a current drift is active (the models' calls)."""
        tick = self.tick
        frames = []
        noise = self._noise_block[tick % _NOISE_BLOCK].tolist()
        for j, (qj, i, e, g) in enumerate(zip(self._sensor_q(), self._i, noise, self._glitch_xor)):
            hall = self.halls[j]
            lo, hi, c = self._hall_cache[j]
            if not lo <= qj < hi:
                lo, hi, c = self._hall_cache[j] = hall.sector_bounds(qj)
            if hall.stuck_mask:
                c = (c & ~hall.stuck_mask) | (hall.stuck_value & hall.stuck_mask)
            current = self.current_sensors[j].read(i, e, (tick - self._drift_start_tick[j]) * TICK_S)
            frames.append(SensorFrame(c ^ g, current))
        self._frames = frames
        self._frames_tick = tick
        return frames

    # -- one tick ----------------------------------------------------------------------------------
    def step(self, duty: Sequence[float]) -> None:
        """Advance one 1 ms tick with 7 PWM duties in [-1, 1] (values beyond are clipped).

        Per joint, inlined: :meth:`BldcMotor.advance` (M1) (its current-limit branch is called),
        :meth:`BldcMotor.ripple_factor` (M2), the joint torque (M3) and :meth:`JointFriction.applied`
        (F1); then faults and one ``mj_step``. The compiled kernel runs the whole tick when it is
        loaded (False from it: nothing was touched, the code below runs the tick)."""
        if self._kernel_step is not None and self._kernel_step(duty):
            return
        if self._effects_on:
            self._step_effects(duty)
            return
        if len(duty) != N_JOINTS:
            raise PlantError(f"step: need {N_JOINTS} duties, got {len(duty)}")
        q = self._qpos.tolist()
        qd = self._qvel.tolist()
        i_now = self._i
        i_avg_now = self._i_avg
        tau_motor = self._tau_motor
        tau_fric = self._tau_applied_friction
        qfrc = [0.0] * N_JOINTS
        sin = math.sin
        for j, (u, qj, vj, (r, v_bus, k_t, res, neg_lim, lim, decay, avg_gain, a, k, dt, gain, inv_vs, bias,
                            slide_pos, slide_neg, gap_pos, gap_neg)) in enumerate(zip(duty, q, qd, self._step_consts)):
            if u > 1.0:
                u = 1.0
            elif u < -1.0:
                u = -1.0
            w_m = r * vj
            # (M1) over the tick, exact (BldcMotor.advance)
            i_inf = (u * v_bus - k_t * w_m) / res
            if neg_lim <= i_inf <= lim:
                dev = i_now[j] - i_inf
                i_now[j] = i_inf + dev * decay
                i_avg_now[j] = i_avg = i_inf + dev * avg_gain
            else:   # the stage's current limit may cut in (or NaN): the model's own branch
                if u != u:
                    raise PlantError(f"step: duty of {JOINTS[j]} is NaN")
                mot = self._motors[j]
                mot.i = i_now[j]
                i_avg_now[j] = i_avg = mot.advance(u, w_m)
                i_now[j] = mot.i
            # (M3) with the mean ripple factor of (M2) (BldcMotor.ripple_factor)
            if a == 0.0:
                tm = gain * i_avg
            else:
                x0 = k * (r * qj)
                dx = k * w_m * dt
                if -1e-9 < dx < 1e-9:
                    tm = gain * i_avg * (1.0 + a * math.cos(x0))
                else:
                    tm = gain * i_avg * (1.0 + a * (sin(x0 + dx) - sin(x0)) / dx)
            # (F1): bias + Stribeck part for qfrc_applied (JointFriction.applied)
            x = vj * inv_vs
            if x > 6.0:
                tf = slide_pos
            elif x < -6.0:
                tf = slide_neg
            elif vj > 0.0:
                tf = bias + gap_pos * (1.0 - math.exp(-x * x))
            elif vj < 0.0:
                tf = bias - gap_neg * (1.0 - math.exp(-x * x))
            else:
                tf = bias
            tau_motor[j] = tm
            tau_fric[j] = tf
            qfrc[j] = tm + tf
        if self._faults_on:
            self._apply_fault_forces(q, qd, qfrc)
        elif self._tau_ext_nonzero:
            self._tau_ext = [0.0] * N_JOINTS
            self._tau_ext_nonzero = False
        self._mj_step(q, qd, qfrc)

    def _step_effects(self, duty: Sequence[float]) -> None:
        """:meth:`step` with the issue-13 effects (effects.py): per joint (M1) by the motor model,
        (M2) at the motor angle with the joint-zero offset, then :func:`effects.joint_tick` (cogging,
        harmonic-drive friction, LuGre, cable); the tick's frictionloss and damping into both
        models; faults; one ``mj_step``. The reference of the kernel's effects path."""
        if len(duty) != N_JOINTS:
            raise PlantError(f"step: need {N_JOINTS} duties, got {len(duty)}")
        q = self._qpos.tolist()
        qd = self._qvel.tolist()
        i_now = self._i
        i_avg_now = self._i_avg
        qfrc = [0.0] * N_JOINTS
        m, m_free = self.model, self._model_nocontact
        damping = [0.0] * N_JOINTS
        tau_motor = [0.0] * N_JOINTS
        tau_fric = [0.0] * N_JOINTS
        tau_cable = [0.0] * N_JOINTS
        dtemp, zs, hs = self._gear_dtemp_k[:], self._lugre_z[:], self._cable_h[:]
        defl, comp = self._defl, self._compliance_on
        for j, (u, qj, vj, consts, fx) in enumerate(zip(duty, q, qd, self._step_consts, self._effect_consts)):
            r, gain = consts[0], consts[11]
            if u > 1.0:
                u = 1.0
            elif u < -1.0:
                u = -1.0
            if u != u:
                raise PlantError(f"step: duty of {JOINTS[j]} is NaN")
            w_m = r * vj
            mot = self._motors[j]
            mot.i = i_now[j]
            i_avg = mot.advance(u, w_m)                                   # (M1)
            theta_m = (r * (qj + defl[j]) if comp else r * qj) + fx.delta_m   # the motor's angle: (T1)
            tm = gain * i_avg * mot.ripple_factor(theta_m, w_m)          # (M3), (M2)
            res = joint_tick(fx, qj, vj, theta_m, w_m, tm, dtemp[j], zs[j], hs[j])
            i_now[j] = mot.i
            i_avg_now[j] = i_avg
            tau_motor[j], tau_fric[j], tau_cable[j] = res.tau_motor, res.tau_friction, res.tau_cable
            dtemp[j], zs[j], hs[j] = res.dtemp, res.z, res.h
            damping[j] = res.damping
            qfrc[j] = res.tau_motor + res.tau_friction + res.tau_cable
            for model in (m, m_free):
                model.dof_frictionloss[j] = res.frictionloss
                model.dof_damping[j] = res.damping
        self._tau_motor, self._tau_applied_friction, self._tau_cable = tau_motor, tau_fric, tau_cable
        self._gear_dtemp_k, self._lugre_z, self._cable_h = dtemp, zs, hs
        self._damping = damping
        if self._faults_on:
            self._apply_fault_forces(q, qd, qfrc)
        elif self._tau_ext_nonzero:
            self._tau_ext = [0.0] * N_JOINTS
            self._tau_ext_nonzero = False
        self._mj_step(q, qd, qfrc)

    def _mj_step(self, q: list[float], qd: list[float], qfrc: Sequence[float]) -> None:
        """The end of both Python step paths: apply ``qfrc`` [N m per joint], one ``mj_step`` (without
        contacts where none is possible at ``q``), then start the next tick: its sensor noise and
        Hall glitches (independent of reads)."""
        _JOINT_DOUBLES.pack_into(self._qfrc_applied, 0, *qfrc)
        if dist(q, self._guard_q) < self._guard_radius or self._contact_free(q):
            mujoco.mj_step(self._model_nocontact, self.data)   # no contact possible at q: same step
        else:
            mujoco.mj_step(self.model, self.data)
        self._q_geom = q
        if self._compliance_on:
            self._after_step_deflection(qd)
        self._qd_prev = qd
        self.tick = tick = self.tick + 1
        if not tick % _NOISE_BLOCK:
            self._draw_noise_block()
        if self._glitch_pending:
            self._draw_glitches()

    def _contact_free(self, q: list[float]) -> bool:
        """Outside the last contact-free ball: bound again around the last stepped configuration."""
        if self._guard_wait:
            self._guard_wait -= 1
            return False
        if not self._skip_idle_collision:
            return False
        self._guard_q = self._q_geom
        self._guard_radius = self._guard.free_radius(self.data)   # geom_xpos belongs to _q_geom
        if dist(q, self._guard_q) < self._guard_radius:
            return True
        self._guard_radius = 0.0
        self._guard_wait = _GUARD_RECHECK_TICKS
        return False

    # -- (T1) gear compliance ----------------------------------------------------------------------
    def _update_deflection(self, tau_s: Sequence[float]) -> None:
        """delta and the hysteresis state of every compliant joint from the transmitted torques
        ``tau_s`` [N*m] (compliance.py); the link angles are the current ``qpos``."""
        q = self._qpos.tolist()
        defl, ps = [0.0] * N_JOINTS, list(self._play)
        for j, c in enumerate(self._compliance):
            if c is not None:
                defl[j], ps[j] = deflection(c, ps[j], tau_s[j], q[j])
        self._defl, self._play = defl, ps

    def _after_step_deflection(self, qd_start: list[float]) -> None:
        """(T2) over the tick just stepped (``qd_start``: its start speeds [rad/s]): tau_s = tau_motor
        + tau_friction - r^2 J_rotor qdd, then (T1)."""
        qd = self._qvel.tolist()
        fric = self._friction_total(qd)
        tau_s = [tm + tf - a * (v - v0) / TICK_S
                 for tm, tf, a, v, v0 in zip(self._tau_motor, fric, self._armature, qd, qd_start)]
        self._update_deflection(tau_s)

    def _sensor_q(self) -> list[float]:
        """The angles the Hall sensors see, the motor over the ratio [rad]: q, plus delta of (T1)."""
        q = self._qpos.tolist()
        if self._compliance_on:
            return [a + b for a, b in zip(q, self._defl)]
        return q

    def _friction_total(self, qd: list[float]) -> list[float]:
        """All friction over the last tick [N*m per joint]: the frictionloss constraint, the applied
        (F1) / (L1) part and the viscous damping at ``qd`` (truth's ``tau_friction_nm``)."""
        d = self.data
        if self._friction_rows_in_dof_order and d.nf == N_JOINTS:
            # MuJoCo orders constraint rows equality, friction, limits, contacts; one
            # frictionloss row per dof, in dof order, with Jacobian +1
            constraint = _JOINT_DOUBLES.unpack_from(d.efc_force, 8 * d.ne)
        else:
            constraint = self._friction_constraint_forces()
        return [c + tf - b * v for c, tf, b, v in zip(constraint, self._tau_applied_friction, self._damping, qd)]

    # -- ground truth ------------------------------------------------------------------------------
    def truth_vectors(self) -> tuple[list[float], list[float], list[float], list[float]]:
        """``(q, qd, i_motor_a, tau_motor_joint_nm)`` of :meth:`truth` (the same values) without the
        rest of it: what the sim's 1 kHz telemetry carries, for its tick thread. Evaluation only."""
        return self._qpos.tolist(), self._qvel.tolist(), self._i[:], self._tau_motor[:]

    def truth(self) -> GroundTruth:
        """Ground truth at the start of the current tick (see :class:`GroundTruth`)."""
        d = self.data
        qd = self._qvel.tolist()
        tick = self.tick
        if tick:
            fric = self._friction_total(qd)
        else:
            fric = [0.0] * N_JOINTS
        return GroundTruth(
            tick, tick * TICK_S, self._qpos.tolist(), qd,
            [(a - b) / TICK_S for a, b in zip(qd, self._qd_prev)],
            self._i[:], self._i_avg[:], self._tau_motor[:], fric, self._tau_ext[:], self._tau_cable[:],
            self._gear_dtemp_k[:], self._defl[:])

    def _friction_constraint_forces(self) -> list[float]:
        """Generalised forces of the frictionloss rows only (limits or contacts are active too)."""
        d = self.data
        n = d.nefc
        out = [0.0] * N_JOINTS
        types, ids, forces = d.efc_type[:n], d.efc_id[:n], d.efc_force[:n]
        for row in np.flatnonzero(types == mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF).tolist():
            out[int(ids[row])] += float(forces[row])
        return out

    # -- fault injection (all off by default) ---------------------------------------------------------
    def _update_fault_flags(self) -> None:
        self._faults_on = any(o is not None for o in self._obstacles) or any(self._ext_torque_nm)

    def _joint_index(self, joint) -> int:
        if isinstance(joint, str) and joint in JOINTS:
            return JOINTS.index(joint)
        if isinstance(joint, (int, np.integer)) and not isinstance(joint, bool) and 0 <= joint < N_JOINTS:
            return int(joint)
        raise ConfigError(f"joint: {joint!r} is not one of {JOINTS} or an index 0..6")

    def set_hall_glitch(self, joint, rate_hz: float) -> None:
        """Glitching Hall signal: each tick one random line of the joint's code flips with
        probability rate*1ms (so ``rate_hz`` bit flips per second on average; 0 = off)."""
        j = self._joint_index(joint)
        if not (math.isfinite(rate_hz) and 0.0 <= rate_hz <= 1.0 / TICK_S):
            raise ConfigError(f"hall glitch rate: must be in [0, 1000] Hz, got {rate_hz!r}")
        self._glitch_rate_hz[j] = float(rate_hz)
        self._glitch_on = any(self._glitch_rate_hz)   # draws start with the next tick
        self._update_frame_flags()

    def set_hall_stuck(self, joint, line: int | str | None, value: int = 0) -> None:
        """Stuck Hall line ``line`` (0/1/2 or 'A'/'B'/'C') at ``value`` 0/1; ``None`` clears."""
        j = self._joint_index(joint)
        if isinstance(line, str):
            if line not in LINE_NAMES:
                raise ConfigError(f"hall stuck line: {line!r} is not one of {LINE_NAMES}")
            line = LINE_NAMES.index(line)
        self.halls[j].set_stuck(line, value)
        self._hall_stuck_on = any(h.stuck_mask for h in self.halls)
        self._update_frame_flags()
        self._frames_tick = -1

    def set_current_drift(self, joint, drift_a_per_s: float) -> None:
        """Current sensor offset drift [A/s], starting now (0 = off)."""
        j = self._joint_index(joint)
        if not math.isfinite(drift_a_per_s):
            raise ConfigError(f"current drift: must be finite, got {drift_a_per_s!r}")
        self.current_sensors[j].drift_a_per_s = float(drift_a_per_s)
        self._drift_start_tick[j] = self.tick
        self._drift_on = any(cs.drift_a_per_s for cs in self.current_sensors)
        self._update_frame_flags()
        self._frames_tick = -1

    def set_external_torque(self, link, torque_nm: float) -> None:
        """External torque [N*m] on link k (k = joint index, link k+1 of the MJCF) about joint k's
        axis, applied as a body torque (``xfrc_applied``), so it loads every joint up the chain."""
        j = self._joint_index(link)
        if not math.isfinite(torque_nm):
            raise ConfigError(f"external torque: must be finite, got {torque_nm!r}")
        self._ext_torque_nm[j] = float(torque_nm)
        if not torque_nm:
            self.data.xfrc_applied[self._body[j], 3:] = 0.0
        self._update_fault_flags()

    def set_obstacle(self, joint, obstacle: Obstacle | None) -> None:
        """A stiff spring-damper on ``joint`` beyond ``obstacle.position_rad`` (None removes it)."""
        j = self._joint_index(joint)
        if obstacle is not None:
            if obstacle.side not in (1, -1) or not math.isfinite(obstacle.position_rad) \
                    or obstacle.stiffness_nm_per_rad <= 0 or obstacle.damping_nms < 0:
                raise ConfigError(f"obstacle: side must be +-1, position finite, stiffness > 0, "
                                  f"damping >= 0, got {obstacle!r}")
        self._obstacles[j] = obstacle
        self._update_fault_flags()

    def clear_faults(self) -> None:
        """Every fault off."""
        for j in range(N_JOINTS):
            self._glitch_rate_hz[j] = 0.0
            self.halls[j].set_stuck(None)
            self.current_sensors[j].drift_a_per_s = 0.0
            self._obstacles[j] = None
            self._ext_torque_nm[j] = 0.0
        self.data.xfrc_applied[:] = 0.0
        self._glitch_xor = [0] * N_JOINTS
        self._glitch_on = self._hall_stuck_on = self._drift_on = False
        self._update_frame_flags()
        self._frames_tick = -1
        self._update_fault_flags()

    def _apply_fault_forces(self, q, qd, qfrc) -> None:
        d = self.data
        ext = [0.0] * N_JOINTS
        for j, ob in enumerate(self._obstacles):
            if ob is None:
                continue
            pen = ob.side * (q[j] - ob.position_rad)
            if pen > 0.0:
                f = -ob.side * ob.stiffness_nm_per_rad * pen - ob.damping_nms * qd[j]
                if f * ob.side > 0.0:   # a wall pushes, never pulls
                    f = 0.0
                ext[j] += f
                qfrc[j] += f
        for j, tq in enumerate(self._ext_torque_nm):
            if tq:
                axis = d.xaxis[self._jnt[j]]
                d.xfrc_applied[self._body[j], 3:] = tq * axis
                # generalised force of the body torque on every joint up the chain (for truth)
                for i in range(j + 1):
                    ext[i] += tq * float(np.dot(d.xaxis[self._jnt[i]], axis))
        self._tau_ext = ext
        self._tau_ext_nonzero = True
