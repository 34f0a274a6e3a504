"""Reference trace of ArmPlant: a fixed run's outputs, compared with a recorded file by tolerance.

Why: the plant's hot path (step, sensor_frames, truth) is optimised for speed; an optimisation or
a refactoring must not change what the plant outputs. This test replays a fixed scenario and
compares its records with the reference recorded in ``data/plant_reference.npz``.

Why a tolerance and not bits: the last bits of a simulation depend on the CPU. glibc picks
CPU-specific libm variants (with or without FMA) when it loads, and MuJoCo's collision code takes
CPU-dependent paths, so the same run is bit-identical on one machine and differs in its last bits
on another (seen: a SHA-256 per segment, recorded on one CPU, failed on an AMD EPYC in the
segment with contacts). Bit-identity stays where it is real, within one process:
:func:`test_compiled_and_python_paths_give_the_same_bits` here and test_plant_kernel.py tick by
tick.

Scenario (about 7.7 s of plant time):

* ``main_0`` .. ``main_4``: 5 s from keyframe P2, seed 20261213, a fixed pseudo-random duty
  sequence on all 7 joints (pure-Python ``random.Random``, so it does not depend on numpy):
  piecewise constant levels (0 = shorted windings, small levels below breakaway so joints stick,
  moderate levels, full duty that hits the stage's current limit, out-of-range duties that are
  clipped), ramps through zero and sinusoids; J7 runs fast (several Hall edges per tick) and
  J1..J7 reach their joint limits. Frames are skipped on some ticks and read twice on others,
  truth is read on most ticks; duties are passed as lists, tuples and numpy arrays.
* ``faults``: 1.5 s continuing from there with Hall glitches, a stuck Hall line, current drift,
  external link torques and two obstacles, changed mid-way, then ``clear_faults``.
* ``reset``: ``reset("P1", seed=99)`` for 0.5 s, then ``reset()`` for 0.2 s.
* ``variant``: another plant (no ripple, J1 without current limit, 7 start angles, seed 3), 0.5 s.

Records per segment: every frame read (``frame_tick``, ``hall`` codes, ``current_a``) and every
10th truth read (``truth_tick``, ``time_s`` and the GroundTruth fields, 7 joints each). A change
of the plant's state shows in every later truth read; a change confined to single ticks is what
test_plant_kernel.py (every tick) and test_plant_fast.py (the loops against the models) catch.

Tolerance (:data:`TOLERANCE`, :func:`violations`), per field, relative to ``max(|reference|,
floor)`` with the field's floor in its own unit (1 rad, 1 rad/s, 100 rad/s^2, 1 A, 1 N*m):
q 1e-9, qd 1e-8, qdd 1e-7, currents 1e-8, torques 1e-6 (friction at sticking is a constraint
force, the most sensitive output). Ticks and times exactly. The current reading within one ADC
step (a value on a quantisation threshold may round the other way), Hall codes equal except at
most :data:`HALL_FLIPS_ALLOWED` reads per segment, each to a neighbouring sector (a joint within
a last bit of a sector edge). Measured on this scenario, worst over segments, as a fraction
of the tolerance (the tests below re-run each case):

======================================================  =======  =======  ==========  ==========
run against the reference                                q        qd       tau fric.   Hall flips
======================================================  =======  =======  ==========  ==========
glibc's libm as a CPU without AVX/FMA loads it           1.4e-4   4.0e-4   2.9e-3      0
  (GLIBC_TUNABLES in a subprocess; bits differ)
a one-ulp kick to every qvel, every tick                 1.1e-4   3.7e-4   4.4e-3      0
a plant parameter x (1 + 1e-6), least caught segment:    >= 10    >= 1e2   >= 41       0-3
  bus voltage, J2 gear Coulomb friction, J2 winding
  resistance, J6 gear viscous friction
======================================================  =======  =======  ==========  ==========

So last-bit differences pass with a margin of about 250 (on the most sensitive field) and a
change of one parameter by 1e-6 of its value fails in every segment, by a factor of 10 or more
on q alone.

Horizon: contacts and sticking amplify bit differences over time, so the tolerance holds for a
bounded run length. With the ulp kick above on a contact-rich run (obstacles on J4 and J6, an
external torque on J6, the main duty sequence) the q divergence stayed below 2e-13 rad for 11 s,
stepped to 5e-11 rad there (a stick/slip decision taken the other way), and grew to 5e-10 rad by
20 s (a third of the q tolerance): the tolerance holds for at least 20 s of contact-rich
simulation. The reference's longest continuous run is 6.5 s (``main_0`` .. ``faults``); keep
every continuous run below 20 s.

On another CPU: the libm variants are the ones glibc picks for that CPU's features; a CPU with
AVX2 and FMA (as the recording one) loads the same, one without them loads what the
GLIBC_TUNABLES case above loads. MuJoCo's CPU-dependent collision paths cannot be switched here;
they act where contacts are, and the one-ulp kicks bound what a last-bit difference there does.

Reference file: recorded on an AMD EPYC (glibc 2.36, x86-64) with MuJoCo 4.0.0 and numpy 2.5.5
(its ``meta`` entry says so). It depends on the description's MJCF and Table 2, on MuJoCo and
numpy (the noise streams) and on the literal plant parameters below (not ``PlantParams.load()``,
so that retuning sim.yaml does not move it). Regenerate it (``PYTHONPATH=src python
src/tests/test_plant_reference.py --write``) ONLY when the model is meant to change: a deliberate
change of the plant's equations or random draws, of the MJCF or Table 2, or a MuJoCo / numpy
upgrade; say so in the commit message. Never regenerate to make a refactoring or an
optimisation pass: that is exactly what this test exists to catch.
"""
import dataclasses
import datetime
import json
import math
import os
import pathlib
import platform
import random
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from sdfc.description import load_motors
from sdfc.plant import ArmPlant, Obstacle, PlantParams
from sdfc.plant import kernel as plant_kernel

REFERENCE = pathlib.Path(__file__).resolve().parent / "data" / "plant_reference.npz"
TRUTH_EVERY = 10       # every 10th truth read is recorded
TRUTH_FIELDS = ("q", "qd", "qdd", "i_motor_a", "i_motor_avg_a", "tau_motor_joint_nm", "tau_friction_nm",
                "tau_external_nm")
# field -> (relative tolerance, floor of the scale in the field's unit); see the module docstring
TOLERANCE = {
    "q": (1e-9, 1.0), "qd": (1e-8, 1.0), "qdd": (1e-7, 100.0),
    "i_motor_a": (1e-8, 1.0), "i_motor_avg_a": (1e-8, 1.0),
    "tau_motor_joint_nm": (1e-6, 1.0), "tau_friction_nm": (1e-6, 1.0), "tau_external_nm": (1e-6, 1.0),
}
EXACT_FIELDS = ("frame_tick", "truth_tick", "time_s")   # integers, and time = tick * 1 ms
HALL_FLIPS_ALLOWED = 2
# Hall codes of sectors 0..5 in the positive direction (docs/INTERFACES.md)
_SECTOR_OF_CODE = np.full(8, -99)   # invalid codes 0 and 7: no sector
_SECTOR_OF_CODE[[1, 3, 2, 6, 4, 5]] = np.arange(6)
# glibc 2.36 hwcaps names: load the libm variants a CPU without AVX/FMA gets
OTHER_LIBM = "glibc.cpu.hwcaps=-AVX2,-FMA,-FMA4,-AVX,-AVX512F"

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

def reference_params() -> PlantParams:
    """The plant parameters the reference trace was recorded with."""
    types = {name: dict(resistance_ohm=r, inductance_h=l, rotor_inertia_kgm2=j, ripple_fraction=a,
                        current_limit_a=lim, current_limit_enabled=True, efficiency=1.0)
             for name, (r, l, j, a, lim) in _TYPE_TABLE.items()}
    joints = {name: dict(motor_coulomb_nm=mc, motor_viscous_nms=mv, gear_breakaway_nm=fb, gear_coulomb_nm=fc,
                         stribeck_velocity_rad_s=vs, gear_viscous_nms=bg, asymmetry=a, hall_edge_error=0.02,
                         current_offset_a=off, current_noise_a=sig, adc_bits=12, adc_full_scale_a=10.0)
              for name, (mc, mv, fb, fc, vs, bg, a, off, sig) in _JOINT_TABLE.items()}
    plant = dict(bus_voltage_v=24.0, friction_timeconst_s=0.002, friction_impedance=0.9999,
                 friction_noslip_iterations=3, motor_types=types, joints=joints)
    return PlantParams.from_dict(plant, motors=load_motors(), source="<reference>")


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




class Record:
    """What one segment's run gives: frame reads and every TRUTH_EVERY-th truth read."""

    def __init__(self):
        self.frame_tick, self.hall, self.current_a = [], [], []
        self.truths = []
        self._n_truth = 0

    def frames(self, plant) -> None:
        frames = plant.sensor_frames()
        assert len(frames) == 7
        self.frame_tick.append(plant.tick)
        self.hall.append([f.hall_code for f in frames])
        self.current_a.append([f.current_a for f in frames])

    def truth(self, plant) -> None:
        if self._n_truth % TRUTH_EVERY == 0:
            self.truths.append(plant.truth())
        self._n_truth += 1

    def arrays(self) -> dict[str, np.ndarray]:
        out = {"frame_tick": np.array(self.frame_tick, dtype=np.int64),
               "hall": np.array(self.hall, dtype=np.int8),
               "current_a": np.array(self.current_a, dtype=np.float64),
               "truth_tick": np.array([t.tick for t in self.truths], dtype=np.int64),
               "time_s": np.array([t.time_s for t in self.truths], dtype=np.float64)}
        for f in TRUTH_FIELDS:
            out[f] = np.array([getattr(t, f) for t in self.truths], dtype=np.float64)
        return out


def _drive(plant, duties, rec: Record, k0: int = 0, events=None, before_step=None) -> None:
    """Step through duties, reading frames / truth on a fixed pattern; events: tick -> callable;
    ``before_step(plant)``: a hook run before every step (the perturbation tests use it)."""
    for k, duty in enumerate(duties):
        kk = k0 + k
        if events and k in events:
            events[k](plant, rec)
        if kk % 7 != 3:
            rec.frames(plant)
            if kk % 11 == 5:
                rec.frames(plant)   # a second read in the same tick
        if kk % 13 != 4:
            rec.truth(plant)
        if kk % 17 == 2:
            duty = tuple(duty)
        elif kk % 19 == 8:
            duty = np.array(duty)
        if before_step is not None:
            before_step(plant)
        plant.step(duty)
    rec.truths.append(plant.truth())   # the segment's last state, always


def _fault_events():
    def start(plant, rec):
        q = plant.truth().q
        plant.set_hall_glitch("J3", 150.0)
        plant.set_hall_glitch(6, 40.0)
        rec.frames(plant)
        plant.set_hall_stuck("J1", "B", 1)           # after a read in the same tick: the frame changes
        rec.frames(plant)
        plant.set_current_drift("J5", 0.3)
        plant.set_external_torque("J2", 4.0)
        plant.set_external_torque(5, -0.5)
        plant.set_obstacle("J4", Obstacle(position_rad=q[3] - 0.005, side=1))
        plant.set_obstacle("J6", Obstacle(position_rad=q[5] - 0.01, side=-1, stiffness_nm_per_rad=5000.0,
                                          damping_nms=10.0))

    def change(plant, rec):
        plant.set_external_torque("J2", 0.0)
        plant.set_hall_stuck("J1", None)
        plant.set_hall_stuck("J6", 2, 0)
        plant.set_current_drift("J5", -0.1)
        plant.set_hall_glitch("J3", 0.0)

    def clear(plant, rec):
        plant.clear_faults()

    return {0: start, 700: change, 1000: clear}


def reference_trace(kernel: str = "python", params: PlantParams | None = None,
                    before_step=None) -> dict[str, dict[str, np.ndarray]]:
    """Run the scenario on the given hot path (ArmPlant's ``kernel``): segment -> field -> array."""
    params = params or reference_params()
    out = {}
    plant = ArmPlant(params, seed=20261213, keyframe="P2", kernel=kernel)
    duties = duty_sequence(6500, 7)
    for s in range(5):
        rec = Record()
        _drive(plant, duties[1000 * s:1000 * (s + 1)], rec, k0=1000 * s, before_step=before_step)
        out[f"main_{s}"] = rec.arrays()
    rec = Record()
    _drive(plant, duties[5000:6500], rec, k0=5000, events=_fault_events(), before_step=before_step)
    out["faults"] = rec.arrays()
    rec = Record()
    plant.reset("P1", seed=99)
    _drive(plant, duty_sequence(500, 8), rec, before_step=before_step)
    plant.reset()
    _drive(plant, duty_sequence(200, 9), rec, before_step=before_step)
    out["reset"] = rec.arrays()
    rec = Record()
    p = params.with_all_joints(ripple_fraction=0.0)
    p = p.with_joint("J1", motor=dataclasses.replace(p.joints[0].motor, current_limit_enabled=False))
    variant = ArmPlant(p, seed=3, keyframe=[0.3, -0.4, 0.2, 0.5, -0.3, 0.2, 1.0], kernel=kernel)
    _drive(variant, duty_sequence(500, 10), rec, before_step=before_step)
    out["variant"] = rec.arrays()
    if kernel == "compiled":   # the compiled path really ran (it hands fault ticks to Python)
        for pl in (plant, variant):
            counts = pl._kernel.counts()
            assert counts["step"] > 3 * counts["step_python"] and counts["frames"] > 3 * counts["frames_python"]
    return out


def _adc_step_a() -> float:
    """The largest current-sensor ADC step [A] of the reference parameters."""
    return max(j.current_sensor.adc_full_scale_a / ((1 << j.current_sensor.adc_bits) - 1)
               for j in reference_params().joints)


def deviations(ref: dict, got: dict) -> dict[str, dict[str, float]]:
    """Segment -> field -> worst deviation as a fraction of the field's tolerance (1.0 = at the
    tolerance); ``hall`` counts the differing reads (any non-neighbouring one counts as inf);
    fields that must be exact give inf on any difference, or on a different shape."""
    out = {}
    adc = _adc_step_a()
    for seg, fields in ref.items():
        g = got[seg]
        res = {}
        for name, a in fields.items():
            b = g[name]
            if a.shape != b.shape:
                res[name] = math.inf
            elif name in EXACT_FIELDS:
                res[name] = 0.0 if np.array_equal(a, b) else math.inf
            elif name == "hall":
                diff = a != b
                res[name] = float(diff.sum())
                step = (_SECTOR_OF_CODE[a[diff]] - _SECTOR_OF_CODE[b[diff]]) % 6
                if not np.all((step == 1) | (step == 5)):
                    res[name] = math.inf
            elif name == "current_a":
                res[name] = float(np.abs(a - b).max(initial=0.0) / (1.000001 * adc))
            else:
                rtol, floor = TOLERANCE[name]
                scale = np.maximum(np.abs(a), floor)
                dev = np.abs(a - b) / (rtol * scale)
                res[name] = float(np.nan_to_num(dev, nan=math.inf).max(initial=0.0))
        out[seg] = res
    return out


def violations(ref: dict, got: dict, fraction: float = 1.0) -> list[str]:
    """The (segment, field) pairs whose deviation exceeds ``fraction`` of the tolerance."""
    bad = []
    for seg, res in deviations(ref, got).items():
        for name, v in res.items():
            limit = HALL_FLIPS_ALLOWED if name == "hall" else fraction
            if v > limit:
                bad.append(f"{seg}.{name} ({v:.3g} x tolerance)" if name != "hall" else f"{seg}.hall ({v:g} reads)")
    return bad


def load_reference() -> dict[str, dict[str, np.ndarray]]:
    with np.load(REFERENCE) as z:
        out: dict = {}
        for key in z.files:
            if key == "meta":
                continue
            seg, name = key.split("/")
            out.setdefault(seg, {})[name] = z[key]
    return out


def write_reference(path: pathlib.Path = REFERENCE) -> None:
    trace = reference_trace("python")
    cpu = next((ln.split(":", 1)[1].strip() for ln in open("/proc/cpuinfo") if ln.startswith("model name")),
               platform.processor())
    meta = {"cpu": cpu, "machine": platform.machine(), "libc": " ".join(platform.libc_ver()),
            "mujoco": mujoco.__version__, "numpy": np.__version__, "python": platform.python_version(),
            "recorded": datetime.date.today().isoformat(), "truth_every": TRUTH_EVERY}
    arrays = {f"{seg}/{name}": a for seg, fields in trace.items() for name, a in fields.items()}
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, meta=np.array(json.dumps(meta)), **arrays)
    print(f"wrote {path} ({path.stat().st_size} bytes): {meta}")


@pytest.fixture(scope="module")
def reference():
    return load_reference()


@pytest.fixture(scope="module")
def python_trace():
    return reference_trace("python")


def test_reference_file_says_where_it_was_recorded():
    with np.load(REFERENCE) as z:
        meta = json.loads(str(z["meta"]))
    assert meta["mujoco"] == mujoco.__version__ and meta["numpy"] == np.__version__, (
        f"the reference was recorded with MuJoCo {meta['mujoco']} / numpy {meta['numpy']}; "
        "after an upgrade, check the differences and regenerate (see this file's docstring)")
    assert meta["truth_every"] == TRUTH_EVERY and meta["cpu"]


@pytest.mark.parametrize("kernel", ["python", "compiled"])
def test_plant_output_matches_the_reference_trace(kernel, reference, python_trace):
    if kernel == "compiled":
        try:
            plant_kernel.load()
        except plant_kernel.KernelUnavailable as exc:
            pytest.skip(f"compiled plant kernel unavailable here: {exc}")
        got = reference_trace("compiled")
    else:
        got = python_trace
    bad = violations(reference, got)
    assert not bad, (f"plant output ({kernel} kernel) differs from the reference trace beyond the tolerance: "
                     f"{bad} (see this file's docstring before regenerating)")


def test_compiled_and_python_paths_give_the_same_bits(python_trace):
    """On one machine, in one process, the two hot paths agree to the bit (-0.0 != 0.0)."""
    try:
        plant_kernel.load()
    except plant_kernel.KernelUnavailable as exc:
        pytest.skip(f"compiled plant kernel unavailable here: {exc}")
    compiled = reference_trace("compiled")
    for seg, fields in python_trace.items():
        for name, a in fields.items():
            b = compiled[seg][name]
            assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), f"{seg}.{name}"


def test_other_libm_variants_stay_within_the_tolerance(tmp_path, reference):
    """glibc's libm as a CPU without AVX/FMA would load it (GLIBC_TUNABLES, a subprocess): the
    last bits move (on a CPU that has those features), the records stay within the tolerance."""
    out = tmp_path / "trace.npz"
    env = dict(os.environ, GLIBC_TUNABLES=OTHER_LIBM)
    code = ("import sys, numpy as np; sys.path.insert(0, sys.argv[2]); import test_plant_reference as t; "
            "tr = t.reference_trace('python'); "
            "np.savez(sys.argv[1], **{f'{s}/{n}': a for s, f in tr.items() for n, a in f.items()})")
    subprocess.run([sys.executable, "-c", code, str(out), str(pathlib.Path(__file__).parent)], env=env,
                   check=True, timeout=300)
    got: dict = {}
    with np.load(out) as z:
        for key in z.files:
            seg, name = key.split("/")
            got.setdefault(seg, {})[name] = z[key]
    bad = violations(reference, got)
    assert not bad, f"another libm variant moves the plant beyond the tolerance: {bad}"


def test_last_bit_kicks_every_tick_stay_well_within_the_tolerance(reference):
    """Every tick, every qvel moved by one ulp, randomly up or down: the divergence that last-bit
    differences cause stays bounded over every segment (contacts included), below a tenth of
    the tolerance."""
    rng = random.Random(1)

    def kick(plant):
        qv = plant.data.qvel
        for j in range(len(qv)):
            qv[j] = math.nextafter(qv[j], math.inf if rng.random() < 0.5 else -math.inf)

    got = reference_trace("python", before_step=kick)
    assert any(not np.array_equal(reference[s]["q"], got[s]["q"]) for s in reference), "the kicks changed nothing"
    bad = violations(reference, got, fraction=0.1)
    assert not bad, f"last-bit differences grow to a tenth of the tolerance: {bad}"


def _scaled(p: PlantParams, what: str, factor: float) -> PlantParams:
    if what == "bus_voltage_v":
        return dataclasses.replace(p, bus_voltage_v=p.bus_voltage_v * factor)
    joint, section, field = what.split(".")
    j = p.joints[int(joint[1]) - 1]
    sec = getattr(j, section)
    return p.with_joint(joint, **{section: dataclasses.replace(sec, **{field: getattr(sec, field) * factor})})


@pytest.mark.parametrize("what", ["bus_voltage_v", "J2.friction.gear_coulomb_nm", "J6.friction.gear_viscous_nms"])
def test_a_parameter_changed_by_1e_6_fails_in_every_segment(what, reference):
    """The comparison can fail: one plant parameter x (1 + 1e-6) is caught in every segment."""
    got = reference_trace(None, params=_scaled(reference_params(), what, 1.0 + 1e-6))
    bad = {v.split(".")[0] for v in violations(reference, got)}
    assert bad == set(reference), f"a 1e-6 change of {what} went unnoticed in {sorted(set(reference) - bad)}"


if __name__ == "__main__":
    if sys.argv[1:] == ["--write"]:
        write_reference()
    else:
        dev = deviations(load_reference(), reference_trace("python"))
        for seg, res in dev.items():
            print(seg, " ".join(f"{k}:{v:.2g}" for k, v in res.items()))
