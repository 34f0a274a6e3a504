"""The ``model`` compensator: the full rigid-body model as a current feedforward in place of the SDFC.

What a user would pick instead of the SDFC (issue 6): Pinocchio's RNEA with the URDF's
parameters, per 1 ms tick, from the same point of view as the SDFC (eq. 12, hybrid approach
(c)): commanded velocity and acceleration, Hall positions for the pose. No friction and no rotor
inertia (the URDF has neither). Used in-process by :class:`sdfc.experiments.Session` and on the
ROS graph by ``sdfc_controller``'s model_feedforward_node (the same code).
"""
from __future__ import annotations

from sdfc import description
from sdfc.description import JOINTS


class RigidBodyFeedforward:
    """I_ff = RNEA(q_hall, qd_d, qdd_d) / (k_t * r) per joint [A] (q [rad], qd [rad/s], qdd [rad/s^2]).

    Pinocchio with the URDF's parameters (the same point of view as the SDFC: commands for
    velocity and acceleration, Hall positions for the pose), no friction, no rotor inertia.
    """

    def __init__(self, motors):
        import numpy as np
        import pinocchio as pin

        self._pin = pin
        self._np = np
        self.model = pin.buildModelFromUrdf(str(description.urdf_path()))
        self.data = self.model.createData()
        self.scale = [1.0 / (motors[j].k_t * motors[j].gear_ratio) for j in JOINTS]

    def __call__(self, tick, q_hall, q_d, qd_d, qdd_d):
        np = self._np
        tau = self._pin.rnea(self.model, self.data, np.asarray(q_hall), np.asarray(qd_d), np.asarray(qdd_d))
        return [float(t) * s for t, s in zip(tau, self.scale)]
