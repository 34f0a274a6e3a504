"""The compiled plant kernel (sdfc/plant/kernel.py, _kernel.c) against the Python reference path.

Tick by tick, bit for bit, over a run that exercises what the kernel does and what it hands back
to Python: the stage's current limit, direction reversals, sticking, a Hall sector change on
every tick at high speed, faults switched on, changed and cleared mid-run, reset() with a new
seed, duties of every accepted type (and some it hands back), collision detection toggled. Then
the kernel's aliasing rules (objects the plant returned never change afterwards), errors, the
choice of kernel and the fallback when no compiler is found.
"""
import gc
import math
import os
import struct
import subprocess
import sys
import warnings
import weakref

import numpy as np
import pytest

from sdfc.description import JOINTS
from sdfc.errors import ConfigError, PlantError
from sdfc.plant import ArmPlant, Obstacle, PlantParams
from sdfc.plant import kernel as plant_kernel


def bits(x: float) -> bytes:
    return struct.pack("<d", x)


@pytest.fixture(scope="module")
def compiled():
    """Skip (with the reason) where the compiled kernel cannot be built."""
    try:
        return plant_kernel.load()
    except plant_kernel.KernelUnavailable as exc:
        pytest.skip(f"compiled plant kernel unavailable here: {exc}")


def _duty(k: int) -> list[float]:
    """J1 at full duty (current limit), J2 reversing, J3 below breakaway (sticks), J4 shorted,
    J5 a sinusoid through zero, J6 a slow ramp, J7 at full duty both ways (several Hall sectors
    per tick)."""
    return [1.0 if k % 900 < 600 else -0.2,
            0.6 if (k // 150) % 2 else -0.6,
            0.02,
            0.0,
            0.5 * math.sin(2.0 * math.pi * 3.0 * k * 1e-3),
            -0.3 + 0.6 * (k % 700) / 700.0,
            1.0 if (k // 600) % 2 == 0 else -1.0]


class _DutyList(list):
    pass


def _as_type(k: int, duty: list[float]):
    """The duty in one of the forms callers pass (lists mostly), some the kernel hands back."""
    kind = k % 23
    if kind == 3:
        return tuple(duty)
    if kind == 5:
        return np.array(duty)                          # float64 vector: read as a buffer
    if kind == 7:
        return [np.float64(x) for x in duty]           # numpy scalars
    if kind == 11:
        return _DutyList(duty)                         # not a plain list: handed back to Python
    if kind == 21:
        return [np.int64(round(x)) for x in duty]      # numpy ints: handed back to Python
    if kind == 13:
        return [int(round(x)) for x in duty]           # ints (0 and +-1)
    if kind == 17:
        return [x * 2.5 for x in duty]                 # beyond [-1, 1]: clipped
    if kind == 19:
        return [int(x * 3) for x in duty]              # ints beyond 1: clipped
    return duty


def _faults(plant, k: int) -> None:
    if k == 1500:
        q = plant.truth().q
        plant.set_hall_glitch("J3", 120.0)
        plant.set_hall_stuck("J1", "B", 1)
        plant.set_current_drift("J5", 0.4)
        plant.set_external_torque("J2", 3.0)
        plant.set_obstacle("J4", Obstacle(position_rad=q[3] - 0.004, side=1))
    elif k == 1700:
        plant.set_hall_glitch("J3", 0.0)
        plant.set_hall_stuck("J1", None)
        plant.set_external_torque("J2", 0.0)   # the obstacle stays: fault forces still on
    elif k == 1800:
        plant.set_obstacle("J4", None)         # only the drift is left: frames with faults, plain steps
    elif k == 1900:
        plant.clear_faults()
    elif k == 2300:
        plant.reset("P1", seed=9)
    elif k == 2800:
        plant.skip_idle_collision = False
    elif k == 2900:
        plant.skip_idle_collision = True
    elif k == 3000:
        plant.reset()


def _record(plant, k: int, rec: list) -> None:
    rec.append(plant.tick)
    if k % 5 != 2:   # frames skipped on some ticks, read twice on others
        for fr in plant.sensor_frames():
            rec += (fr.hall_code, bits(fr.current_a))
        if k % 9 == 4:
            rec.append(tuple(plant.sensor_frames()))
    if k % 4 != 1:
        t = plant.truth()
        rec += (t.tick, bits(t.time_s))
        for field in (t.q, t.qd, t.qdd, t.i_motor_a, t.i_motor_avg_a, t.tau_motor_joint_nm, t.tau_friction_nm,
                      t.tau_external_nm):
            rec += [bits(x) for x in field]


def _run(kernel: str, n: int = 3400):
    plant = ArmPlant(PlantParams.load(), seed=5, keyframe="P2", kernel=kernel)
    rec, hall7, limited, qd2, qd3 = [], [], 0, [], []
    for k in range(n):
        _faults(plant, k)
        _record(plant, k, rec)
        hall7.append(plant.sensor_frames()[6].hall_code)
        plant.step(_as_type(k, _duty(k)))
        t = plant.truth()
        limited += abs(t.i_motor_a[0]) == plant.motors[0].current_limit_a
        qd2.append(t.qd[1])
        qd3.append(t.qd[2])
    return plant, rec, hall7, limited, qd2, qd3


def test_compiled_and_python_paths_are_bit_identical_tick_by_tick(compiled):
    ref, rec_py, hall_py, limited, qd2, qd3 = _run("python")
    fast, rec_c, hall_c, *_ = _run("compiled")
    assert fast.kernel == "compiled" and ref.kernel == "python"
    assert len(rec_c) == len(rec_py)
    first = next((i for i, (a, b) in enumerate(zip(rec_c, rec_py)) if a != b), None)
    assert first is None, f"compiled and Python paths differ first at record item {first}"
    assert hall_c == hall_py
    # the run exercised what it claims to
    assert limited > 200                                                   # current limit (J1)
    assert sum(1 for a, b in zip(qd2, qd2[1:]) if a * b < 0.0) >= 10       # reversals (J2)
    assert sum(1 for v in qd3 if abs(v) < 1e-5) > 1000                     # sticking (J3)
    changes = [a != b for a, b in zip(hall_c[100:590], hall_c[101:591])]   # J7 at speed
    assert sum(changes) == len(changes)                                    # a new sector every tick
    counts = fast._kernel.counts()
    assert counts["step_python"] > 300            # fault forces, other duty types: handed back ...
    assert counts["step"] > 4 * counts["step_python"]   # ... the rest compiled
    assert counts["frames_python"] > 100 and counts["frames"] > 4 * counts["frames_python"]
    assert counts["mj_step_full"] >= 100          # skip_idle_collision off for 100 ticks


def test_objects_the_plant_returned_never_change_afterwards(compiled):
    """The kernel refills floats and lists in place only when no one else holds them."""
    plant = ArmPlant(PlantParams.load(), seed=2, keyframe="P2", kernel="compiled")
    kept = []
    guard_q, guard_vals = None, None
    for k in range(600):
        frames = plant.sensor_frames()
        truth = plant.truth()
        motors_i = [m.i for m in plant.motors]
        kept.append((frames, [tuple(f) for f in frames], truth,
                     [[bits(x) for x in getattr(truth, f)] for f in ("q", "qd", "i_motor_a", "tau_motor_joint_nm",
                                                                     "tau_friction_nm")],
                     motors_i, [bits(x) for x in motors_i]))
        if plant._guard_q is guard_q:   # the contact guard's centre is never refilled
            assert [bits(x) for x in guard_q] == guard_vals
        guard_q, guard_vals = plant._guard_q, [bits(x) for x in plant._guard_q]
        plant.step(_duty(k))
    for frames, frame_vals, truth, truth_vals, motors_i, motors_vals in kept:
        assert [tuple(f) for f in frames] == frame_vals
        assert [[bits(x) for x in getattr(truth, f)] for f in ("q", "qd", "i_motor_a", "tau_motor_joint_nm",
                                                               "tau_friction_nm")] == truth_vals
        assert [bits(x) for x in motors_i] == motors_vals
    assert plant._kernel.counts()["step_python"] == 0


@pytest.mark.parametrize("bad", ["nan", "short", "text"])
def test_bad_duties_raise_the_python_errors_and_leave_the_same_state(compiled, bad):
    plants = [ArmPlant(PlantParams.load(), seed=3, kernel=k) for k in ("python", "compiled")]
    errors = []
    for plant in plants:
        for k in range(50):
            plant.step(_duty(k))
        duty = {"nan": [0.1, 0.2, math.nan, 0.0, 0.0, 0.0, 0.0], "short": [0.1] * 6,
                "text": ["0.1"] + [0.0] * 6}[bad]
        with pytest.raises((PlantError, TypeError)) as exc:
            plant.step(duty)
        errors.append((type(exc.value), str(exc.value)))
    assert errors[0] == errors[1]
    if bad == "nan":
        assert errors[0][0] is PlantError and "J3" in errors[0][1]
    a, b = (p.truth() for p in plants)
    assert a == b and plants[0].sensor_frames() == plants[1].sensor_frames()


def test_kernel_choice_argument_environment_and_errors(compiled, monkeypatch):
    p = PlantParams.load()
    assert ArmPlant(p, kernel="python").kernel == "python"
    assert ArmPlant(p, kernel="compiled").kernel == "compiled"
    monkeypatch.setenv("SDFC_PLANT_KERNEL", "python")
    assert ArmPlant(p).kernel == "python"
    assert ArmPlant(p, kernel="auto").kernel == "compiled"   # the argument wins
    monkeypatch.setenv("SDFC_PLANT_KERNEL", "fast")
    with pytest.raises(ConfigError, match="SDFC_PLANT_KERNEL"):
        ArmPlant(p)
    monkeypatch.delenv("SDFC_PLANT_KERNEL")
    assert ArmPlant(p).kernel == "compiled"                  # auto
    with pytest.raises(ConfigError, match="kernel"):
        ArmPlant(p, kernel="C")


def test_unavailable_kernel_falls_back_with_one_warning_or_fails_when_required(monkeypatch):
    monkeypatch.setattr(plant_kernel, "_module", None)
    monkeypatch.setattr(plant_kernel, "_failure", "no C compiler: 'gcc' not found (install gcc)")
    monkeypatch.setattr(plant_kernel, "_warned", False)
    monkeypatch.delenv("SDFC_PLANT_KERNEL", raising=False)
    p = PlantParams.load()
    with pytest.warns(RuntimeWarning, match="pure-Python path.*no C compiler"):
        assert ArmPlant(p).kernel == "python"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert ArmPlant(p).kernel == "python"                # once per process
        assert ArmPlant(p, kernel="python").kernel == "python"
    with pytest.raises(ConfigError, match="'compiled' requested but unavailable.*no C compiler"):
        ArmPlant(p, kernel="compiled")


def test_without_a_compiler_a_fresh_cache_gives_the_python_path(tmp_path):
    """A machine without gcc: a clear warning, the Python path, the same results."""
    code = ("import warnings, struct\n"
            "warnings.simplefilter('always')\n"
            "from sdfc.plant import ArmPlant\n"
            "with warnings.catch_warnings(record=True) as w:\n"
            "    p = ArmPlant(seed=1)\n"
            "print(p.kernel, len(w), str(w[0].message) if w else '')\n"
            "for k in range(200):\n"
            "    p.sensor_frames(); p.step([0.3, -0.2, 0.1, 0.5, -0.5, 0.2, 1.0])\n"
            "print(struct.pack('<7d', *p.truth().q).hex())\n")
    env = dict(os.environ, CC=str(tmp_path / "no-such-cc"), SDFC_PLANT_KERNEL_DIR=str(tmp_path / "cache"))
    env.pop("SDFC_PLANT_KERNEL", None)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    head, q_hex = out.stdout.strip().splitlines()
    assert head.startswith("python 1 ") and "no C compiler" in head
    ref = ArmPlant(seed=1, kernel="python")
    for _ in range(200):
        ref.sensor_frames()
        ref.step([0.3, -0.2, 0.1, 0.5, -0.5, 0.2, 1.0])
    assert struct.pack("<7d", *ref.truth().q).hex() == q_hex


def test_build_is_cached_by_source_and_dependencies(compiled, tmp_path, monkeypatch):
    path = plant_kernel.find()
    assert path is not None and path.is_file() and plant_kernel.cache_key() in path.name
    monkeypatch.setenv("SDFC_PLANT_KERNEL_DIR", str(tmp_path))
    assert plant_kernel.find() is None   # another cache: nothing there yet
    built = plant_kernel.build()
    assert built.parent == tmp_path and built.name == path.name and plant_kernel.find() == built
    assert not [f for f in tmp_path.iterdir() if f.name.startswith(".")]   # no temporary left behind


def test_a_plant_with_the_compiled_kernel_is_freed_by_reference_counting(compiled):
    """The kernel refers to its plant weakly: no cycle keeps a plant (and its MuJoCo data) alive
    until the cyclic garbage collector runs."""
    gc.disable()
    try:
        plant = ArmPlant(PlantParams.load(), kernel="compiled")
        plant.sensor_frames()
        plant.step([0.1] * 7)
        step, ref = plant._kernel_step, weakref.ref(plant)
        del plant
        assert ref() is None
        with pytest.raises(RuntimeError, match="no longer exists"):
            step([0.0] * 7)
    finally:
        gc.enable()


def test_current_sensor_gain_is_read_the_same_by_both_paths(compiled):
    """(C1) with a gain error (issue 14's family): the compiled frames equal the Python ones to
    the bit, and the gain really changes the readings (against the plant without it)."""
    gains = {j: {"current_gain_ratio": 1.0 + 0.013 * (n - 3)} for n, j in enumerate(JOINTS)}
    params = PlantParams.load().with_overrides({"joints": gains})
    runs = {}
    for name, p, kernel in (("py", params, "python"), ("c", params, "compiled"), ("exact", PlantParams.load(), "compiled")):
        plant = ArmPlant(p, seed=3, keyframe="P2", kernel=kernel)
        rec = []
        for k in range(600):
            rec.append(tuple((fr.hall_code, bits(fr.current_a)) for fr in plant.sensor_frames()))
            plant.step(_duty(k))
        runs[name] = rec
    assert runs["c"] == runs["py"]
    differ = sum(a != b for a, b in zip(runs["c"], runs["exact"]))
    assert differ > 300
