"""Build, cache and load the project's own C extension modules (the compiled hot paths).

Shared by :mod:`sdfc.plant.kernel` (the plant's step, linked to libmujoco) and
:mod:`sdfc.firmware.kernel` (the joint firmware): the compiler lookup, the bit-exactness compile
flags, the cache directories, the cache key hashing, the compile-and-install step (atomic, so
concurrent builders each install a complete file) and the extension loader. Each kernel module
keeps its own choice (environment variable), its own once-per-process failure memory and its own
warning; this module holds no state.
"""
from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import os
import shlex
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path
from typing import Callable, Iterable

# bit-exactness depends on these: no FMA contraction, no fast-math (no reassociation, no reciprocal
# tricks), no -march (no target-specific instruction choices); see sdfc/plant/kernel.py
CFLAGS = ("-O2", "-ffp-contract=off", "-fno-fast-math", "-fno-strict-aliasing", "-fPIC", "-shared", "-Wall")


class KernelUnavailable(RuntimeError):
    """A compiled kernel cannot be built or loaded here (the message says why)."""


def compiler() -> list[str]:
    """The C compiler command: ``$CC`` (split like a shell would), default gcc."""
    return shlex.split(os.environ.get("CC") or "gcc")


def ext_suffix() -> str:
    """The extension-module file suffix of this Python (e.g. .cpython-312-x86_64-linux-gnu.so)."""
    return sysconfig.get_config_var("EXT_SUFFIX") or ".so"


def digest(parts: Iterable[bytes | str]) -> str:
    """20 hex digits of the SHA-256 of the parts, each followed by a NUL byte (str parts UTF-8)."""
    h = hashlib.sha256()
    for part in parts:
        h.update(part.encode() if isinstance(part, str) else part)
        h.update(b"\0")
    return h.hexdigest()[:20]


def python_key_parts() -> list[str]:
    """What a shared object depends on besides its sources: the compiler, the flags, Python's ABI."""
    return ["\0".join(CFLAGS), " ".join(compiler()), sys.version, str(sysconfig.get_config_var("EXT_SUFFIX"))]


def cache_dirs(package_dir: Path, env_dir: str, xdg_name: str) -> list[Path]:
    """Where a shared object is looked for, the first writable one built into: ``$<env_dir>`` alone if
    set, else ``<package_dir>/_compiled`` then ``$XDG_CACHE_HOME/sdfc/<xdg_name>``."""
    if os.environ.get(env_dir):
        return [Path(os.environ[env_dir])]
    xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return [Path(package_dir) / "_compiled", Path(xdg) / "sdfc" / xdg_name]


def find(name: str, dirs: Iterable[Path]) -> Path | None:
    """The first ``dir / name`` that exists."""
    for d in dirs:
        if (d / name).is_file():
            return d / name
    return None


def python_include() -> Path:
    """The directory of Python.h; KernelUnavailable if the headers are not installed."""
    py_include = Path(sysconfig.get_paths()["include"])
    if not (py_include / "Python.h").is_file():
        raise KernelUnavailable(f"no Python headers: {py_include / 'Python.h'} missing")
    return py_include


def check_compiler() -> list[str]:
    """The compiler command, or KernelUnavailable if it is not found."""
    cc = compiler()
    if not cc or shutil.which(cc[0]) is None:
        raise KernelUnavailable(f"no C compiler: {cc[0] if cc else '$CC'!r} not found (install gcc)")
    return cc


def compile_into_cache(dirs: Iterable[Path], name: str, old_glob: str, command: Callable[[Path], list[str]],
                       verbose: bool = False) -> Path:
    """Run ``command(tmp_output)`` in the first writable cache dir, install the result as ``name``
    (atomically: os.replace), remove other builds matching ``old_glob`` there; return the path."""
    errors = []
    for d in dirs:
        try:
            d.mkdir(parents=True, exist_ok=True)
            tmp = d / f".{name}.{os.getpid()}.tmp"
            tmp.touch()
        except OSError as exc:
            errors.append(f"{d}: {exc}")
            continue
        cmd = command(tmp)
        if verbose:
            print(" ".join(shlex.quote(c) for c in cmd))
        try:
            run = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        except (OSError, subprocess.TimeoutExpired) as exc:
            tmp.unlink(missing_ok=True)
            raise KernelUnavailable(f"compiler failed to run: {exc}") from exc
        if run.returncode != 0:
            tmp.unlink(missing_ok=True)
            raise KernelUnavailable(f"compilation failed ({' '.join(cmd[:1])} exit {run.returncode}):\n"
                                    f"{run.stderr.strip()[-2000:]}")
        if verbose and run.stderr.strip():
            print(run.stderr.strip())
        os.replace(tmp, d / name)   # atomic: concurrent builders each install a complete file
        for old in d.glob(old_glob):   # builds of earlier sources / dependencies
            if old.name != name:
                old.unlink(missing_ok=True)
        return d / name
    raise KernelUnavailable("no writable cache directory: " + "; ".join(errors))


def load_extension(module_name: str, path: Path):
    """Import the extension module ``module_name`` from the shared object at ``path``."""
    loader = importlib.machinery.ExtensionFileLoader(module_name, str(path))
    spec = importlib.util.spec_from_file_location(module_name, str(path), loader=loader)
    module = importlib.util.module_from_spec(spec)
    loader.exec_module(module)
    return module


def kernel_main(argv, prog: str, what: str, *, build, load, choice, find, unavailable, env_choice: str,
                describe: Callable[[], str], label: str, doc: str | None = None) -> int:
    """The ``python -m <kernel module> build|info`` command of a compiled kernel (plant, firmware):
    ``build [--force] [--quiet]`` compiles into the cache and loads it (exit 1 with the reason when it
    cannot), ``info`` says which implementation runs and why. ``what``: "plant kernel" etc.;
    ``label``: the info result's prefix; ``describe()``: the info line's cache details;
    ``unavailable``: the kernel's exception type."""
    import argparse

    ap = argparse.ArgumentParser(prog=prog, description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    b = sub.add_parser("build", help=f"compile the {what} into the cache (if not there yet)")
    b.add_argument("--force", action="store_true", help="compile even if cached")
    b.add_argument("--quiet", action="store_true")
    sub.add_parser("info", help=f"which {what} runs, and why")
    args = ap.parse_args(argv)
    if args.cmd == "build":
        try:
            path = build(force=args.force, verbose=not args.quiet)
            load()
        except unavailable as exc:
            print(f"sdfc {what}: not built: {exc}", file=sys.stderr)
            return 1
        if not args.quiet:
            print(f"sdfc {what}: {path}")
        return 0
    want = choice()
    print(f"{env_choice}={os.environ.get(env_choice, '')!r} -> {want}; {describe()}")
    name = label
    if want == "python":
        print(f"{name}: python (requested)")
        return 0
    try:
        load()
        print(f"{name}: compiled ({find()})")
    except unavailable as exc:
        print(f"{name}: python ({'error: ' if want == 'compiled' else ''}compiled unavailable: {exc})")
        return 1 if want == "compiled" else 0
    return 0
