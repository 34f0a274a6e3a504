"""The compiled joint firmware: build, cache, load, choose (:func:`make_firmware`).

Why compiled: one joint's 1 ms interrupt (:class:`sdfc.firmware.joint_firmware.JointFirmware.tick`)
costs 6-9 us of Python per joint tick (``sdfc bench firmware``; ~50 us per arm tick for seven
joints, 3x that on a loaded machine), all under the GIL; the compiled tick 0.3-0.7 us, called from
Python and returning its TickOutput. A driver's 1 kHz loop should run the firmware without the GIL (the other threads of the
driver node keep running), and the in-process harness (experiments, LocalDrivers) gets faster.
``_firmware.c`` (a CPython extension module, our own code) is the whole firmware in C: the plain
C API of ``_firmware.h`` (``sdfc_fw_tick`` etc., no Python objects, which ``_driver_loop.c`` calls
when it is there) plus the type ``sdfc.firmware._cfirmware.Firmware``, a drop-in for JointFirmware
(same constructor, ``tick`` signature and defaults, ``home``, ``set_dynamics``, ``reset``,
``configure``, ``counters`` and the attributes other code reads; it returns real ``TickOutput``
dataclass instances, their slots filled directly: running the dataclass' ``__init__`` alone costs
~0.38 us, as much as the whole compiled tick with the direct fill (~0.42 us), and a C type of its
own would save only the eleven number objects while no longer being a TickOutput for isinstance,
``==`` with the reference's outputs, dataclasses.asdict and repr).

What is compiled: everything of one tick: Hall decoding and edge velocity (hall.py), the adaptive
LPFs (lpf.py), the current sign (current_sign.py, all three methods, the winding observer), the PIs
(pi.py), the final approach (final_approach.py), watchdog and over-current (protections.py), the
SDFC current of eq. (12) with its extensions (compensator.py), the offset calibration and the
signal flow of joint_firmware.py; also home / set_dynamics / reset / configure. The configuration
is read from the FirmwareConfig dataclass by field name after ``sdfc.firmware.config.validate``
(Python); run-time errors (``configure`` of a field that cannot change, homing on an invalid code)
raise the same FirmwareError messages.

Why bit-identical: the Python stays the reference and the C gives the same doubles: the same
constants (read from the config, its ``resolution_rad`` / ``k_e_v_s_per_rad`` properties as Python
computes them), the same operations in the same order (C's left-to-right evaluation of the same
expressions; ints converted to double where Python's int * float converts them), IEEE double
arithmetic compiled with ``-O2 -ffp-contract=off -fno-fast-math`` and no ``-march`` (no fused
multiply-add, no reassociation), libm's ``exp`` (what ``math.exp`` calls, same process, same
library), ``rint`` for ``round()`` (half to even). NaN and inf propagate as in Python (the same
comparisons, each false with a NaN). src/tests/test_firmware_kernel.py compares both tick by tick,
every TickOutput field, the counters, the attributes and the blocks' state (``Firmware._state()``).

Where Python raises: the one exception the Python tick can raise for floats and ints is round()
of an infinite q_d / resolution in the final approach (a setpoint near 1e306 rad, or one
extrapolated that far); the C tick stops at the same point with the same state changes and the
type raises the same OverflowError (``sdfc_fw.tick_error`` for C callers, see _firmware.h). Not
mirrored (outside anything the callers pass): arguments are converted to double / int at the call,
so a wrong type raises TypeError before the tick changes any state (the reference raises part-way)
and numpy.float32 inputs are computed in double (the reference computes parts in float32);
``hall_error_limit`` must be <= 1024 (``_cfirmware.HALL_ERRORS_MAX``; the schema allows 1e6: the
constructor / configure raise ConfigError, and :func:`make_firmware` under ``auto`` then uses the
Python firmware); ``home`` refuses angles beyond 2**62 Hall counts (OverflowError; the reference
takes any finite angle); the C ``sdfc_fw_set_dynamics`` ignores NaN / inf (the type raises
ValueError / OverflowError like the reference). Attributes of the Python blocks (``fw.hall``,
``fw.velocity_pi``, ``fw.watchdog``, ``fw.final_approach``) are not exposed; ``_state()`` gives
their values and ``_hold_q`` is there.

Choosing: ``make_firmware(cfg, kernel=...)`` or the environment variable ``SDFC_FIRMWARE_KERNEL``:
``auto`` (default: compiled when it can be built and loaded, else JointFirmware with one warning
giving the reason), ``compiled`` (an error when unavailable), ``python``. LocalDrivers and
experiments use it; the emulated SPI boards keep JointFirmware (they emulate a board, not the
harness's hot path). ``sdfc bench firmware`` times both.

Building: ``python -m sdfc.firmware.kernel build`` (tools/setup.sh runs it), or lazily on the
first firmware that wants it. Needs a C compiler (``$CC``, default gcc) and the Python headers; no
MuJoCo. Sources: ``_firmware.c`` and, when present, ``_driver_loop.c`` (compiled into the same
extension; ``sdfc_loop_register`` is weak in _firmware.c). The shared object is cached under
``src/sdfc/firmware/_compiled/`` (not committed; ``$SDFC_FIRMWARE_KERNEL_DIR`` overrides, an
unwritable package directory falls back to ``$XDG_CACHE_HOME/sdfc/firmware-kernel``), named by a
hash of the sources and headers (``_*.h``), the flags, the compiler and the Python version and ABI.
``python -m sdfc.firmware.kernel info`` shows what would be used and why. The generic parts
(compiler, cache, atomic install, hashing) are shared with the plant kernel in :mod:`sdfc.cbuild`.
"""
from __future__ import annotations

import os
import sys
import warnings
from pathlib import Path

from sdfc import cbuild
from sdfc.cbuild import KernelUnavailable
from sdfc.errors import ConfigError

HERE = Path(__file__).parent
MODULE = "sdfc.firmware._cfirmware"
ENV_CHOICE = "SDFC_FIRMWARE_KERNEL"
ENV_DIR = "SDFC_FIRMWARE_KERNEL_DIR"
CHOICES = ("auto", "compiled", "python")
CFLAGS = cbuild.CFLAGS
SOURCE_NAMES = ("_firmware.c", "_driver_loop.c")


def sources() -> list[Path]:
    """The C files compiled into the extension: those of SOURCE_NAMES that exist."""
    return [HERE / n for n in SOURCE_NAMES if (HERE / n).is_file()]


def headers() -> list[Path]:
    """The headers the sources include (``_*.h`` here)."""
    return sorted(HERE.glob("_*.h"))


SOURCES = sources()

_module = None            # the loaded extension module
_failure: str | None = None   # why it could not be loaded (remembered: one attempt per process)
_warned = False


def cache_key() -> str:
    """Hash of everything the shared object depends on (sources, headers, flags, compiler, Python)."""
    parts: list[bytes | str] = []
    for p in sources() + headers():
        parts += [p.name, p.read_bytes()]
    return cbuild.digest([*parts, *cbuild.python_key_parts()])


def _file_name() -> str:
    return f"_cfirmware-{cache_key()}{cbuild.ext_suffix()}"


def cache_dirs() -> list[Path]:
    """Where the shared object is looked for, first writable one built into."""
    return cbuild.cache_dirs(HERE, ENV_DIR, "firmware-kernel")


def find() -> Path | None:
    """The cached shared object for the current sources, if built."""
    return cbuild.find(_file_name(), cache_dirs())


def build(force: bool = False, verbose: bool = False) -> Path:
    """Compile the sources into the cache (unless already there); return the shared object."""
    if not force and (path := find()) is not None:
        return path
    cc = cbuild.check_compiler()
    py_include = cbuild.python_include()
    srcs = [str(p) for p in sources()]

    def command(out: Path) -> list[str]:
        return [*cc, *CFLAGS, f"-I{py_include}", f"-I{HERE}", *srcs, "-o", str(out), "-lm"]

    return cbuild.compile_into_cache(cache_dirs(), _file_name(), "_cfirmware-*", command, verbose)


def load():
    """The extension module, built if needed; raises :class:`KernelUnavailable` with the reason.
    One attempt per process: a failure is remembered."""
    global _module, _failure
    if _module is not None:
        return _module
    if _failure is not None:
        raise KernelUnavailable(_failure)
    try:
        module = cbuild.load_extension(MODULE, build())
    except KernelUnavailable as exc:
        _failure = str(exc)
        raise
    except (ImportError, OSError) as exc:
        _failure = f"cannot load the compiled firmware: {exc}"
        raise KernelUnavailable(_failure) from exc
    _module = module
    return module


def choice(kernel: str | None = None) -> str:
    """The requested kernel: the argument, else $SDFC_FIRMWARE_KERNEL, else "auto"."""
    value = kernel if kernel is not None else (os.environ.get(ENV_CHOICE) or "auto")
    if value not in CHOICES:
        where = "kernel" if kernel is not None else ENV_CHOICE
        raise ConfigError(f"{where}: must be one of {CHOICES}, got {value!r}")
    return value


def _fallback(reason: str) -> None:
    global _warned
    if not _warned:
        _warned = True
        warnings.warn(f"sdfc.firmware: compiled firmware unavailable, using the Python JointFirmware "
                      f"(same results, slower): {reason}  (set {ENV_CHOICE}=python to choose it explicitly)",
                      RuntimeWarning, stacklevel=3)


def make_firmware(cfg, kernel: str | None = None):
    """One joint's firmware for ``cfg`` (a FirmwareConfig): the compiled ``Firmware`` or the Python
    ``JointFirmware`` (see :func:`choice`; "auto" warns once per process when falling back)."""
    from sdfc.firmware.joint_firmware import JointFirmware

    want = choice(kernel)
    if want == "python":
        return JointFirmware(cfg)
    try:
        module = load()
    except KernelUnavailable as exc:
        if want == "compiled":
            raise ConfigError(f"kernel: 'compiled' requested but unavailable: {exc}") from exc
        _fallback(str(exc))
        return JointFirmware(cfg)
    if want == "auto" and getattr(cfg, "hall_error_limit", 0) > module.HALL_ERRORS_MAX:
        _fallback(f"{cfg.joint}.hall_error_limit = {cfg.hall_error_limit} > {module.HALL_ERRORS_MAX}")
        return JointFirmware(cfg)
    return module.Firmware(cfg)


def kernel_of(fw) -> str:
    """"compiled" or "python": which implementation a firmware object is."""
    return "python" if type(fw).__module__ == "sdfc.firmware.joint_firmware" else "compiled"


def main(argv=None) -> int:
    return cbuild.kernel_main(argv, "python -m sdfc.firmware.kernel", "firmware kernel", build=build, load=load, choice=choice,
                              find=find, unavailable=KernelUnavailable, env_choice=ENV_CHOICE,
                              label="firmware", describe=lambda: f"sources {[p.name for p in sources()]}; cache key {cache_key()}; cache dirs {[str(d) for d in cache_dirs()]}", doc=__doc__)


if __name__ == "__main__":
    raise SystemExit(main())
