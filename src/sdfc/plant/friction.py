"""Joint friction (motor side + harmonic-drive side), reflected to the joint.

Not the SDFC's two-term model (eq. 10, k_v0*sgn + k_v*qd): static breakaway above the sliding
level, a Stribeck dip between them, viscous friction, and a direction asymmetry.

Sliding friction torque at joint speed v [rad/s] (joint side, d = direction of v):

    tau_f(v) = -sgn(v) * [F_c,d + (F_s,d - F_c,d) * exp(-(v/v_s)^2)] - b*v              (F1)
    F_s,d = r*tau_cm + F_brk*(1 + a*d),  F_c,d = r*tau_cm + F_cg*(1 + a*d),  b = r^2*b_m + b_g

(tau_cm, b_m: motor-side Coulomb and viscous at the motor shaft; F_brk, F_cg, b_g: gear side
at the joint; a: asymmetry.) At rest the joint sticks while |external torque| stays inside
[-F_s,-, F_s,+].

Realisation in MuJoCo (one mj_step per tick):
- ``dof_frictionloss`` = F0 = (F_s,+ + F_s,-)/2: MuJoCo's friction constraint holds the joint
  exactly while the net torque is inside +-F0 and opposes sliding with F0;
- a constant bias torque (F_s,- - F_s,+)/2 in ``qfrc_applied`` shifts that window to
  [-F_s,-, F_s,+] (inside the window the constraint absorbs it; so at rest the net is zero);
- while sliding, :meth:`JointFriction.applied` adds sgn(v)*(F_s,d - level_d(v)) so the total
  follows (F1) (zero at v = 0: continuous);
- viscous b goes into ``dof_damping`` (integrated implicitly by MuJoCo's Euler integrator).
"""
from __future__ import annotations

import math

from sdfc.plant.params import FrictionParams


class JointFriction:
    """Friction of one joint, joint side [N*m]. See module docstring for (F1)."""

    __slots__ = ("frictionloss_nm", "bias_nm", "viscous_nms", "_gap_pos", "_gap_neg", "_inv_vs",
                 "static_pos_nm", "static_neg_nm", "coulomb_pos_nm", "coulomb_neg_nm", "stribeck_velocity_rad_s")

    def __init__(self, p: FrictionParams, gear_ratio: float):
        a = p.asymmetry
        motor = gear_ratio * p.motor_coulomb_nm
        self.static_pos_nm = motor + p.gear_breakaway_nm * (1.0 + a)   # F_s,+
        self.static_neg_nm = motor + p.gear_breakaway_nm * (1.0 - a)   # F_s,-
        self.coulomb_pos_nm = motor + p.gear_coulomb_nm * (1.0 + a)    # F_c,+
        self.coulomb_neg_nm = motor + p.gear_coulomb_nm * (1.0 - a)    # F_c,-
        self.viscous_nms = gear_ratio ** 2 * p.motor_viscous_nms + p.gear_viscous_nms   # b
        self.stribeck_velocity_rad_s = p.stribeck_velocity_rad_s
        self.frictionloss_nm = 0.5 * (self.static_pos_nm + self.static_neg_nm)   # F0
        self.bias_nm = 0.5 * (self.static_neg_nm - self.static_pos_nm)
        self._gap_pos = self.static_pos_nm - self.coulomb_pos_nm
        self._gap_neg = self.static_neg_nm - self.coulomb_neg_nm
        self._inv_vs = 1.0 / p.stribeck_velocity_rad_s

    def applied(self, v: float) -> float:
        """Torque for ``qfrc_applied`` at joint speed v [rad/s]: bias + Stribeck correction [N*m]."""
        x = v * self._inv_vs
        if x > 6.0:    # exp(-36) ~ 2e-16: the Stribeck term has vanished
            return self.bias_nm + self._gap_pos
        if x < -6.0:
            return self.bias_nm - self._gap_neg
        if v > 0.0:
            return self.bias_nm + self._gap_pos * (1.0 - math.exp(-x * x))
        if v < 0.0:
            return self.bias_nm - self._gap_neg * (1.0 - math.exp(-x * x))
        return self.bias_nm

    def sliding_torque(self, v: float) -> float:
        """(F1): the total friction torque while sliding at v != 0 [N*m] (for tests and tables)."""
        x = v * self._inv_vs
        s = math.exp(-x * x)
        if v > 0.0:
            return -(self.coulomb_pos_nm + self._gap_pos * s) - self.viscous_nms * v
        if v < 0.0:
            return (self.coulomb_neg_nm + self._gap_neg * s) - self.viscous_nms * v
        return 0.0
