"""Benchmark: cost of the kinematics node's update, M_k and G_k (eq. 7, 8) + normalisation.

The paper's budget is one 20 ms period on a Raspberry Pi 3 (section 3.3). Prints µs per update.
"""
from __future__ import annotations

import argparse
import random
import time

from sdfc import description, model, urdf


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="sdfc bench model", description=__doc__)
    ap.add_argument("--poses", type=int, default=2000, help="random poses to time (default 2000)")
    args = ap.parse_args(argv)
    chain = urdf.load_chain(description.urdf_path())
    P = description.load_normalisers()
    P_M = [P[j][0] for j in description.JOINTS]
    P_G = [P[j][1] for j in description.JOINTS]
    ranges = description.load_work_ranges()
    rng = random.Random(0)
    poses = [[rng.uniform(*ranges[j]) for j in description.JOINTS] for _ in range(args.poses)]
    times = []
    for q in poses:
        t0 = time.perf_counter()
        M, G = model.mk_gk(chain, q)
        model.normalise(M, P_M)
        model.normalise(G, P_G)
        times.append(time.perf_counter() - t0)
    times.sort()
    n = len(times)
    print(f"kinematics update (mk_gk + normalise), {n} poses: mean {1e6 * sum(times) / n:.1f} us, "
          f"median {1e6 * times[n // 2]:.1f} us, p99 {1e6 * times[int(0.99 * n)]:.1f} us "
          f"(budget 20000 us per 20 ms period)")
    return 0
