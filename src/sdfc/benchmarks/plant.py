"""Cost of the 7-joint plant alone, in-process: simulated seconds per wall second.

    python -m sdfc.benchmarks.plant [--seconds 10] [--seed 1] [--keyframe P2] [--repeat 1] [--kernel K]
    sdfc bench plant -- --seconds 10 --repeat 3

Prints, for the same recorded duties (a crude PD tracking slow sinusoids around the keyframe, so
joints move, reverse, stick and slide), the cost of:
mj_step alone on the plant's model, ``step`` only, ``sensor_frames + step`` (what a lock-step
loop needs), the same with collision detection on every tick (``skip_idle_collision = False``:
what the contact guard saves), and ``sensor_frames + step + truth`` (what the harness does when
it records every tick). With ``--repeat N`` every variant runs N times, interleaved, and the
median is printed (the machine is shared: single runs are noisy). Wall time comes from
time.perf_counter; the plant itself never reads a clock.

The second line says which hot path ran (``--kernel compiled|python|auto``, default
$SDFC_PLANT_KERNEL or auto: see sdfc/plant/kernel.py) and, for the compiled one, how many ticks
and frame reads it handed back to the Python code (none on this trajectory: no faults).
"""
from __future__ import annotations

import argparse
import math
import platform
import statistics
import time

import mujoco

from sdfc.plant import kernel as plant_kernel
from sdfc.plant.arm import ArmPlant
from sdfc.plant.params import PlantParams


def _record_duties(plant, n_ticks: int) -> list[list[float]]:
    """Duties of a crude joint PD with gravity feedforward (on ground truth: a benchmark driver,
    not control code) tracking slow sinusoids around the start posture, so that the replayed run
    moves, sticks and slides like a controlled arm instead of falling to the floor."""
    q0 = plant.truth().q
    out = []
    for k in range(n_ticks):
        t = plant.truth()
        g = plant.data.qfrc_bias.tolist()
        duty = []
        for j, jp in enumerate(plant.params.joints):
            s, m = jp.spec, jp.motor
            ref = q0[j] + 0.3 * math.sin(2 * math.pi * (0.1 + 0.03 * j) * k * 1e-3)
            i = (g[j] + 200.0 * (ref - t.q[j]) - 20.0 * t.qd[j]) / (s.gear_ratio * s.k_t)
            i = max(-s.rated_current_a, min(s.rated_current_a, i))
            v = m.resistance_ohm * i + s.k_t * s.gear_ratio * t.qd[j]
            duty.append(max(-1.0, min(1.0, v / plant.params.bus_voltage_v)))
        out.append(duty)
        plant.step(duty)
    return out


def _rate(seconds_sim: float, wall: float) -> str:
    return f"{seconds_sim / wall:8.1f} sim s / wall s  ({wall / seconds_sim * 1e3:7.2f} us per tick)"


def _timed(plant, duties, frames: bool, truth: bool) -> float:
    """Wall time [s] of one replay of ``duties`` from reset."""
    plant.reset()
    step, read, true = plant.step, plant.sensor_frames, plant.truth
    t0 = time.perf_counter()
    if truth:
        for u in duties:
            read()
            step(u)
            true()
    elif frames:
        for u in duties:
            read()
            step(u)
    else:
        for u in duties:
            step(u)
    return time.perf_counter() - t0


def _mj_step_alone(plant, n: int) -> float:
    plant.reset()
    m, d = plant.model, plant.data
    d.qfrc_applied[:] = d.qfrc_bias   # held up by a constant gravity torque, no contacts
    t0 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(m, d)
    return time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="sdfc bench plant", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per variant (default 10)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--keyframe", default="P2")
    ap.add_argument("--repeat", type=int, default=1, help="runs per variant, median printed (default 1)")
    ap.add_argument("--kernel", choices=plant_kernel.CHOICES, default=None,
                    help="plant hot path (default: $SDFC_PLANT_KERNEL, else auto)")
    args = ap.parse_args(argv)
    n = int(round(args.seconds * 1000))
    params = PlantParams.load()
    plant = ArmPlant(params, seed=args.seed, keyframe=args.keyframe, kernel=args.kernel)
    if plant.kernel == "compiled":
        kernel = f"compiled ({getattr(plant_kernel.find(), 'name', '?')})"
    else:
        kernel = "python" + (" (requested)" if plant_kernel.choice(args.kernel) == "python" else
                             " (compiled unavailable, see the warning)")
    print(f"plant benchmark: {n} ticks per variant, keyframe {args.keyframe}, seed {args.seed}, "
          f"python {platform.python_version()}, mujoco {mujoco.__version__}"
          + (f", median of {args.repeat} runs" if args.repeat > 1 else ""))
    print(f"plant kernel: {kernel}")
    duties = _record_duties(plant, n)   # then replayed: the same trajectory in every variant

    def collision_every_tick() -> float:
        plant.skip_idle_collision = False
        try:
            return _timed(plant, duties, True, False)
        finally:
            plant.skip_idle_collision = True

    variants = [
        ("mj_step alone (reference)", lambda: _mj_step_alone(plant, n)),
        ("step", lambda: _timed(plant, duties, False, False)),
        ("sensor_frames + step", lambda: _timed(plant, duties, True, False)),
        ("  collision every tick", collision_every_tick),
        ("sensor_frames + step + truth", lambda: _timed(plant, duties, True, True)),
    ]
    walls: dict[str, list[float]] = {name: [] for name, _ in variants}
    for _ in range(max(1, args.repeat)):
        for name, run in variants:
            walls[name].append(run())
    for name, _ in variants:
        print(f"  {name:30s} {_rate(args.seconds, statistics.median(walls[name]))}")
    if plant.kernel == "compiled":
        c = plant._kernel.counts()
        print(f"  compiled kernel, all runs: {c['step']} ticks, {c['step_python']} handed to Python; "
              f"{c['frames']} frame reads, {c['frames_python']} handed to Python")
    print("target (issue 3): >= 100 sim s / wall s for the plant alone")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
