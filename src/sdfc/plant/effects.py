"""Joint effects a real harmonic-drive BLDC joint has and the SDFC's eq. (12) cannot express
(issue 13, item 1). Every one is off at its default in sim.yaml; with all of them off the plant
runs its original loops (arm.py) and is bit-identical to the plant before they existed.

Per joint and tick, at the start-of-tick joint angle q [rad] and speed v [rad/s] (joint side),
motor angle theta_m = r q + delta_m [rad] (delta_m = -r phi res: the Hall phase offset phi of
:mod:`sdfc.plant.hall` moves the joint zero against the rotor, so commutation ripple, cogging
and the wave generator follow the sectors), w_m = r v:

* (G4) cogging, motor side, through the gear: tau_cog = r eta A_cog <sin(N_cog theta_m)>, N_cog =
  lcm(slots, 2p) periods per motor revolution, averaged exactly over the angle swept in the tick
  (as the commutation ripple of (M2)). It is part of the motor torque at the joint (truth's
  ``tau_motor_joint_nm``) and of the transmitted torque tau_t = tau_m,j + tau_cog.
* (H1)-(H3) harmonic-drive friction: the gear-side levels of (F1) (F_brk, F_cg, b_g) times
  c = c_T c_wg, with c_wg = 1 + A_wg cos(2 theta_m + phi_wg) (two lobes of the wave generator:
  twice per motor revolution, sampled at the start of the tick) and c_T = exp(-k_T dT); plus the
  load term L = mu_L |tau_t| on the Coulomb and static levels (not on the Stribeck gap, not
  viscous). The motor-side terms (r tau_cm, r^2 b_m) are not scaled.
* (H3) gear temperature rise dT [K], exact first order over the tick with the tick's friction
  power held: dT <- dT e + R_th (1 - e) P_gear, e = exp(-dt / tau_th), P_gear = |v| (c F_c,d +
  c (F_brk - F_cg)(1 + a d) exp(-(v/v_s)^2) + L) + c b_g v^2 [W] (the gear's share of the
  sliding friction power; zero at rest).
* Static model (default): the levels above give MuJoCo ``dof_frictionloss`` F0 = (F_s,+ +
  F_s,-)/2 + L and ``dof_damping`` b = r^2 b_m + c b_g for this tick (written into the model
  and its contact-free copy before ``mj_step``), and (F1)'s bias + Stribeck term for
  ``qfrc_applied``: the breakaway window grows with the load, shifts with the wave-generator
  angle and shrinks as the gear warms.
* (L1) LuGre instead (``dynamic_friction``): no friction constraint (F0 = 0); the bristle state z
  [rad] follows dz/dt = v - sigma_0 |v| z / g(v) with g(v) = F_c,d + (F_s,d - F_c,d)
  exp(-(v/v_s)^2) + L the sliding level above, solved exactly over the tick with v held:
  z1 = z_ss + (z0 - z_ss) exp(-sigma_0 |v| dt / g), z_ss = sgn(v) g / sigma_0; friction
  tau_f = -(sigma_0 z1 + sigma_1 (z1 - z0) / dt) into ``qfrc_applied``, viscous b in
  ``dof_damping`` as before. Steady sliding gives exactly (F1)'s level; below breakaway the
  joint deflects elastically by tau / sigma_0 (pre-sliding) with hysteresis, and friction lags
  speed changes.
* (K1) cable harness: tau_c = -k_c (q - q_c) - h, h <- clip(h + (H / q_h) v dt, -H, H).

The compiled kernel (``_kernel.c``, ``effects_joint``) evaluates the same expressions in the same
order; :func:`joint_tick` is the reference it is held against (test_plant_effects.py).
"""
from __future__ import annotations

import math
from typing import NamedTuple

from sdfc.plant.params import TICK_S, JointParams


def cogging_periods(slots: int, pole_pairs: int) -> int:
    """N_cog = lcm(slots, 2p): cogging periods per motor revolution [-]."""
    return math.lcm(int(slots), 2 * int(pole_pairs))


class EffectConsts(NamedTuple):
    """One joint's effect constants (SI, joint side unless said). The kernel reads them in this order."""

    delta_m: float          # motor-angle offset of the joint zero [rad, motor]
    cog_gain: float         # r eta A_cog [N*m at the joint]
    cog_k: float            # N_cog [-]
    wg_amp: float           # A_wg [-]
    wg_phase: float         # phi_wg [rad]
    temp_coeff: float       # k_T [1/K]
    th_decay: float         # exp(-dt / tau_th) [-]
    th_in: float            # R_th (1 - exp(-dt / tau_th)) [K/W]
    load_coeff: float       # mu_L [-]
    motor_coulomb: float    # r tau_cm [N*m]
    gear_breakaway: float   # F_brk [N*m]
    gear_coulomb: float     # F_cg [N*m]
    asymmetry: float        # a [-]
    motor_viscous: float    # r^2 b_m [N*m*s/rad]
    gear_viscous: float     # b_g [N*m*s/rad]
    inv_vs: float           # 1 / v_s [s/rad]
    lugre: float            # 1.0: (L1), 0.0: static map
    sigma0: float           # [N*m/rad]
    sigma1: float           # [N*m*s/rad]
    cable_k: float          # k_c [N*m/rad]
    cable_q0: float         # q_c [rad]
    cable_h: float          # H [N*m]
    cable_kh: float         # H / q_h [N*m/rad]
    dt: float               # tick [s]


def effect_consts(jp: JointParams, resolution_rad: float) -> EffectConsts:
    """The constants of :func:`joint_tick` for one joint (resolution: its Hall sector [rad])."""
    r = jp.spec.gear_ratio
    m, hd, fr, dyn, cab = jp.motor, jp.harmonic_drive, jp.friction, jp.dynamic_friction, jp.cable
    decay = math.exp(-TICK_S / hd.thermal_time_constant_s)
    return EffectConsts(
        delta_m=-r * jp.hall.hall_phase_offset * resolution_rad,
        cog_gain=r * m.efficiency * m.cogging_torque_nm,
        cog_k=float(cogging_periods(m.slot_count, jp.spec.pole_pairs)) if m.cogging_torque_nm > 0.0 else 0.0,
        wg_amp=hd.wave_generator_ripple, wg_phase=hd.wave_generator_phase_rad,
        temp_coeff=hd.friction_temperature_coeff_per_k, th_decay=decay,
        th_in=hd.thermal_resistance_k_per_w * (1.0 - decay),
        load_coeff=hd.load_friction_coeff,
        motor_coulomb=r * fr.motor_coulomb_nm, gear_breakaway=fr.gear_breakaway_nm, gear_coulomb=fr.gear_coulomb_nm,
        asymmetry=fr.asymmetry, motor_viscous=r ** 2 * fr.motor_viscous_nms, gear_viscous=fr.gear_viscous_nms,
        inv_vs=1.0 / fr.stribeck_velocity_rad_s,
        lugre=1.0 if dyn.dynamic_friction else 0.0, sigma0=dyn.lugre_stiffness_nm_per_rad,
        sigma1=dyn.lugre_damping_nms,
        cable_k=cab.cable_stiffness_nm_per_rad, cable_q0=cab.cable_neutral_rad, cable_h=cab.cable_hysteresis_nm,
        cable_kh=cab.cable_hysteresis_nm / cab.cable_hysteresis_angle_rad, dt=TICK_S)


def any_effect(jp: JointParams) -> bool:
    """Whether any issue-13 effect is on for this joint (else the original loops run)."""
    hd = jp.harmonic_drive
    return bool(jp.motor.cogging_torque_nm > 0.0 or hd.load_friction_coeff > 0.0 or hd.wave_generator_ripple > 0.0
                or (hd.friction_temperature_coeff_per_k > 0.0
                    and (hd.thermal_resistance_k_per_w > 0.0 or hd.initial_temperature_rise_k > 0.0))
                or jp.dynamic_friction.dynamic_friction or jp.hall.hall_phase_offset > 0.0
                or jp.cable.cable_stiffness_nm_per_rad > 0.0 or jp.cable.cable_hysteresis_nm > 0.0)


class TickResult(NamedTuple):
    tau_motor: float      # tau_m,j + tau_cog [N*m]
    tau_friction: float   # friction torque for qfrc_applied [N*m] ((F1) bias + Stribeck, or (L1))
    tau_cable: float      # (K1) [N*m]
    frictionloss: float   # MuJoCo dof_frictionloss for this tick [N*m]
    damping: float        # MuJoCo dof_damping for this tick [N*m*s/rad]
    dtemp: float          # dT at the end of the tick [K]
    z: float              # LuGre bristle state at the end of the tick [rad]
    h: float              # cable hysteresis torque at the end of the tick [N*m]


def joint_tick(c: EffectConsts, q: float, v: float, theta_m: float, w_m: float, tm: float, dtemp: float, z: float,
               h: float) -> TickResult:
    """One tick of one joint's effects (module docstring). q [rad], v [rad/s]: joint angle and
    speed at the start of the tick; theta_m = r q + delta_m [rad], w_m = r v [rad/s] (motor side);
    tm: motor torque at the joint with the ripple of (M2) at theta_m [N*m]; dtemp [K], z [rad],
    h [N*m]: the state at the start of the tick. The kernel's ``effects_joint`` is this function."""
    if c.cog_gain != 0.0:   # (G4), mean over the swept angle
        x0 = c.cog_k * theta_m
        dx = c.cog_k * w_m * c.dt
        if -1e-9 < dx < 1e-9:
            tm = tm + c.cog_gain * math.sin(x0)
        else:
            tm = tm + c.cog_gain * ((math.cos(x0) - math.cos(x0 + dx)) / dx)
    f = 1.0                  # c = c_wg * c_T on the gear-side levels
    if c.wg_amp != 0.0:      # (H2)
        f = 1.0 + c.wg_amp * math.cos(2.0 * theta_m + c.wg_phase)
    if c.temp_coeff != 0.0:  # (H3)
        f = f * math.exp(-c.temp_coeff * dtemp)
    load = c.load_coeff * abs(tm)   # (H1): L = mu_L |tau_t|
    fb = f * c.gear_breakaway
    fc = f * c.gear_coulomb
    ap = 1.0 + c.asymmetry
    an = 1.0 - c.asymmetry
    sp = c.motor_coulomb + fb * ap   # F_s,+
    sn = c.motor_coulomb + fb * an   # F_s,-
    cp = c.motor_coulomb + fc * ap   # F_c,+
    cn = c.motor_coulomb + fc * an   # F_c,-
    bg = f * c.gear_viscous
    damping = c.motor_viscous + bg
    x = v * c.inv_vs
    e = math.exp(-x * x) if -6.0 <= x <= 6.0 else 0.0   # Stribeck factor
    if c.lugre == 0.0:   # static map (F1) with the scaled levels, L in the constraint's window
        frictionloss = 0.5 * (sp + sn) + load
        bias = 0.5 * (sn - sp)
        if v > 0.0:
            tf = bias + (sp - cp) * (1.0 - e)
        elif v < 0.0:
            tf = bias - (sn - cn) * (1.0 - e)
        else:
            tf = bias
        z1 = z
    else:                # (L1), exact over the tick with v held
        frictionloss = 0.0
        if v > 0.0:
            g = cp + (sp - cp) * e + load
        elif v < 0.0:
            g = cn + (sn - cn) * e + load
        else:
            g = 0.0
        if v == 0.0:
            z1 = z
        elif g > 0.0:
            zss = g / c.sigma0 if v > 0.0 else -(g / c.sigma0)
            z1 = zss + (z - zss) * math.exp(-(c.sigma0 * abs(v) * c.dt) / g)
        else:
            z1 = 0.0
        tf = -(c.sigma0 * z1 + c.sigma1 * ((z1 - z) / c.dt))
    if v > 0.0:          # (H3): gear friction power [W]
        p = v * (fc * ap + (fb - fc) * ap * e + load + bg * v)
    elif v < 0.0:
        p = -v * (fc * an + (fb - fc) * an * e + load - bg * v)
    else:
        p = 0.0
    dtemp = dtemp * c.th_decay + c.th_in * p
    if c.cable_k != 0.0 or c.cable_h != 0.0:   # (K1)
        h = h + c.cable_kh * (v * c.dt)
        if h > c.cable_h:
            h = c.cable_h
        elif h < -c.cable_h:
            h = -c.cable_h
        tc = -(c.cable_k * (q - c.cable_q0) + h)
    else:
        tc = 0.0
    return TickResult(tm, tf, tc, frictionloss, damping, dtemp, z1, h)
