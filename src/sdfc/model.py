"""The paper's simplified mass-point model: dynamic inertia M_k (eq. 7), gravity torque G_k
(eq. 8), the normalisation of section 4.1, and Table 5's maxima over the work ranges.

Any serial :class:`sdfc.urdf.Chain` works. Each moving body k (the links joint k moves, fixed
children merged in) is one mass point m_k at its centre of mass; r_ki runs from joint k's
anchor to body i's centre of mass, eps_k is joint k's unit axis, both in the world frame.

- M_k = sum_{i>=k} m_i |r_ki x eps_k|^2                [kg*m^2]   eq. (7)
- G_k = sum_{i>=k} (r_ki x m_i g_hat) . eps_k           [kg*m]     eq. (8)

``g_hat`` is the unit vector of gravity (default -z of the root frame), so G_k is in kg*m as
Table 5 prints it; ``STANDARD_GRAVITY * G_k`` is the torque [N*m] gravity exerts about joint
k's axis on everything beyond joint k (see :func:`gravity_torques_nm`).
"""
from __future__ import annotations

import math
import weakref
from dataclasses import dataclass
from functools import cached_property
from typing import Mapping, Sequence

import numpy as np

from sdfc.errors import ModelError
from sdfc.urdf import Chain

STANDARD_GRAVITY = 9.80665  # [m/s^2]; the MJCF's gravity is generated from this constant
G_HAT = (0.0, 0.0, -1.0)    # unit gravity direction in the chain's root (world) frame
NORMALISED_LIMIT = 100      # section 4.1: integers in [-100, 100]


@dataclass(frozen=True)
class MassPoints:
    """A chain reduced to what eq. (7) and (8) need, per movable joint k (arrays over k):

    ``origin_rot`` (n,3,3), ``origin_pos`` (n,3) [m]: joint k's frame at q = 0 in joint k-1's
    frame (the root frame for k = 0); ``axis`` (n,3): unit axis in joint k's frame;
    ``mass`` (n,) [kg] and ``com`` (n,3) [m]: body k's mass point in joint k's frame.
    """

    joint_names: tuple[str, ...]
    origin_rot: np.ndarray
    origin_pos: np.ndarray
    axis: np.ndarray
    mass: np.ndarray
    com: np.ndarray

    @property
    def n(self) -> int:
        return len(self.joint_names)

    @cached_property
    def scalar(self) -> tuple:
        """The same constants as Python floats, for the per-pose scalar code:
        (origin_rot as 9-tuples, origin_rot is identity, origin_pos, axis, mass, com)."""
        rot = tuple(tuple(float(v) for v in r.reshape(-1)) for r in self.origin_rot)
        identity = tuple(bool(np.array_equal(r, np.eye(3))) for r in self.origin_rot)
        pos = tuple(tuple(float(v) for v in p) for p in self.origin_pos)
        axis = tuple(tuple(float(v) for v in a) for a in self.axis)
        mass = tuple(float(v) for v in self.mass)
        com = tuple(tuple(float(v) for v in c) for c in self.com)
        return rot, identity, pos, axis, mass, com


def mass_points(chain: Chain) -> MassPoints:
    """The mass-point model of ``chain`` (cached per chain object)."""
    hit = _CACHE.get(id(chain))
    if hit is not None and hit[0]() is chain:
        return hit[1]
    mp = _build_mass_points(chain)
    _CACHE[id(chain)] = (weakref.ref(chain, lambda _r, key=id(chain): _CACHE.pop(key, None)), mp)
    return mp


_CACHE: dict[int, tuple[weakref.ref, MassPoints]] = {}


def _build_mass_points(chain: Chain) -> MassPoints:
    names, rots, poss, axes, masses, coms = [], [], [], [], [], []
    t_acc = np.eye(4)  # current link frame in the current moving body's (joint's) frame
    body = -1          # index of the movable joint whose body we are in (-1: fixed to the root)
    links = chain.links
    for idx, link in enumerate(links):
        if idx > 0:
            joint = chain.joints[idx - 1]
            t_acc = t_acc @ joint.origin_matrix()
            if joint.movable:
                names.append(joint.name)
                rots.append(t_acc[:3, :3].copy())
                poss.append(t_acc[:3, 3].copy())
                axes.append(np.array(joint.axis, float))
                masses.append(0.0)
                coms.append(np.zeros(3))
                t_acc = np.eye(4)
                body += 1
        ine = link.inertial
        if body >= 0 and ine is not None and ine.mass > 0.0:
            c = t_acc[:3, :3] @ np.array(ine.com) + t_acc[:3, 3]
            m_old = masses[body]
            masses[body] = m_old + ine.mass
            coms[body] = (m_old * coms[body] + ine.mass * c) / masses[body]
    if not names:
        raise ModelError(f"{chain.source}: the chain has no revolute or continuous joint")
    return MassPoints(tuple(names), np.array(rots), np.array(poss), np.array(axes), np.array(masses),
                      np.array(coms))


# --- kinematics of the mass points (batched over poses) ----------------------------------

def _skew(a: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _frames(mp: MassPoints, q: np.ndarray):
    """World joint anchors P (N,n,3), axes E (N,n,3), mass points C (N,n,3) for poses q (N,n)."""
    n_poses = q.shape[0]
    rot = np.broadcast_to(np.eye(3), (n_poses, 3, 3))
    pos = np.zeros((n_poses, 3))
    P = np.empty((n_poses, mp.n, 3))
    E = np.empty_like(P)
    C = np.empty_like(P)
    eye = np.eye(3)
    for k in range(mp.n):
        pos = pos + rot @ mp.origin_pos[k]
        rot = rot @ mp.origin_rot[k]
        P[:, k] = pos
        E[:, k] = rot @ mp.axis[k]
        K = _skew(mp.axis[k])
        s = np.sin(q[:, k])[:, None, None]
        c = np.cos(q[:, k])[:, None, None]
        rot = rot @ (eye + s * K + (1.0 - c) * (K @ K))  # Rodrigues: Rot(eps_k, q_k)
        C[:, k] = pos + rot @ mp.com[k]
    return P, E, C


def _reverse_cumsum(x: np.ndarray, axis: int) -> np.ndarray:
    return np.flip(np.cumsum(np.flip(x, axis), axis), axis)


def _mk_gk_batch(mp: MassPoints, q: np.ndarray, g_hat: np.ndarray):
    """M (N,n) [kg*m^2] eq. (7) and G (N,n) [kg*m] eq. (8) for poses q (N,n) [rad].

    With S_k = sum_{i>=k} m_i c_i, m_k' = sum_{i>=k} m_i and A_k = sum_{i>=k} m_i r_ki r_ki^T:
    M_k = tr(A_k) - eps_k^T A_k eps_k  (|r x e|^2 = |r|^2 - (r.e)^2), and
    G_k = ((S_k - m_k' p_k) x g_hat) . eps_k.
    """
    P, E, C = _frames(mp, q)
    m = mp.mass
    m_tail = _reverse_cumsum(m, 0)                                    # (n,)
    S = _reverse_cumsum(m[None, :, None] * C, 1)                      # (N,n,3)
    Q = _reverse_cumsum(m[None, :, None, None] * C[..., :, None] * C[..., None, :], 1)
    A = (Q - P[..., :, None] * S[..., None, :] - S[..., :, None] * P[..., None, :]
         + m_tail[None, :, None, None] * P[..., :, None] * P[..., None, :])
    trace = A[..., 0, 0] + A[..., 1, 1] + A[..., 2, 2]
    M = trace - np.einsum("...i,...ij,...j->...", E, A, E)            # eq. (7)
    lever = S - m_tail[None, :, None] * P                             # sum_i m_i r_ki
    G = np.einsum("...i,...i->...", np.cross(lever, g_hat), E)        # eq. (8)
    return M, G


def mk_gk(chain: Chain, q: Sequence[float], g_hat: Sequence[float] = G_HAT) -> tuple[list[float], list[float]]:
    """M_k [kg*m^2] (eq. 7) and G_k [kg*m] (eq. 8) of every movable joint at pose q [rad].

    ``g_hat``: unit gravity direction in the root frame. Returns two lists of floats in the
    chain's joint order. Plain Python floats (no numpy per call): this runs every 20 ms in the
    kinematics task, and for 7 joints scalar code is faster than small-array numpy.
    """
    mp = mass_points(chain)
    if len(q) != mp.n:
        raise ModelError(f"pose: need {mp.n} joint angles [rad] ({', '.join(mp.joint_names)}), got {len(q)}")
    gx, gy, gz = (float(v) for v in g_hat)
    P, E, C = _frames_scalar(mp.scalar, q)
    m = mp.scalar[4]
    n = mp.n
    M = [0.0] * n
    G = [0.0] * n
    for k in range(n):
        px, py, pz = P[k]
        ex, ey, ez = E[k]
        mk = 0.0
        lx = ly = lz = 0.0  # sum_i m_i r_ki
        for i in range(k, n):
            mi = m[i]
            if mi == 0.0:
                continue
            cx, cy, cz = C[i]
            rx, ry, rz = cx - px, cy - py, cz - pz
            ux, uy, uz = ry * ez - rz * ey, rz * ex - rx * ez, rx * ey - ry * ex  # r_ki x eps_k
            mk += mi * (ux * ux + uy * uy + uz * uz)                               # eq. (7)
            lx += mi * rx
            ly += mi * ry
            lz += mi * rz
        M[k] = mk
        # eq. (8): sum_i (r_ki x m_i g_hat) . eps_k = ((sum_i m_i r_ki) x g_hat) . eps_k
        G[k] = (ly * gz - lz * gy) * ex + (lz * gx - lx * gz) * ey + (lx * gy - ly * gx) * ez
    return M, G


def _frames_scalar(tables, q: Sequence[float]):
    """World joint anchors P, axes E and mass points C (lists of 3-tuples) at pose q [rad]."""
    rot, identity, pos, axis, _, com = tables
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    x = y = z = 0.0
    P, E, C = [], [], []
    for k, qk in enumerate(q):
        qk = float(qk)
        if not math.isfinite(qk):
            raise ModelError(f"pose: joint angle {k} must be finite, got {qk!r}")
        tx, ty, tz = pos[k]
        x, y, z = (x + r00 * tx + r01 * ty + r02 * tz, y + r10 * tx + r11 * ty + r12 * tz,
                   z + r20 * tx + r21 * ty + r22 * tz)
        if not identity[k]:
            a = rot[k]
            r00, r01, r02, r10, r11, r12, r20, r21, r22 = (
                r00 * a[0] + r01 * a[3] + r02 * a[6], r00 * a[1] + r01 * a[4] + r02 * a[7], r00 * a[2] + r01 * a[5] + r02 * a[8],
                r10 * a[0] + r11 * a[3] + r12 * a[6], r10 * a[1] + r11 * a[4] + r12 * a[7], r10 * a[2] + r11 * a[5] + r12 * a[8],
                r20 * a[0] + r21 * a[3] + r22 * a[6], r20 * a[1] + r21 * a[4] + r22 * a[7], r20 * a[2] + r21 * a[5] + r22 * a[8])
        ax, ay, az = axis[k]
        P.append((x, y, z))
        E.append((r00 * ax + r01 * ay + r02 * az, r10 * ax + r11 * ay + r12 * az, r20 * ax + r21 * ay + r22 * az))
        # Rot(eps_k, q_k) by Rodrigues, then R <- R * Rot
        c, s = math.cos(qk), math.sin(qk)
        v = 1.0 - c
        b00, b01, b02 = c + ax * ax * v, ax * ay * v - az * s, ax * az * v + ay * s
        b10, b11, b12 = ay * ax * v + az * s, c + ay * ay * v, ay * az * v - ax * s
        b20, b21, b22 = az * ax * v - ay * s, az * ay * v + ax * s, c + az * az * v
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = (
            r00 * b00 + r01 * b10 + r02 * b20, r00 * b01 + r01 * b11 + r02 * b21, r00 * b02 + r01 * b12 + r02 * b22,
            r10 * b00 + r11 * b10 + r12 * b20, r10 * b01 + r11 * b11 + r12 * b21, r10 * b02 + r11 * b12 + r12 * b22,
            r20 * b00 + r21 * b10 + r22 * b20, r20 * b01 + r21 * b11 + r22 * b21, r20 * b02 + r21 * b12 + r22 * b22)
        cx, cy, cz = com[k]
        C.append((x + r00 * cx + r01 * cy + r02 * cz, y + r10 * cx + r11 * cy + r12 * cz,
                  z + r20 * cx + r21 * cy + r22 * cz))
    return P, E, C


def mk_gk_batch(chain: Chain, q, g_hat: Sequence[float] = G_HAT) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised :func:`mk_gk` for many poses: q (N, n) [rad] -> M (N, n) [kg*m^2], G (N, n)
    [kg*m] (used by the Table 5 search)."""
    mp = mass_points(chain)
    qa = np.asarray(q, dtype=float)
    if qa.ndim != 2 or qa.shape[1] != mp.n:
        raise ModelError(f"poses: need shape (N, {mp.n}) [rad], got {qa.shape}")
    if not np.all(np.isfinite(qa)):
        raise ModelError("poses: joint angles must be finite")
    return _mk_gk_batch(mp, qa, np.asarray(g_hat, float))


def gravity_torques_nm(chain: Chain, q: Sequence[float], g: float = STANDARD_GRAVITY,
                       g_hat: Sequence[float] = G_HAT) -> list[float]:
    """Eq. (8) in N*m: g * G_k, the torque gravity [m/s^2] exerts about joint k's axis on the
    bodies beyond joint k (the holding torque is its negative)."""
    _, G = mk_gk(chain, q, g_hat)
    return [g * v for v in G]


# --- normalisation (section 4.1) ----------------------------------------------------------

def normalise(values: Sequence[float], P) -> list[int]:
    """Section 4.1: clip(round(P * v), -100, 100) per entry; P is one factor or one per entry.

    Rounds half away from zero (as C's lround does in a driver). Non-finite input -> ModelError.
    """
    vals = list(values)
    factors = list(P) if isinstance(P, (list, tuple, np.ndarray)) else [P] * len(vals)
    if len(factors) != len(vals):
        raise ModelError(f"normalise: {len(vals)} values but {len(factors)} factors P")
    out = []
    for i, (v, p) in enumerate(zip(vals, factors)):
        x = float(p) * float(v)
        if not math.isfinite(x):
            raise ModelError(f"normalise: entry {i}: P * value = {p!r} * {v!r} is not finite")
        r = math.floor(abs(x) + 0.5)
        r = r if x >= 0 else -r
        out.append(int(max(-NORMALISED_LIMIT, min(NORMALISED_LIMIT, r))))
    return out


def normalisers_from_maxima(maxima: Mapping[str, Mapping[str, float]]) -> dict[str, tuple[float, float]]:
    """P_M = 100 / max M_k, P_G = 100 / max |G_k| per joint (0 where the maximum is 0), as
    Table 5 derives its coefficients."""
    def p(x: float) -> float:
        return NORMALISED_LIMIT / x if x > 1e-12 else 0.0
    return {j: (p(v["M_k_max"]), p(v["G_k_max"])) for j, v in maxima.items()}


# --- Table 5: maxima over the work ranges ------------------------------------------------

def _moves_mass(mp: MassPoints) -> list[bool]:
    """Whether turning joint j can move any mass point (False beyond the last massive body,
    and for the last massive body's joint if its point sits on that joint's axis)."""
    massive = [k for k in range(mp.n) if mp.mass[k] > 0.0]
    last = massive[-1] if massive else -1
    out = []
    for j in range(mp.n):
        if j < last:
            out.append(True)
        elif j == last:
            out.append(bool(np.linalg.norm(np.cross(mp.com[j], mp.axis[j])) > 1e-12))
        else:
            out.append(False)
    return out


def _leading_vertical(mp: MassPoints, g_hat: np.ndarray) -> int:
    """How many leading joints turn about the gravity direction whatever the pose (rotations
    about g_hat leave every G_k unchanged)."""
    rot = np.eye(3)
    count = 0
    for k in range(mp.n):
        rot = rot @ mp.origin_rot[k]
        if np.linalg.norm(np.cross(rot @ mp.axis[k], g_hat)) > 1e-12:
            break
        count += 1
    return count


def table5_maxima(chain: Chain, work_ranges: Mapping[str, tuple[float, float]], *,
                  grid_points: int = 9, candidates: int = 4, tol_rad: float = 1e-7,
                  g_hat: Sequence[float] = G_HAT) -> dict[str, dict]:
    """Maximum M_k and |G_k| over the box of work ranges, and the poses that reach them.

    ``work_ranges``: joint name -> (min, max) [rad] (a joint not listed uses its URDF limits,
    or [-pi, pi] if it has none). Only joints that can change a quantity are searched: for M_k
    the joints beyond k (eq. 7 measures distances to axis k, which joints up to k do not
    change); for G_k every joint except the leading ones that turn about gravity (they orient
    axis k, so they matter); joints that move no mass are held at 0 (clipped into range).
    Search: a grid of ``grid_points`` per joint over that box, then a compass search from the
    best ``candidates`` grid points, halving the step down to ``tol_rad``; deterministic.

    Returns ``{joint: {"M_k_max": [kg*m^2], "G_k_max": [kg*m] (of |G_k|),
    "M_k_pose": [rad], "G_k_pose": [rad]}}``.
    """
    mp = mass_points(chain)
    g = np.asarray(g_hat, float)
    joints = {j.name: j for j in chain.movable_joints}
    lo = np.empty(mp.n)
    hi = np.empty(mp.n)
    for k, name in enumerate(mp.joint_names):
        if name in work_ranges:
            lo[k], hi[k] = work_ranges[name]
        elif joints[name].lower is not None:
            lo[k], hi[k] = joints[name].lower, joints[name].upper
        else:
            lo[k], hi[k] = -math.pi, math.pi
        if not lo[k] <= hi[k]:
            raise ModelError(f"work range of {name}: min {lo[k]} > max {hi[k]}")
    moves = _moves_mass(mp)
    vertical = _leading_vertical(mp, g)
    relevant_M = [[j for j in range(k + 1, mp.n) if moves[j]] for k in range(mp.n)]
    relevant_G = [[j for j in range(vertical, mp.n) if moves[j]] for _ in range(mp.n)]
    q_rest = np.clip(0.0, lo, hi)

    def evaluate(poses: np.ndarray) -> np.ndarray:
        """(N, 2n) objectives: M_k then |G_k|."""
        M, G = _mk_gk_batch(mp, poses, g)
        return np.concatenate([M, np.abs(G)], axis=1)

    # One grid per distinct set of relevant joints (M_1 and all G_k share one), the others at rest.
    n_obj = 2 * mp.n
    dims_of = relevant_M + relevant_G
    groups: dict[tuple[int, ...], list[int]] = {}
    for o in range(n_obj):
        groups.setdefault(tuple(dims_of[o]), []).append(o)
    result_val = np.zeros(n_obj)
    result_pose = np.tile(q_rest, (n_obj, 1))
    for dims, objs in groups.items():
        dims = list(dims)
        axes_vals = [np.linspace(lo[j], hi[j], grid_points) for j in dims]
        shape = tuple(len(a) for a in axes_vals)
        mesh = (np.stack(np.meshgrid(*axes_vals, indexing="ij"), axis=-1).reshape(-1, len(dims))
                if dims else np.zeros((1, 0)))
        poses = np.tile(q_rest, (mesh.shape[0], 1))
        poses[:, dims] = mesh
        vals = np.concatenate([evaluate(poses[i:i + 8192]) for i in range(0, len(poses), 8192)])
        grid_idx = np.stack(np.unravel_index(np.arange(len(poses)), shape), axis=-1) if dims else None
        for o in objs:
            for start_i in _separated_best(vals[:, o], grid_idx, candidates):
                pose, val = _compass_search(evaluate, o, poses[start_i].copy(), float(vals[start_i, o]), dims,
                                            lo, hi, grid_points, tol_rad)
                if val > result_val[o] + 1e-15:
                    result_val[o], result_pose[o] = val, pose
    out = {}
    for k, name in enumerate(mp.joint_names):
        out[name] = {"M_k_max": float(result_val[k]), "G_k_max": float(result_val[mp.n + k]),
                     "M_k_pose": result_pose[k].tolist(), "G_k_pose": result_pose[mp.n + k].tolist()}
    return out


def _separated_best(values: np.ndarray, grid_idx: np.ndarray | None, count: int, scan: int = 4096) -> list[int]:
    """Indices of up to ``count`` best grid points, each more than one grid step (in some joint)
    away from the ones already taken, so that the local searches start on different peaks."""
    order = np.argsort(-values, kind="stable")
    if grid_idx is None:
        return [int(order[0])]
    picked: list[int] = []
    for i in order[:scan]:
        if all(np.abs(grid_idx[i] - grid_idx[p]).max() > 1 for p in picked):
            picked.append(int(i))
            if len(picked) == count:
                break
    return picked


def _compass_search(evaluate, o: int, pose: np.ndarray, val: float, dims: list[int], lo, hi,
                    grid_points: int, tol_rad: float):
    """Local refinement of objective ``o`` over joints ``dims`` inside [lo, hi] (best-move
    compass search with step halving)."""
    if not dims:
        return pose, val
    step = np.array([(hi[j] - lo[j]) / max(grid_points - 1, 1) / 2.0 for j in dims])
    while step.max() > tol_rad:
        trials = []
        for i, j in enumerate(dims):
            for sgn in (1.0, -1.0):
                t = pose.copy()
                t[j] = min(hi[j], max(lo[j], t[j] + sgn * step[i]))
                trials.append(t)
        trials = np.array(trials)
        vals = evaluate(trials)[:, o]
        b = int(np.argmax(vals))
        if vals[b] > val + 1e-15:
            pose, val = trials[b], float(vals[b])
        else:
            step = step / 2.0
    return pose, val
