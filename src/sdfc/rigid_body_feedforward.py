"""The ``model`` compensator: the full rigid-body model as a current feedforward in place of the SDFC.

What a user would pick instead of the SDFC (issue 6), made fair (issue 13, item 4): Pinocchio's
RNEA with the URDF's parameters, plus the rotors' inertia through the gear and the same
identified friction the SDFC uses, per 1 ms tick, from the same point of view as the SDFC (eq. 12,
hybrid approach (c)): commanded velocity and acceleration, Hall positions for the pose::

    I_ff = [RNEA(q_hall, qd_d, qdd_d) + r^2 J_m qdd_d] / (k_t r) + I_f(qd_d)

* J_m [kg*m^2, motor side]: the motor datasheet's rotor inertia (:data:`DATASHEET_ROTOR_INERTIA_KGM2`),
  what a user building the model from datasheets has. It does not hold the harmonic drive's wave
  generator, which the simulated arm's rotor inertia includes (sdfc_sim README: 2.4e-5 + 1.6e-5 on
  type 1), so the model's rotor inertia is low by that much, as a datasheet model's would be.
* I_f [A]: the friction part of eq. (12) with the tuned gains, k_v0 sgn(qd_d) + k_v qd_d, times
  (1 + a_f sgn(qd_d)) (:func:`sdfc.firmware.compensator.sdfc_current_a` with its inertia and
  gravity gains zero and no Stribeck term, which needs the Hall edge speed the drivers keep).

``gains=None`` gives the plain rigid-body model (no friction), ``rotor_inertia=False`` no rotors:
the friction-free model of before, for comparison. Used in-process by
:class:`sdfc.experiments.Session` and on the ROS graph by ``sdfc_controller``'s
model_feedforward_node (the same code).
"""
from __future__ import annotations

from sdfc import description
from sdfc.description import JOINTS
from sdfc.firmware.compensator import sdfc_current_a

# Motor rotor inertia as the motors' datasheets would give it [kg*m^2, motor shaft], per Table 2
# motor type: a 57 mm, ~1 kg BLDC of 1000 rpm (type 1); 45 mm flat outrunners (types 2, 3).
DATASHEET_ROTOR_INERTIA_KGM2 = {"type1": 2.4e-5, "type2": 1.8e-5, "type3": 1.8e-5}


class RigidBodyFeedforward:
    """I_ff per joint [A] from q_hall [rad], qd_d [rad/s], qdd_d [rad/s^2] (see the module docstring)."""

    def __init__(self, motors, gains: dict | None = None, rotor_inertia: bool = True):
        """motors: Table 2 (:func:`description.load_motors`); gains: SdfcGains per joint (their
        friction terms are used) or None; rotor_inertia: add the datasheet rotors' r^2 J_m."""
        import numpy as np
        import pinocchio as pin

        self._pin = pin
        self._np = np
        self.model = pin.buildModelFromUrdf(str(description.urdf_path()))
        self.data = self.model.createData()
        self.scale = [1.0 / (motors[j].k_t * motors[j].gear_ratio) for j in JOINTS]
        self.armature = [motors[j].gear_ratio ** 2 * DATASHEET_ROTOR_INERTIA_KGM2[motors[j].motor_type]
                         if rotor_inertia else 0.0 for j in JOINTS]
        self.friction = None if gains is None else [(gains[j].k_v0, gains[j].k_v, gains[j].a_f) for j in JOINTS]

    def __call__(self, tick, q_hall, q_d, qd_d, qdd_d):
        np = self._np
        tau = self._pin.rnea(self.model, self.data, np.asarray(q_hall), np.asarray(qd_d), np.asarray(qdd_d))
        out = [(float(t) + a * acc) * s for t, a, acc, s in zip(tau, self.armature, qdd_d, self.scale)]
        if self.friction is not None:
            out = [i + sdfc_current_a(0.0, 0.0, k_v0, k_v, 0.0, 0, 0, v, 0.0, a_f=a_f)
                   for i, (k_v0, k_v, a_f), v in zip(out, self.friction, qd_d)]
        return out
