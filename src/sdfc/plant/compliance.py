"""Torsional compliance of the harmonic drive and its transmission error (issue 13, item 1).

A harmonic drive is the softest part of a joint: the flexspline winds up under the torque it
transmits, along the catalogues' three-segment curve, with a hysteresis loop, and the output is
not exactly where the wave generator over the ratio puts it (transmission error). The Hall
sensors sit on the motor; the link is where the task is. So the plant's link angle q (MuJoCo's
joint) and the angle the Hall sensors see differ by

    theta_m / r = q + delta,   delta = p + TE                                                   (T1)
    p <- play_w(p, phi(tau_s))             hysteresis: p follows phi within +-w
    phi(tau) = sgn(tau) [min(|tau|, T1) / K1 + clip(|tau| - T1, 0, T2 - T1) / K2 + max(|tau| - T2, 0) / K3]
    TE = A_1 sin(q + phi_1) + A_2 sin(2 (r q + delta_m) + phi_2)

[rad at the joint; torques N*m at the joint; stiffness N*m/rad]. w is half the catalogue's
hysteresis loss (the loop's width at zero torque). tau_s is the torque the flexspline carries
from the motor side to the link over the last tick,

    tau_s = tau_motor + tau_friction - r^2 J_rotor qdd                                          (T2)

(the motor side's balance: the motor torque through the gear, all friction, which sits in the
wave generator and the tooth mesh, less what accelerates the rotor; at rest it is the torque the
link needs: gravity, the cable). TE's motor angle is the rigid one (r q + delta_m; the deflection
moves it by r delta, a few mrad of a 2 theta_m period of 3 rad).

Quasi-static on purpose: the spring has no dynamics of its own (the first torsional mode, with K1
~ 1-3e4 N*m/rad against the reflected rotor inertia of 0.05-0.3 kg*m^2, is at 30-90 Hz, an order
above the low-gain loops' bandwidth), so the rigid-body step is unchanged and only what the
sensors see moves. The Hall codes, and the motor-angle effects of :mod:`sdfc.plant.effects`
(ripple, cogging, wave-generator friction), are taken at q + delta; truth's ``q`` is the link.
"""
from __future__ import annotations

import math
from typing import NamedTuple

from sdfc.plant.params import JointParams


class ComplianceConsts(NamedTuple):
    """One joint's (T1) constants (SI, joint side)."""

    k1: float            # K1 [N*m/rad]
    k2: float            # K2 [N*m/rad]
    k3: float            # K3 [N*m/rad]
    t1: float            # T1 [N*m]
    t2: float            # T2 [N*m]
    half_loss: float     # w = hysteresis loss / 2 [rad]
    te_out: float        # A_1 [rad]
    te_out_phase: float  # phi_1 [rad]
    te_wg: float         # A_2 [rad]
    te_wg_phase: float   # phi_2 [rad]
    ratio: float         # r [-]
    delta_m: float       # the joint zero's motor-angle offset (Hall phase) [rad, motor]


def compliance_consts(jp: JointParams, delta_m: float) -> ComplianceConsts | None:
    """The joint's (T1) constants, or None when its gear is rigid and has no transmission error."""
    c = jp.compliance
    if not (c.gear_stiffness_k1_nm_per_rad > 0.0 or c.transmission_error_output_rad > 0.0
            or c.transmission_error_wg_rad > 0.0):
        return None
    return ComplianceConsts(c.gear_stiffness_k1_nm_per_rad, c.gear_stiffness_k2_nm_per_rad,
                            c.gear_stiffness_k3_nm_per_rad, c.gear_stiffness_t1_nm, c.gear_stiffness_t2_nm,
                            0.5 * c.gear_hysteresis_loss_rad, c.transmission_error_output_rad,
                            c.transmission_error_output_phase_rad, c.transmission_error_wg_rad,
                            c.transmission_error_wg_phase_rad, jp.spec.gear_ratio, delta_m)


def elastic_deflection(c: ComplianceConsts, tau: float) -> float:
    """phi(tau) of (T1): the wind-up [rad] under ``tau`` [N*m] on the three-segment curve (0 if rigid)."""
    if not c.k1 > 0.0:
        return 0.0
    a = abs(tau)
    d = min(a, c.t1) / c.k1
    if a > c.t1:
        d += (min(a, c.t2) - c.t1) / c.k2
    if a > c.t2:
        d += (a - c.t2) / c.k3
    return d if tau >= 0.0 else -d


def play(p: float, x: float, w: float) -> float:
    """The play (backlash) operator: ``p`` follows ``x`` only once they are more than ``w`` apart."""
    if x - p > w:
        return x - w
    if p - x > w:
        return x + w
    return p


def transmission_error(c: ComplianceConsts, q: float) -> float:
    """TE of (T1) at the link angle ``q`` [rad] [rad]."""
    te = 0.0
    if c.te_out > 0.0:
        te += c.te_out * math.sin(q + c.te_out_phase)
    if c.te_wg > 0.0:
        te += c.te_wg * math.sin(2.0 * (c.ratio * q + c.delta_m) + c.te_wg_phase)
    return te


def deflection(c: ComplianceConsts, p: float, tau_s: float, q: float) -> tuple[float, float]:
    """One tick of (T1): (delta [rad], the hysteresis state p [rad]) from the last state ``p``,
    the transmitted torque ``tau_s`` [N*m] of (T2) and the link angle ``q`` [rad]."""
    p = play(p, elastic_deflection(c, tau_s), c.half_loss)
    return p + transmission_error(c, q), p
