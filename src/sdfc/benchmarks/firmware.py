"""Benchmark: firmware cost per joint per tick [us] against the paper's 1 ms interrupt budget.

    sdfc bench firmware [--ticks N] [--joints J1,J2,...] [--kernel both|python|compiled]
    python -m sdfc.benchmarks.firmware --ticks 20000

Each joint's firmware runs N ticks of a 60 deg/s move (Hall codes from the INTERFACES.md
geometry, a current magnitude, setpoints every tick, M_k/G_k every 20 ticks), once with each
current-sign method, with each kernel: the Python JointFirmware and the compiled port
(sdfc.firmware.kernel, bit-identical; the cost includes the call from Python and the TickOutput
it returns). Also timed: one board's SPI exchange (encode command, emulated board with two
firmware ticks, decode state). Prints mean and per-call p50/p99/max; asserts nothing.
"""
from __future__ import annotations

import argparse
import math
import statistics
import time

from sdfc.description import JOINTS
from sdfc.firmware import load
from sdfc.firmware import kernel as fw_kernel
from sdfc.firmware.hall import CODE_OF_SECTOR

BUDGET_US = 1000.0


def _inputs(cfg, n):
    """Hall code, current, q_d, qd_d, qdd_d per tick of a 60 deg/s constant-velocity move."""
    v = math.radians(60.0)
    k_e = cfg.pole_pairs * cfg.gear_ratio
    rows = []
    for k in range(n):
        t = k * cfg.dt_s
        q = v * t
        th = k_e * (q - 0.001) + math.pi / 6  # the joint lags a little
        code = CODE_OF_SECTOR[int(math.floor(th / (math.pi / 3))) % 6]
        rows.append((code, 0.8 + 0.05 * math.sin(0.3 * k), q, v, 0.0))
    return rows


def bench_joint(joint: str, n: int, method: str, kernel: str = "python") -> dict:
    """Mean and per-call p50/p99/max [us] of one joint's firmware tick (``kernel``: python | compiled)."""
    cfg = load(joint, {"current_sign_method": method})
    fw = fw_kernel.make_firmware(cfg, kernel)
    rows = _inputs(cfg, n)
    fw.home(0.0, rows[0][0])
    tick, set_dyn = fw.tick, fw.set_dynamics
    t0 = time.perf_counter()
    for k, (c, i, q, qd, qdd) in enumerate(rows):
        if k % 20 == 1:
            set_dyn(30, -40)
        tick(c, i, q, qd, qdd)
    mean_us = (time.perf_counter() - t0) / n * 1e6
    fw2 = fw_kernel.make_firmware(cfg, kernel)
    fw2.home(0.0, rows[0][0])
    per = []
    clock = time.perf_counter_ns
    for c, i, q, qd, qdd in rows:
        a = clock()
        fw2.tick(c, i, q, qd, qdd)
        per.append((clock() - a) / 1000.0)
    per.sort()
    return {"mean": mean_us, "p50": per[len(per) // 2], "p99": per[int(0.99 * len(per))], "max": per[-1]}


def mean_us_per_joint_tick(ticks: int = 5000, joints=JOINTS, method: str | None = None,
                           kernel: str = "python") -> float:
    """Mean firmware cost [us] per joint per tick over ``joints`` (``method`` None: each joint's
    configured current-sign method, what the drivers run), for ``sdfc bench``."""
    means = []
    for j in joints:
        cfg_method = method or load(j).current_sign_method
        means.append(bench_joint(j, ticks, cfg_method, kernel)["mean"])
    return statistics.mean(means)


def bench_board(n: int) -> dict:
    from sdfc.spi import codec
    from sdfc.spi.codec import JointCommand, SlotFlags
    from sdfc.spi.emulated import EmulatedBoard, EmulatedTransport
    from sdfc.spi.link import BoardLink

    cfgs = [load("J1"), load("J2")]
    board = EmulatedBoard(0, cfgs)
    link = BoardLink(EmulatedTransport(board), 0)
    rows = _inputs(cfgs[0], n)
    board.sense(0, rows[0][0], 0.0)
    board.sense(1, rows[0][0], 0.0)
    F = SlotFlags
    link.transfer(0, (JointCommand(F.ACTIVE | F.HOME), JointCommand(F.ACTIVE | F.HOME)))
    t0 = time.perf_counter()
    for k, (c, i, q, qd, qdd) in enumerate(rows, start=1):
        board.sense(0, c, i)
        board.sense(1, c, i)
        cmd = JointCommand(F.ACTIVE | F.SETPOINT, q, qd, qdd)
        link.transfer(k, (cmd, cmd))
    total = (time.perf_counter() - t0) / n * 1e6
    t0 = time.perf_counter()
    frame = codec.CommandFrame(0, 1, 1, (JointCommand(F.ACTIVE, 0.1, 0.2, 0.3, 5, 6),) * 2)
    state = codec.StateFrame(0, 1, 1, (codec.JointState(0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 1, 0),) * 2)
    for _ in range(n):
        codec.decode_command(codec.encode_command(frame))
        codec.decode_state(codec.encode_state(state))
    codec_us = (time.perf_counter() - t0) / n * 1e6
    return {"board_tick": total, "codec_round_trips": codec_us}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="sdfc bench firmware", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--ticks", type=int, default=20000, help="ticks per joint, method and kernel (default 20000)")
    p.add_argument("--joints", default=",".join(JOINTS), help="comma-separated joints (default all)")
    p.add_argument("--kernel", choices=("both", "python", "compiled"), default="both",
                   help="which firmware to time (default both)")
    args = p.parse_args(argv)
    joints = [j.strip() for j in args.joints.split(",") if j.strip()]
    kernels = ["python", "compiled"] if args.kernel == "both" else [args.kernel]
    if "compiled" in kernels:
        try:
            fw_kernel.load()
        except fw_kernel.KernelUnavailable as exc:
            print(f"compiled firmware unavailable ({exc}); timing the Python one only")
            kernels = [k for k in kernels if k != "compiled"] or ["python"]
    print(f"firmware cost per joint per tick, {args.ticks} ticks of a 60 deg/s move; budget {BUDGET_US:.0f} us")
    print(f"{'joint':5} {'sign':8} {'kernel':8} {'mean us':>8} {'p50 us':>7} {'p99 us':>7} {'max us':>8} {'% budget':>8}")
    means = {k: [] for k in kernels}
    for j in joints:
        for method in ("model", "voltage"):
            for kernel in kernels:
                r = bench_joint(j, args.ticks, method, kernel)
                means[kernel].append(r["mean"])
                print(f"{j:5} {method:8} {kernel:8} {r['mean']:8.2f} {r['p50']:7.2f} {r['p99']:7.2f} {r['max']:8.1f} "
                      f"{100 * r['mean'] / BUDGET_US:7.2f}%")
    for kernel in kernels:
        m = statistics.mean(means[kernel])
        print(f"all joints, {kernel}: mean {m:.2f} us per joint per tick; 7 joints in one process ~{7 * m:.0f} us per tick")
    if len(kernels) == 2:
        print(f"compiled / python: {statistics.mean(means['compiled']) / statistics.mean(means['python']):.3f}")
    b = bench_board(max(1000, args.ticks // 4))
    print(f"one board (2 joints, Python firmware) over the emulated SPI link: {b['board_tick']:.2f} us per tick "
          f"(codec encode+decode of both frames: {b['codec_round_trips']:.2f} us)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
