"""Benchmark: cost of the kinematics node's update, M_k and G_k (eq. 7, 8) + normalisation.

The paper's budget is one 20 ms period on a Raspberry Pi 3 (section 3.3). Prints µs per update.
``pinocchio_us`` times Pinocchio's RNEA and generalized gravity on the same URDF (``sdfc bench``).
"""
from __future__ import annotations

import argparse
import random
import time

from sdfc import description, model, urdf


def kinematics_update_us(n_poses: int = 2000, seed: int = 0) -> dict:
    """The kinematics node's update (mk_gk + normalise) over ``n_poses`` random poses in Table 8's
    work ranges: mean, median, p99 [us] and n."""
    chain = urdf.load_chain(description.urdf_path())
    P = description.load_normalisers()
    P_M = [P[j][0] for j in description.JOINTS]
    P_G = [P[j][1] for j in description.JOINTS]
    ranges = description.load_work_ranges()
    rng = random.Random(seed)
    poses = [[rng.uniform(*ranges[j]) for j in description.JOINTS] for _ in range(n_poses)]
    times = []
    for q in poses:
        t0 = time.perf_counter()
        M, G = model.mk_gk(chain, q)
        model.normalise(M, P_M)
        model.normalise(G, P_G)
        times.append(time.perf_counter() - t0)
    times.sort()
    n = len(times)
    return {"n": n, "mean_us": 1e6 * sum(times) / n, "median_us": 1e6 * times[n // 2],
            "p99_us": 1e6 * times[int(0.99 * n)]}


def pinocchio_us(n_calls: int = 5000, seed: int = 0) -> dict:
    """Pinocchio on the URDF: mean [us] of ``pin.rnea`` (q, v, a) and of
    ``pin.computeGeneralizedGravity`` (q) over ``n_calls`` random states in the work ranges."""
    import numpy as np
    import pinocchio as pin

    pm = pin.buildModelFromUrdf(str(description.urdf_path()))
    data = pm.createData()
    ranges = description.load_work_ranges()
    rng = random.Random(seed)
    lo = [ranges[j][0] for j in description.JOINTS]
    hi = [ranges[j][1] for j in description.JOINTS]
    if pm.nq != len(lo):
        raise ValueError(f"pinocchio model of {description.urdf_path()} has nq {pm.nq}, expected {len(lo)}")
    qs = [np.array([rng.uniform(a, b) for a, b in zip(lo, hi)]) for _ in range(n_calls)]
    vs = [np.array([rng.uniform(-1.0, 1.0) for _ in lo]) for _ in range(n_calls)]
    accs = [np.array([rng.uniform(-2.0, 2.0) for _ in lo]) for _ in range(n_calls)]
    rnea, grav = pin.rnea, pin.computeGeneralizedGravity
    t0 = time.perf_counter()
    for q, v, a in zip(qs, vs, accs):
        rnea(pm, data, q, v, a)
    t_rnea = (time.perf_counter() - t0) / n_calls
    t0 = time.perf_counter()
    for q in qs:
        grav(pm, data, q)
    t_grav = (time.perf_counter() - t0) / n_calls
    return {"n": n_calls, "rnea_us": 1e6 * t_rnea, "gravity_us": 1e6 * t_grav, "pinocchio": pin.__version__}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="sdfc bench model", description=__doc__)
    ap.add_argument("--poses", type=int, default=2000, help="random poses to time (default 2000)")
    args = ap.parse_args(argv)
    r = kinematics_update_us(args.poses)
    print(f"kinematics update (mk_gk + normalise), {r['n']} poses: mean {r['mean_us']:.1f} us, "
          f"median {r['median_us']:.1f} us, p99 {r['p99_us']:.1f} us "
          f"(budget 20000 us per 20 ms period)")
    return 0
