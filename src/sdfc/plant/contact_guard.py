"""Contact guard: when MuJoCo's collision detection cannot find a contact, skip it.

Collision detection (broad and narrow phase) is about a fifth of ``mj_step`` on this arm, and
on most ticks it finds nothing: the collision capsules are far from the floor. A step with
``mjDSBL_CONTACT`` set gives bit for bit the same result as a step whose collision detection
found no contact (no contact rows, same constraint set, same solver input), so the plant may
skip it whenever a contact is provably impossible at the configuration being stepped.

The proof is a clearance bound. For every pair of geoms MuJoCo could collide (contype /
conaffinity compatible, different weld bodies, plus explicit ``<pair>``s; exclusions and the
parent filter are ignored, which only adds pairs) a lower bound of their distance minus both
margins is taken from bounding spheres (``geom_rbound``; a static plane by its half space):

    plane p, geom g:   n_p . (x_g - x_p) - r_g - m_p - m_g
    geoms g, h:        |x_g - x_h| - r_g - r_h - m_g - m_h

Contact needs distance < margin, so a pair with bound D > 0 is apart. The bounds are computed
from ``data.geom_xpos`` at one configuration q_ref. At another configuration q, a geom centre
has moved by at most sum_j R_jg |q_j - q_ref,j| <= |R_g| * |q - q_ref| (hinge joints: a point at
distance <= R_jg from joint j's axis moves by at most R_jg per radian; R_jg bounds the distance
from joint j's anchor to the centre of geom g through the kinematic chain's offsets, in every
configuration; Cauchy-Schwarz for the norm). So pair (g, h) stays apart while

    |q - q_ref|_2 < D_gh(q_ref) / (|R_g| + |R_h|)      (|R| = 0 for a static geom)

and :meth:`ContactGuard.free_radius` gives the smallest of these radii: the plant skips
collision detection while ``math.dist(q, q_ref)`` is below it (one call per tick). The guard
turns itself off (always collide) for models it cannot bound: flexes, mocap bodies, height
fields, SDFs, planes on moving bodies, joints other than hinges, or the margin override enabled.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np

_SAFETY_M = 1e-4   # [m] subtracted from every clearance: far above the rounding of the bounds


class ContactGuard:
    """Clearance bound between the geoms MuJoCo could collide (see module docstring)."""

    def __init__(self, model: mujoco.MjModel):
        m = model
        self.usable = self._supported(m)
        self._planes = []               # (plane geom, other geom) pairs
        self._spheres = []              # (geom, geom) pairs, both with a bounding sphere
        if not self.usable:
            return
        geom_type = m.geom_type
        plane = int(mujoco.mjtGeom.mjGEOM_PLANE)
        weld = m.body_weldid[m.geom_bodyid]
        pairs = set()
        for g in range(m.ngeom):
            for h in range(g + 1, m.ngeom):
                if weld[g] == weld[h]:
                    continue   # MuJoCo never collides geoms of one weld body (nor two static ones)
                if (m.geom_contype[g] & m.geom_conaffinity[h]) or (m.geom_contype[h] & m.geom_conaffinity[g]):
                    pairs.add((g, h))
        for k in range(m.npair):
            g, h = sorted((int(m.pair_geom1[k]), int(m.pair_geom2[k])))
            pairs.add((g, h))
        reach = self._reach(m)   # |R_g| per geom [m/rad]
        for g, h in sorted(pairs):
            if geom_type[g] == plane and geom_type[h] == plane:
                continue   # two static planes (planes on moving bodies were rejected)
            if geom_type[h] == plane:
                g, h = h, g
            if geom_type[g] == plane:
                self._planes.append((g, h))
            else:
                self._spheres.append((g, h))
        reach = np.array(reach)
        self._margin = m.geom_margin.copy()
        self._rbound = m.geom_rbound.copy()
        if self._planes:
            p, o = np.array(self._planes).T
            self._plane_geom, self._plane_other = p, o
            self._plane_offset = self._rbound[o] + self._margin[p] + self._margin[o] + _SAFETY_M
            self._plane_reach = reach[o]
        if self._spheres:
            a, b = np.array(self._spheres).T
            self._sphere_a, self._sphere_b = a, b
            self._sphere_offset = self._rbound[a] + self._rbound[b] + self._margin[a] + self._margin[b] + _SAFETY_M
            self._sphere_reach = reach[a] + reach[b]

    @staticmethod
    def _supported(m: mujoco.MjModel) -> bool:
        if m.nflex or m.nmocap or m.opt.enableflags & int(mujoco.mjtEnableBit.mjENBL_OVERRIDE):
            return False
        if np.any(m.jnt_type != int(mujoco.mjtJoint.mjJNT_HINGE)) or np.any(m.jnt_qposadr != np.arange(m.njnt)):
            return False   # the radius is a norm over qpos: one angle per hinge, in joint order
        unbounded = (int(mujoco.mjtGeom.mjGEOM_HFIELD), int(mujoco.mjtGeom.mjGEOM_SDF))
        collidable = (m.geom_contype != 0) | (m.geom_conaffinity != 0)
        collidable[m.pair_geom1] = True
        collidable[m.pair_geom2] = True
        for g in np.flatnonzero(collidable).tolist():
            if m.geom_type[g] in unbounded:
                return False
            if m.geom_type[g] == int(mujoco.mjtGeom.mjGEOM_PLANE) and m.body_weldid[m.geom_bodyid[g]] != 0:
                return False
        return True

    @staticmethod
    def _reach(m: mujoco.MjModel) -> list[float]:
        """|R_g|_2 per geom: R_jg bounds the distance from joint j's anchor to geom g's centre [m]."""
        out = []
        for g in range(m.ngeom):
            r = np.zeros(m.njnt)
            b = int(m.geom_bodyid[g])
            path = float(np.linalg.norm(m.geom_pos[g]))   # geom centre from its body frame
            while b > 0:
                for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b]):
                    r[j] = path + float(np.linalg.norm(m.jnt_pos[j]))
                path += float(np.linalg.norm(m.body_pos[b]))   # body frame from its parent's
                b = int(m.body_parentid[b])
            out.append(float(np.linalg.norm(r)))
        return out

    def free_radius(self, data: mujoco.MjData) -> float:
        """Radius [rad] (2-norm in joint space) around the configuration of ``data.geom_xpos`` /
        ``geom_xmat`` within which no contact is possible; 0 when some pair may touch or the guard
        is not usable, inf when there is nothing to collide."""
        if not self.usable:
            return 0.0
        radius = math.inf
        xpos = data.geom_xpos
        parts = []
        if self._planes:
            p, o = self._plane_geom, self._plane_other
            normal = data.geom_xmat[p][:, 2::3]   # the plane's z axis (column 2 of the row-major matrix)
            gap = np.einsum("ij,ij->i", normal, xpos[o] - xpos[p]) - self._plane_offset
            parts.append((gap, self._plane_reach))
        if self._spheres:
            a, b = self._sphere_a, self._sphere_b
            gap = np.linalg.norm(xpos[a] - xpos[b], axis=1) - self._sphere_offset
            parts.append((gap, self._sphere_reach))
        for gap, reach in parts:
            if not np.all(gap > 0.0):
                return 0.0
            with np.errstate(divide="ignore"):
                radius = min(radius, float(np.min(gap / reach)))
        return radius
