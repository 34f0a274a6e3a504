"""Golden trace of ArmPlant: every output bit of a fixed run is pinned by a SHA-256 per segment.

Why: the plant's hot path (step, sensor_frames, truth) is optimised for speed; an optimisation
must not change a single bit of what the plant outputs. This test replays a fixed scenario and
compares the SHA-256 of each segment's packed output with the digests recorded from the
unoptimised implementation (commit c3bf642, before the speed work).

Scenario (about 7.7 s of plant time, ~0.3 s of wall time):

* ``main``: 5 s from keyframe P2, seed 20261213, a fixed pseudo-random duty sequence on all 7
  joints (pure-Python ``random.Random``, so it does not depend on numpy): piecewise constant
  levels (0 = shorted windings, small levels below breakaway so joints stick, moderate levels,
  full duty that hits the stage's current limit, out-of-range duties that are clipped), ramps
  through zero and sinusoids; J7 runs fast (several Hall edges per tick) and J1..J7 reach
  their joint limits. Frames are skipped on some ticks and read twice on others, truth is
  read on most ticks; duties are passed as lists, tuples and numpy arrays.
* ``faults``: 1.5 s continuing from there with Hall glitches, a stuck Hall line, current drift,
  external link torques and two obstacles, changed mid-way, then ``clear_faults``.
* ``reset``: ``reset("P1", seed=99)`` for 0.5 s, then ``reset()`` for 0.2 s.
* ``variant``: another plant (no ripple, J1 without current limit, 7 start angles, seed 3), 0.5 s.

Each record packs, as little-endian float64: the tick, then per frame read (hall_code,
current_a) x 7, then every GroundTruth field (tick, time_s, q, qd, qdd, i_motor_a,
i_motor_avg_a, tau_motor_joint_nm, tau_friction_nm, tau_external_nm). Bit-exact: -0.0 != 0.0.

The plant parameters are the literal below (the sim.yaml values at recording time), not
``PlantParams.load()``, so that retuning sim.yaml does not move the golden digests. The trace
still depends on the description's MJCF and Table 2 (sdfc_description), on MuJoCo (4.0.0) and
numpy (2.5.5: the noise streams) and on the CPU's floating point (x86-64).

Both hot paths must give these digests: the compiled kernel and the pure-Python reference
(sdfc/plant/kernel.py); the compiled case is skipped, with the reason, only where the kernel
cannot be built (no C compiler).

Regenerating (``PYTHONPATH=src python src/tests/test_plant_golden.py`` prints the digests to
paste into GOLDEN) is legitimate ONLY when the model is meant to change: a deliberate change of
the plant's equations or random draws agreed with the lead, a change of the MJCF or Table 2,
or a MuJoCo / numpy upgrade. Then say so in the commit message. Never regenerate to make a
refactoring or an optimisation pass: that is exactly what this test exists to catch.
"""
import dataclasses
import hashlib
import math
import random
import struct

import numpy as np
import pytest

from sdfc.description import load_motors
from sdfc.plant import ArmPlant, Obstacle, PlantParams
from sdfc.plant import kernel as plant_kernel

# per joint: motor_coulomb, motor_viscous, gear_breakaway, gear_coulomb, stribeck v_s, gear_viscous, asymmetry,
# current_offset, current_noise
_JOINT_TABLE = {
    "J1": (0.02, 1.0e-4, 11.5, 8.5, 0.02, 6.0, 0.05, 0.03, 0.02),
    "J2": (0.02, 1.0e-4, 5.5, 4.0, 0.02, 2.5, -0.04, -0.02, 0.02),
    "J3": (0.02, 1.0e-4, 15.0, 11.5, 0.02, 8.0, 0.06, 0.02, 0.02),
    "J4": (0.02, 1.0e-4, 12.0, 9.0, 0.02, 5.5, -0.05, 0.025, 0.02),
    "J5": (0.004, 1.5e-5, 1.3, 0.95, 0.03, 0.2, 0.04, -0.015, 0.015),
    "J6": (0.004, 1.5e-5, 3.2, 2.4, 0.03, 1.0, -0.06, 0.01, 0.015),
    "J7": (0.004, 1.5e-5, 2.4, 1.8, 0.03, 0.3, 0.05, 0.02, 0.015),
}
_TYPE_TABLE = {   # resistance, inductance, rotor inertia, ripple, current limit
    "type1": (2.0, 0.004, 4.0e-5, 0.03, 7.2),
    "type2": (1.6, 0.0005, 2.1e-5, 0.03, 6.5),
    "type3": (1.6, 0.0005, 2.1e-5, 0.03, 6.5),
}

GOLDEN = {
    "main_0": "688a5b7b034f5aace0ac50a950b1a74f00ec49f3816cc1d02b219b41ed82be8b",
    "main_1": "721c55048de3bd2a3c8d2ae9d5878475b074113e0914e1bbdbda84551cf8c664",
    "main_2": "1ef2eda1f30a892abc2c2cbd1d62bffe91b0f1930a3184a1fe56a68541c1ebd4",
    "main_3": "2b579968054894962262556f4c18dd080a100e3995e3a3cf043e674c28a15201",
    "main_4": "1d9f2602d721b133d86c1fb5e740d0c4ebc0ffa53111e714af5fe7f2eaac6c28",
    "faults": "4f9a9727dfbd129eb020cd871feb2bbbe59af25276d8f56397d5d56846e5f12d",
    "reset": "6c6a77f4b49f9c2f5eea2acd53da4624e94caf4c412f6c22c827879141baf8e4",
    "variant": "880d7efd8b7c15b811f3f7a89e8349a1bacbc6b09e49d50cd8d85474b3269ba1",
}


def golden_params() -> PlantParams:
    """The plant parameters the golden digests were recorded with."""
    types = {name: dict(resistance_ohm=r, inductance_h=l, rotor_inertia_kgm2=j, ripple_fraction=a,
                        current_limit_a=lim, current_limit_enabled=True, efficiency=1.0)
             for name, (r, l, j, a, lim) in _TYPE_TABLE.items()}
    joints = {name: dict(motor_coulomb_nm=mc, motor_viscous_nms=mv, gear_breakaway_nm=fb, gear_coulomb_nm=fc,
                         stribeck_velocity_rad_s=vs, gear_viscous_nms=bg, asymmetry=a, hall_edge_error=0.02,
                         current_offset_a=off, current_noise_a=sig, adc_bits=12, adc_full_scale_a=10.0)
              for name, (mc, mv, fb, fc, vs, bg, a, off, sig) in _JOINT_TABLE.items()}
    plant = dict(bus_voltage_v=24.0, friction_timeconst_s=0.002, friction_impedance=0.9999,
                 friction_noslip_iterations=3, motor_types=types, joints=joints)
    return PlantParams.from_dict(plant, motors=load_motors(), source="<golden>")


def duty_sequence(n_ticks: int, seed: int) -> list[list[float]]:
    """A fixed pseudo-random duty sequence, n_ticks x 7 (see module docstring)."""
    rng = random.Random(seed)
    out = [[0.0] * 7 for _ in range(n_ticks)]
    for j in range(7):
        k = 0
        sign = 1.0 if j % 2 == 0 else -1.0
        prev = 0.0
        while k < n_ticks:
            length = rng.randint(15, 350)
            if rng.random() < 0.7:
                sign = -sign
            kind = rng.random()
            if j == 6 and kind < 0.3:
                kind = 0.6   # J7: more fast motion (Hall edge-heavy)
            seg = []
            if kind < 0.12:                                   # shorted windings
                seg = [0.0] * length
            elif kind < 0.32:                                 # below breakaway: sticks (or slips under gravity)
                v = sign * rng.uniform(0.0, 0.06)
                seg = [v] * length
            elif kind < 0.52:                                 # moderate
                v = sign * rng.uniform(0.06, 0.45)
                seg = [v] * length
            elif kind < 0.70:                                 # full duty: current limit
                v = sign * rng.uniform(0.8, 1.0)
                seg = [v] * length
            elif kind < 0.78:                                 # out of range: clipped
                v = sign * rng.choice((1.0, 1.3, 1.9999, 2.0, 3.5))
                seg = [v] * length
            elif kind < 0.90:                                 # ramp from the previous level through zero
                end = sign * rng.uniform(0.0, 0.7)
                seg = [prev + (end - prev) * (i + 1) / length for i in range(length)]
            else:                                             # sinusoid
                amp, f, ph = rng.uniform(0.05, 0.8), rng.uniform(0.5, 8.0), rng.uniform(0.0, 6.3)
                seg = [amp * math.sin(2.0 * math.pi * f * i * 1e-3 + ph) for i in range(length)]
            for i, v in enumerate(seg[:n_ticks - k]):
                out[k + i][j] = v
            prev = seg[-1]
            k += length
    return out


def _pack_truth(vals: list, t) -> None:
    vals += (t.tick, t.time_s)
    for f in (t.q, t.qd, t.qdd, t.i_motor_a, t.i_motor_avg_a, t.tau_motor_joint_nm, t.tau_friction_nm,
              t.tau_external_nm):
        assert len(f) == 7
        vals += f


def _pack_frames(vals: list, frames) -> None:
    assert len(frames) == 7
    for fr in frames:
        vals += (fr.hall_code, fr.current_a)


def _drive(plant, duties, vals: list, k0: int = 0, events=None) -> None:
    """Step through duties, packing frames / truth on a fixed pattern of reads; events: tick -> callable."""
    for k, duty in enumerate(duties):
        kk = k0 + k
        if events and k in events:
            events[k](plant, vals)
        vals.append(plant.tick)
        if kk % 7 != 3:
            _pack_frames(vals, plant.sensor_frames())
            if kk % 11 == 5:
                _pack_frames(vals, plant.sensor_frames())   # a second read in the same tick
        if kk % 13 != 4:
            _pack_truth(vals, plant.truth())
        if kk % 17 == 2:
            duty = tuple(duty)
        elif kk % 19 == 8:
            duty = np.array(duty)
        plant.step(duty)
    _pack_truth(vals, plant.truth())


def _digest(vals: list) -> str:
    return hashlib.sha256(struct.pack(f"<{len(vals)}d", *vals)).hexdigest()


def _fault_events():
    def start(plant, vals):
        q = plant.truth().q
        plant.set_hall_glitch("J3", 150.0)
        plant.set_hall_glitch(6, 40.0)
        _pack_frames(vals, plant.sensor_frames())
        plant.set_hall_stuck("J1", "B", 1)           # after a read in the same tick: the frame changes
        _pack_frames(vals, plant.sensor_frames())
        plant.set_current_drift("J5", 0.3)
        plant.set_external_torque("J2", 4.0)
        plant.set_external_torque(5, -0.5)
        plant.set_obstacle("J4", Obstacle(position_rad=q[3] - 0.005, side=1))
        plant.set_obstacle("J6", Obstacle(position_rad=q[5] - 0.01, side=-1, stiffness_nm_per_rad=5000.0,
                                          damping_nms=10.0))

    def change(plant, vals):
        plant.set_external_torque("J2", 0.0)
        plant.set_hall_stuck("J1", None)
        plant.set_hall_stuck("J6", 2, 0)
        plant.set_current_drift("J5", -0.1)
        plant.set_hall_glitch("J3", 0.0)

    def clear(plant, vals):
        plant.clear_faults()

    return {0: start, 700: change, 1000: clear}


def golden_trace(kernel: str = "python") -> dict[str, str]:
    """Run the scenario on the given hot path (ArmPlant's ``kernel``); digest per segment."""
    out = {}
    plant = ArmPlant(golden_params(), seed=20261213, keyframe="P2", kernel=kernel)
    duties = duty_sequence(6500, 7)
    for s in range(5):
        vals: list = []
        _drive(plant, duties[1000 * s:1000 * (s + 1)], vals, k0=1000 * s)
        out[f"main_{s}"] = _digest(vals)
    vals = []
    _drive(plant, duties[5000:6500], vals, k0=5000, events=_fault_events())
    out["faults"] = _digest(vals)
    vals = []
    plant.reset("P1", seed=99)
    _drive(plant, duty_sequence(500, 8), vals)
    plant.reset()
    _drive(plant, duty_sequence(200, 9), vals)
    out["reset"] = _digest(vals)
    vals = []
    p = golden_params().with_all_joints(ripple_fraction=0.0)
    p = p.with_joint("J1", motor=dataclasses.replace(p.joints[0].motor, current_limit_enabled=False))
    variant = ArmPlant(p, seed=3, keyframe=[0.3, -0.4, 0.2, 0.5, -0.3, 0.2, 1.0], kernel=kernel)
    _drive(variant, duty_sequence(500, 10), vals)
    out["variant"] = _digest(vals)
    if kernel == "compiled":   # the compiled path really ran (it hands fault ticks to Python)
        for pl in (plant, variant):
            counts = pl._kernel.counts()
            assert counts["step"] > 3 * counts["step_python"] and counts["frames"] > 3 * counts["frames_python"]
    return out


@pytest.mark.parametrize("kernel", ["python", "compiled"])
def test_plant_output_is_bit_identical_to_the_golden_trace(kernel):
    if kernel == "compiled":
        try:
            plant_kernel.load()
        except plant_kernel.KernelUnavailable as exc:
            pytest.skip(f"compiled plant kernel unavailable here: {exc}")
    got = golden_trace(kernel)
    changed = [name for name in GOLDEN if got[name] != GOLDEN[name]]
    assert not changed, (f"plant output ({kernel} kernel) differs from the golden trace in segments {changed} "
                         "(see this file's docstring before regenerating)")


if __name__ == "__main__":
    for name, digest in golden_trace().items():
        print(f'    "{name}": "{digest}",')
