"""The compiled hot path of :class:`sdfc.plant.arm.ArmPlant`: build, cache, load, choose.

Why: the plant runs 1000 ticks per simulated second, and issue 3 asks for >= 100 simulated
seconds per wall second for ``sensor_frames() + step(duty)``, i.e. <= 10 us per tick, of which
``mj_step`` alone takes ~5.5 us on this arm. The per-joint Python loops of ``step`` and
``sensor_frames`` cost ~10 us more; ``_kernel.c`` (a CPython extension module, our own code,
~850 lines) runs exactly those loops and calls ``mj_step`` itself through libmujoco, without
the Python binding's call overhead.

What is compiled (``_kernel.c``), per tick:

* ``step``: duty clip, (M1) exact current update including the stage's current-limit branch,
  (M2) ripple factor, (M3) joint torque, (F1) friction for ``qfrc_applied``, the contact guard's
  choice of model (inside the contact-free ball: the model with collision detection off) and
  ``mj_step``; then the tick count and the calls of the plant's own ``_draw_noise_block`` /
  ``_draw_glitches`` at the tick boundary, as the Python step does.
* with any issue-13 effect on (``ArmPlant._effects_on``; :mod:`sdfc.plant.effects`): per joint
  (M2) at the offset motor angle and ``effects_joint`` (cogging, harmonic-drive friction,
  LuGre, cable harness) as ``ArmPlant._step_effects`` does, the tick's ``dof_frictionloss`` and
  ``dof_damping`` written into both models before ``mj_step``, the effect state stored where the
  Python path keeps it.
* ``sensor_frames`` (no Hall fault, no current drift): Hall sector cache lookup (with the Hall
  phase offset) and, on a sector
  change, ``HallSensor.sector_bounds``; the ADC code of (C1), rounded half to even like
  Python's ``round()``, clipped; the interned ``SensorFrame`` of that reading.

What stays in Python (``arm.py``, the reference): ``truth``, ``reset``, fault injection, ticks
with fault forces active (obstacle, external torque) and frame reads with Hall faults or
current drift, ``ContactGuard.free_radius`` (called back when q leaves the contact-free ball),
and every case where Python would raise or could branch differently on a NaN or inf (the kernel
then hands the whole tick or read back, untouched, and the Python code runs it: same result,
same exception). The state lives where the Python path keeps it (the plant's attributes), so
either path can run any tick; the kernel refers to its plant weakly (no reference cycle). It
refills the state's lists (with new float objects; floats are never overwritten) when nothing
but the plant holds them (reference count 1, so no one can see the change); anything handed out
(``truth()`` lists, ``motors``, the guard's centre) is never written again.

Duty types: a list or tuple of floats, ints or numpy.float64, or a 1-D float64 buffer (a numpy
vector) run compiled; anything else (e.g. numpy.float32 values) runs the Python step, where
numpy's promotion rules apply as they always did (float32 duties are partly computed in
float32). With numpy.float64 duties the Python path's state and truth lists hold numpy floats;
the compiled path stores Python floats of the same values. Units are arm.py's, SI throughout
(rad, rad/s, A, V, N*m, s); costs here are wall time per 1 ms tick.

Why bit-identical: the same doubles (the constants are read from ``ArmPlant._step_consts`` /
``_sensor_consts`` / the ``HallSensor`` objects), the same operations in the same order (C's
left-to-right evaluation of the same expressions), IEEE double arithmetic compiled with
``-O2 -ffp-contract=off -fno-fast-math`` and no ``-march`` (so no fused multiply-add, no
reassociation, no reciprocal tricks), and libm's ``sin`` / ``cos`` / ``exp`` / ``log``, the
functions Python's ``math`` module calls (same process, same library). The contact guard's
``math.dist(q, q_ref) < radius`` is decided by a plain sum of squares when that is at least
1e-13 (relative) away from the radius, and by ``math.dist`` itself otherwise.
src/tests/test_plant_reference.py (a recorded trace, by tolerance; the two paths to the bit in
one process) and test_plant_fast.py run against both kernels; test_plant_kernel.py compares the
two tick by tick.

Choosing: ``ArmPlant(..., kernel=...)`` or the environment variable ``SDFC_PLANT_KERNEL``:
``auto`` (default: compiled when it can be built and loaded, else the Python path with one
warning giving the reason), ``compiled`` (an error when unavailable), ``python``.
``ArmPlant.kernel`` tells which one runs; ``sdfc bench plant`` prints it.

Building: ``python -m sdfc.plant.kernel build`` (tools/setup.sh runs it), or lazily on the
first plant that wants it. Needs a C compiler (``$CC``, default gcc), the Python headers and
the mujoco wheel's headers + libmujoco (it ships both). The shared object is cached under
``src/sdfc/plant/_compiled/`` (not committed; ``$SDFC_PLANT_KERNEL_DIR`` overrides, and an
unwritable package directory falls back to ``$XDG_CACHE_HOME/sdfc/plant-kernel``), named by a
hash of the source, the flags, the Python version and ABI and the MuJoCo version and location,
so a changed source or upgraded dependency builds a new one. ``python -m sdfc.plant.kernel
info`` shows what would be used and why.

Limitation: a MuJoCo engine error (``mju_error``) inside the compiled ``mj_step`` would end the
process the way MuJoCo's default handler does, where the Python binding raises
``mujoco.FatalError``; none is reachable with the plant's models (arena overflow is a warning).
"""
from __future__ import annotations

import os
import sys
import warnings
from pathlib import Path

import mujoco

from sdfc import cbuild
from sdfc.cbuild import KernelUnavailable  # noqa: F401 - the kernel's error, raised and caught by name here
from sdfc.errors import ConfigError

SOURCE = Path(__file__).with_name("_kernel.c")
MODULE = "sdfc.plant._ckernel"
ENV_CHOICE = "SDFC_PLANT_KERNEL"
ENV_DIR = "SDFC_PLANT_KERNEL_DIR"
CHOICES = ("auto", "compiled", "python")
# bit-exactness depends on these: no FMA contraction, no fast-math, no -march (see module docstring)
CFLAGS = cbuild.CFLAGS

_module = None            # the loaded extension module
_failure: str | None = None   # why it could not be loaded (remembered: one attempt per process)
_warned = False


def _compiler() -> list[str]:
    return cbuild.compiler()


def _mujoco_dir() -> Path:
    return Path(mujoco.__file__).resolve().parent


def _mujoco_library() -> Path:
    """libmujoco as the wheel ships it (libmujoco.so.<version>), the one the bindings load."""
    d = _mujoco_dir()
    exact = d / f"libmujoco.so.{mujoco.__version__}"
    if exact.is_file():
        return exact
    found = sorted(d.glob("libmujoco.so*"))
    if not found:
        raise KernelUnavailable(f"no libmujoco.so* in {d}")
    return found[0]


def cache_key() -> str:
    """Hash of everything the shared object depends on (source, flags, Python ABI, MuJoCo)."""
    return cbuild.digest([SOURCE.read_bytes(), *cbuild.python_key_parts(), mujoco.__version__, str(_mujoco_dir())])


def _file_name() -> str:
    return f"_ckernel-{cache_key()}{cbuild.ext_suffix()}"


def cache_dirs() -> list[Path]:
    """Where the shared object is looked for, first writable one built into."""
    return cbuild.cache_dirs(Path(__file__).parent, ENV_DIR, "plant-kernel")


def find() -> Path | None:
    """The cached shared object for the current source and dependencies, if built."""
    return cbuild.find(_file_name(), cache_dirs())


def build(force: bool = False, verbose: bool = False) -> Path:
    """Compile ``_kernel.c`` into the cache (unless already there); return the shared object."""
    if not force and (path := find()) is not None:
        return path
    cc = cbuild.check_compiler()
    py_include = cbuild.python_include()
    mj_include = _mujoco_dir() / "include"
    if not (mj_include / "mujoco" / "mujoco.h").is_file():
        raise KernelUnavailable(f"no MuJoCo headers: {mj_include / 'mujoco' / 'mujoco.h'} missing")
    lib = _mujoco_library()

    def command(out: Path) -> list[str]:
        return [*cc, *CFLAGS, f"-I{py_include}", f"-I{mj_include}", str(SOURCE), "-o", str(out),
                f"-L{lib.parent}", f"-l:{lib.name}", f"-Wl,-rpath,{lib.parent}", "-lm"]

    return cbuild.compile_into_cache(cache_dirs(), _file_name(), "_ckernel-*", command, verbose)


def load():
    """The extension module, built if needed; raises :class:`KernelUnavailable` with the reason.
    One attempt per process: a failure is remembered."""
    global _module, _failure
    if _module is not None:
        return _module
    if _failure is not None:
        raise KernelUnavailable(_failure)
    try:
        path = build()
        module = cbuild.load_extension(MODULE, path)
        linked = module.mujoco_version()[0]
        if linked != mujoco.mj_version():
            raise KernelUnavailable(f"{path} is linked to MuJoCo {linked}, the bindings are {mujoco.mj_version()}")
    except KernelUnavailable as exc:
        _failure = str(exc)
        raise
    except (ImportError, OSError) as exc:
        _failure = f"cannot load the compiled kernel: {exc}"
        raise KernelUnavailable(_failure) from exc
    _module = module
    return module


def choice(kernel: str | None = None) -> str:
    """The requested kernel: the argument, else $SDFC_PLANT_KERNEL, else "auto"."""
    value = kernel if kernel is not None else (os.environ.get(ENV_CHOICE) or "auto")
    if value not in CHOICES:
        where = "kernel" if kernel is not None else ENV_CHOICE
        raise ConfigError(f"{where}: must be one of {CHOICES}, got {value!r}")
    return value


def attach(plant, kernel: str | None = None):
    """The compiled kernel bound to ``plant`` (an ArmPlant whose constants and state are set up),
    or None for the Python path (see :func:`choice`; "auto" warns once per process when the
    compiled kernel is unavailable)."""
    global _warned
    want = choice(kernel)
    if want == "python":
        return None
    try:
        module = load()
    except KernelUnavailable as exc:
        if want == "compiled":
            raise ConfigError(f"kernel: 'compiled' requested but unavailable: {exc}") from exc
        if not _warned:
            _warned = True
            warnings.warn(f"sdfc.plant: compiled plant kernel unavailable, using the pure-Python path "
                          f"(same results, about 2x slower): {exc}  (set {ENV_CHOICE}=python to choose it "
                          "explicitly)", RuntimeWarning, stacklevel=3)
        return None
    from sdfc.plant.arm import SensorFrame

    halls = [(h._inv_res, h.resolution_rad, h.edges_per_rev, tuple(h.edge_errors), h.sector_bounds,
              h.phase_offset) for h in plant.halls]
    effects = [tuple(c) for c in plant._effect_consts] if plant._effects_on else None
    compliance = ((tuple(None if c is None else tuple(c) for c in plant._compliance), list(plant._armature),
                   bool(plant._friction_rows_in_dof_order)) if plant._compliance_on else None)
    return module.Kernel(plant, plant.model, plant._model_nocontact, plant.data, plant._step_consts,
                         [m._tau for m in plant._motors], plant._sensor_consts, halls, SensorFrame, effects,
                         compliance)


def main(argv=None) -> int:
    return cbuild.kernel_main(argv, "python -m sdfc.plant.kernel", "plant kernel", build=build, load=load, choice=choice,
                              find=find, unavailable=KernelUnavailable, env_choice=ENV_CHOICE,
                              label="kernel", describe=lambda: f"cache key {cache_key()}; cache dirs {[str(d) for d in cache_dirs()]}", doc=__doc__)


if __name__ == "__main__":
    raise SystemExit(main())
