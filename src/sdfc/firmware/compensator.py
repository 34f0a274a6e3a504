"""The Simplified Dynamic Force Compensator, equation (12), as a motor current.

Hybrid approach (c) of section 3.3: velocity and acceleration from the command stream
(qd_d [rad/s], qdd_d [rad/s^2], joint side), dynamic inertia and gravity as the normalised
integers M_k, G_k in [-100, 100] from the kinematics node (section 4.1). Gains in SI
(docs/INTERFACES.md): k_a0 [A*s^2/rad], k_a [A*s^2/rad per M_k count], k_v0 [A],
k_v [A*s/rad], k_g [A per G_k count]. The result is a motor current [A] (the driver's unit
for the compensator torque tau_d).
"""
from __future__ import annotations

import math


def sgn(x: float) -> float:
    """sign(x) with sign(0) = 0."""
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


def friction_current_a(k_v0: float, k_v: float, qd_d: float, k_s: float = 0.0, v_s: float = 0.05,
                       v_meas: float = 0.0, a_f: float = 0.0) -> float:
    """The friction terms of eq. (12) [A], ``k_v0*sgn(qd_d) + k_v*qd_d``, with our Stribeck and
    asymmetry extensions (see :func:`sdfc_current_a`); 0 while the command stands (qd_d = 0)."""
    if qd_d > 0.0:
        s = 1.0
    elif qd_d < 0.0:
        s = -1.0
    else:
        return 0.0
    f = k_v0 * s + k_v * qd_d
    if k_s != 0.0:
        x = v_meas / v_s
        f += k_s * s * math.exp(-x * x)
    if a_f != 0.0:
        f *= 1.0 + a_f * s
    return f


def sdfc_current_a(k_a0: float, k_a: float, k_v0: float, k_v: float, k_g: float,
                   M_k: int, G_k: int, qd_d: float, qdd_d: float,
                   k_s: float = 0.0, v_s: float = 0.05, v_meas: float = 0.0, a_f: float = 0.0,
                   friction_scale: float = 1.0, gravity_scale: float = 1.0) -> float:
    """I_sdfc [A] of eq. (12), plus our optional Stribeck term (k_s = 0: eq. (12) exactly).

    The Stribeck term ``k_s * sgn(qd_d) * exp(-(v_meas / v_s)^2)`` ([A]; v_s [rad/s]; v_meas the
    Hall edge speed [rad/s]) supplies the breakaway excess of static over Coulomb friction while
    the joint is commanded to move but (nearly) stands still: the paper notes (section 6.2) that
    eq. (10) "cannot accurately calculate the static friction for motor starting", which costs a
    delay at every start. Its sign follows the command (hybrid approach (c)); only its fading
    uses the measured speed, which the Hall edges give well exactly where it matters (at rest).
    ``a_f`` (extension, 0 = the paper's direction-averaged gains) scales the friction terms by
    ``1 + a_f * sgn(qd_d)``: harmonic drives rarely rub alike both ways. ``friction_scale``
    (lambda, extension, 1 = as tuned) scales them once more, ``gravity_scale`` (mu, 1 = as tuned)
    the gravity term: what the in-service adaptation learned (joint_firmware.py step 8a).
    """
    # eq. (12): tau_d = (k_a0 + k_a*M_k)*qdd_d + k_v0*sgn(qd_d) + k_v*qd_d + k_g*G_k
    if not (qd_d > 0.0 or qd_d < 0.0):
        return (k_a0 + k_a * M_k) * qdd_d + k_g * G_k * gravity_scale
    f = friction_current_a(k_v0, k_v, qd_d, k_s, v_s, v_meas, a_f) * friction_scale
    return (k_a0 + k_a * M_k) * qdd_d + f + k_g * G_k * gravity_scale


def posture_current_a(q: float, q_min: float, q_max: float, table) -> float:
    """The posture map extension [A] at joint angle ``q`` [rad]: linear interpolation in ``table``
    (currents [A] at len(table) evenly spaced knots from ``q_min`` to ``q_max`` [rad], q_max > q_min),
    the end knots' values beyond them.

    What it carries: the quasi-static current that goes with the joint's own angle and that eq. (12)
    has no term for (a cable harness's torque, the shape of a gravity error k_g cannot scale away),
    as ``sdfc tune`` measured it (sdfc.tuning.tune_posture_map). A table, not a law: it assumes no
    form for the torque. The compiled firmware computes it with the same operations, in this order.
    """
    n1 = len(table) - 1
    x = (q - q_min) / (q_max - q_min) * n1
    if x <= 0.0:
        return table[0]
    if x >= n1:
        return table[n1]
    k = int(x)
    f = x - k
    return table[k] + (table[k + 1] - table[k]) * f
