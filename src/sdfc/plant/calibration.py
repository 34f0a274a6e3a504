"""What the chosen plant parameters imply, per joint, in the paper's terms (motor current [A]).

    python -m sdfc.plant.calibration

Prints, from sdfc_sim/config/sim.yaml and Table 2: the rated-point check of R
(V = R*I_rated + k_e*w_rated), time constants, reflected rotor inertia, friction as motor
current (breakaway, Coulomb, at 10 and 60 deg/s), gravity current at the worst posture and the
peak current of the paper's experiment-3 move (0 -> 90 deg at 60 deg/s, 0.5 s acceleration, 1 s
deceleration, both directions, from home) by inverse dynamics, beside the rated current.
"""
from __future__ import annotations

import copy
import math

import mujoco

from sdfc.plant.arm import ArmPlant
from sdfc.plant.friction import JointFriction
from sdfc.plant.params import PlantParams


def trapezoid(t: float, dist: float, v: float, t_acc: float, t_dec: float) -> tuple[float, float, float]:
    """(q, qd, qdd) of a 0 -> dist move at speed v with linear ramps of t_acc and t_dec [s]."""
    t_const = (dist - 0.5 * v * (t_acc + t_dec)) / v
    t1, t2 = t_acc, t_acc + t_const
    if t < t1:
        return 0.5 * v / t_acc * t * t, v * t / t_acc, v / t_acc
    if t < t2:
        return 0.5 * v * t_acc + v * (t - t1), v, 0.0
    s = t - t2
    if s < t_dec:
        return 0.5 * v * t_acc + v * t_const + v * s - 0.5 * v / t_dec * s * s, v - v * s / t_dec, -v / t_dec
    return dist, 0.0, 0.0


def paper_move_peak_current(params: PlantParams, j: int, plant: ArmPlant | None = None) -> float:
    """Peak |motor current| [A] the paper's move needs on joint j (inverse dynamics + friction F1)."""
    plant = plant or ArmPlant(params, seed=0)
    m = copy.copy(plant.model)    # a copy: the plant's own model is never changed
    m.dof_frictionloss[:] = 0.0   # friction comes from (F1) below; armature stays
    m.dof_damping[:] = 0.0
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_LIMIT | mujoco.mjtDisableBit.mjDSBL_CONTACT
    d = mujoco.MjData(m)
    jp = params.joints[j]
    fr = JointFriction(jp.friction, jp.gear_ratio)
    k = jp.gear_ratio * jp.spec.k_t * jp.motor.efficiency
    lo, hi = m.jnt_range[j]
    sign = 1.0 if hi >= math.radians(90) else -1.0   # J2's range is [-90, 30] deg
    worst = 0.0
    for direction in (1, -1):
        for n in range(0, 2300, 5):
            q, qd, qdd = trapezoid(n * 1e-3, math.radians(90), math.radians(60), 0.5, 1.0)
            d.qpos[:] = 0.0
            d.qvel[:] = 0.0
            d.qacc[:] = 0.0
            d.qpos[j] = sign * (q if direction > 0 else math.radians(90) - q)
            d.qvel[j] = sign * direction * qd
            d.qacc[j] = sign * direction * qdd
            mujoco.mj_inverse(m, d)   # (M + r^2 J_rotor) qdd + C qd + G
            tau = d.qfrc_inverse[j] - (fr.sliding_torque(d.qvel[j]) if qd else 0.0)
            worst = max(worst, abs(tau) / k)
    return worst


def gravity_current_max(params: PlantParams, j: int, plant: ArmPlant) -> float:
    """Largest gravity current [A] of joint j over its range, other joints at 0 (J2: arm horizontal)."""
    m = plant.model
    d = mujoco.MjData(m)
    jp = params.joints[j]
    k = jp.gear_ratio * jp.spec.k_t * jp.motor.efficiency
    lo, hi = m.jnt_range[j]
    best = 0.0
    for n in range(181):
        d.qpos[:] = 0.0
        d.qpos[j] = lo + (hi - lo) * n / 180
        mujoco.mj_forward(m, d)
        best = max(best, abs(d.qfrc_bias[j]) / k)
    return best


def main(argv=None) -> int:
    params = PlantParams.load()
    print(f"plant parameters from {params.source}")
    print(f"{'joint':5} {'R chk V':>7} {'tau_e ms':>8} {'r^2 J_r':>8} {'brk+ A':>7} {'brk- A':>7} {'Fc+ A':>6} "
          f"{'@10 A':>6} {'@60 A':>6} {'grav A':>6} {'move A':>6} {'rated':>5}")
    for j, jp in enumerate(params.joints):
        s, mo = jp.spec, jp.motor
        fr = JointFriction(jp.friction, s.gear_ratio)
        k = s.gear_ratio * s.k_t * mo.efficiency
        v_rated = mo.resistance_ohm * s.rated_current_a + s.k_t * s.rated_speed_rpm * 2 * math.pi / 60
        plant = ArmPlant(params, seed=0)
        grav = gravity_current_max(params, j, plant)
        move = paper_move_peak_current(params, j, plant)
        print(f"{jp.name:5} {v_rated:7.2f} {1e3 * mo.inductance_h / mo.resistance_ohm:8.2f} {jp.armature_kgm2:8.4f} "
              f"{fr.static_pos_nm / k:7.2f} {fr.static_neg_nm / k:7.2f} {fr.coulomb_pos_nm / k:6.2f} "
              f"{-fr.sliding_torque(math.radians(10)) / k:6.2f} {-fr.sliding_torque(math.radians(60)) / k:6.2f} "
              f"{grav:6.2f} {move:6.2f} {s.rated_current_a:5.2f}")
    print("R chk: R*I_rated + k_e*w_rated, should be the 24 V bus; friction columns at +speed.")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
