"""``sdfc sweep`` (issue 14): the paper's experiments on N arms of the family, in parallel.

One sweep is: gains (tuned once on the base arm with ``sdfc tune``'s code path, or a given gains
file; with ``retune`` section 4.2's tuning on each arm instead), then for arm i = 0 .. N-1 its
member of the family (:mod:`sdfc.plant.family`) written as a plant file and the chosen
experiments run in-process on it (:func:`sdfc.experiments.run`, compensator ``sdfc``), each run's
record written as ``sdfc experiment`` writes it. Then ``sweep.json`` (the distributions of every
figure over the arms, the issue's targets evaluated), ``sweep.md`` and box plots.

Seeds. Arm i of sweep seed S has the member seed

    seed_i = SeedSequence(S, spawn_key=(SEED_KEY, i)).generate_state(1)[0]   (a uint32)

(:func:`arm_seed`): deterministic, independent of N (arm i of an 8-arm sweep is arm i of a
32-arm one) and of the executor. The same seed_i is the arm's experiment seed (plant noise, Hall
edges, experiment 1's targets) and, with ``retune``, its tuning seed; so one arm is re-run alone
with ``sdfc arm draw --seed seed_i --out F`` then ``sdfc experiment NAME --plant F --seed seed_i
--gains G``. The base tuning uses seed 0 (as the committed gains): every sweep seed shares it.

Layout of ``DIR``::

    sweep_args.json          what the sweep is (compared on a re-run: another sweep is refused)
    gains/base.yaml          tuned on the base (+ .fits.json, .figure10.png, tune.log, done)
    arms/arm-0000.yaml       arm i's plant file (the `sdfc arm draw` text)
    runs/arm-0000/<exp>/     report.json, report.md, <exp>-sdfc.json, done
    runs/arm-0000/gains/     with retune: that arm's tuned gains (as gains/)
    runs/arm-0000/log.txt    the arm's printed output (tuning progress, errors with traceback)
    sweep.json, sweep.md, box_<exp>_<figure>.png

Every record is written into a ``.tmp-*`` folder beside it, its ``done`` marker last, then
renamed into place: a folder without ``.tmp`` in its name is complete. A re-run skips complete
runs and removes a ``.tmp-*`` left by an interrupted one (redone). Units as in report.json:
degrees, milliseconds, percent, amperes; wall times in seconds. ROS-free; Ray is imported only
for ``executor="ray"``.
"""
from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import os
import pathlib
import shutil
import sys
import time
import traceback
from dataclasses import dataclass

import numpy as np

from sdfc.errors import ConfigError, SdfcError

EXPERIMENTS = ("phase", "efficiency", "single-axis")
"""Experiments a sweep runs (multi-axis is not offered: 100 cycles are ~270 s per arm and the
issue's targets do not use it)."""
SEED_KEY = 1414
"""First spawn-key word of the arm seeds (issue 14, the sweep): apart from the family's (14)."""
DEFAULT_TARGETS = 5
"""Experiment 1's random targets per joint in a sweep (the issue's target table: 5)."""
BASE_TUNE_SEED = 0
"""Noise seed of the tuning on the base arm (the committed gains' seed)."""
COMPENSATOR = "sdfc"
REQUIRED_FRACTION = 0.9
"""A target is met when at least this fraction of the arms meets it (issue 14: 90 % of arms)."""
FORMAT_VERSION = 1

FIGURE_KEYS = {
    "phase": ("max_dynamic_error_deg", "delay_ms", "mae_deg"),
    "efficiency": ("E_percent.I", "E_percent.II", "E_percent.III", "servo_current_a"),
    "single-axis": ("mae_deg", "sd_deg", "max_abs_deg", "mae_sensed_deg"),
}
"""The figures a sweep summarises, per experiment: ``<exp>.<joint>.<key>`` is the key path in
that run's report.json (``joints.<joint>.<key>``, a dotted key one level down). Units: deg, ms,
percent, A. For each, larger is worse."""

# the targets ("90 % of arms"): figure pattern -> (operator, limit); "*" = every joint
TARGETS_NOMINAL = {
    "phase.J1.max_dynamic_error_deg": ("<", 1.0),
    "single-axis.*.mae_deg": ("<=", 0.15),
    "efficiency.*.E_percent.I": ("<", 15.0),
    "efficiency.*.E_percent.II": ("<", 15.0),
    "efficiency.*.E_percent.III": ("<", 15.0),
    "efficiency.*.servo_current_a": ("<", 0.2),
}
"""Issue 14's targets for gains tuned on the nominal twin only [deg, deg, %, A]."""
TARGETS_RETUNED = {
    "phase.J1.max_dynamic_error_deg": ("<", 0.5),
    "single-axis.*.mae_deg": ("<=", 0.1),
    "efficiency.*.E_percent.I": ("<", 10.0),
    "efficiency.*.E_percent.II": ("<", 10.0),
    "efficiency.*.E_percent.III": ("<", 10.0),
    "efficiency.*.servo_current_a": ("<", 0.2),
}
"""With ``retune``: the twin issue's (13) nominal targets, servo current as the README's."""
PAPER_PHASE_DEG = 1.0
"""Section 5 on Figure 12: with the SDFC "the dynamic error [is] less than 1 deg" (J1, 60 deg/s)."""


def arm_seed(sweep_seed: int, index: int) -> int:
    """Member seed of arm ``index`` of sweep ``sweep_seed`` (module doc), an int in [0, 2^32)."""
    ss = np.random.SeedSequence(int(sweep_seed), spawn_key=(SEED_KEY, int(index)))
    return int(ss.generate_state(1, dtype=np.uint32)[0])


def arm_name(index: int) -> str:
    return f"arm-{index:04d}"


def _sha256(path) -> str:
    return hashlib.sha256(pathlib.Path(path).read_bytes()).hexdigest()


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep is (its identity, stored in ``sweep_args.json``). ``gains``/``base``: file
    paths (None: tune on the base / the family's default base twin_v2.yaml); ``joints``: restrict
    efficiency, single-axis and tuning to these joints (None: all; for short test sweeps)."""

    arms: int
    seed: int
    experiments: tuple[str, ...]
    targets: int = DEFAULT_TARGETS
    gains: str | None = None
    retune: bool = False
    base: str | None = None
    joints: tuple[str, ...] | None = None
    posture_map: bool = False      # where the sweep tunes (the base arm, or each arm with retune): --posture-map
    deflection_compensation: bool = False   # ... it writes the datasheet gear stiffness: --deflection-compensation
    hall_calibration: bool = False   # with retune, each arm's Hall phase measured: --hall-calibration
    friction_adaptation: bool = False   # every run with the in-service friction adaptation after a warm-up
    gravity_adaptation: bool = False    # ... with the in-service gravity adaptation

    def identity(self) -> dict:
        """The JSON of sweep_args.json: the arguments with absolute paths and the files' sha256."""
        from sdfc.plant import family

        base = pathlib.Path(self.base) if self.base else family.DEFAULT_BASE
        out = {"format": FORMAT_VERSION, "arms": self.arms, "seed": self.seed, "experiments": list(self.experiments),
               "targets": self.targets, "retune": self.retune, "joints": list(self.joints) if self.joints else None,
               "base": {"path": str(base.resolve()), "sha256": _sha256(base)},
               "gains": ({"path": str(pathlib.Path(self.gains).resolve()), "sha256": _sha256(self.gains)}
                         if self.gains else None),
               "family_version": family.FAMILY_VERSION, "compensator": COMPENSATOR}
        if self.posture_map:   # (absent when off: a folder swept before the option resumes as it was)
            out["posture_map"] = True
        if self.deflection_compensation:
            out["deflection_compensation"] = True
        if self.hall_calibration:
            out["hall_calibration"] = True
        if self.friction_adaptation:
            out["friction_adaptation"] = True
        if self.gravity_adaptation:
            out["gravity_adaptation"] = True
        return out


def parse_experiments(text: str) -> tuple[str, ...]:
    """``phase,efficiency`` -> ('phase', 'efficiency'); ConfigError for an unknown or repeated name."""
    names = tuple(n.strip() for n in str(text).split(",") if n.strip())
    if not names:
        raise ConfigError(f"--experiments: give one or more of {','.join(EXPERIMENTS)}")
    for n in names:
        if n not in EXPERIMENTS:
            raise ConfigError(f"--experiments: unknown experiment {n!r} (one of {', '.join(EXPERIMENTS)})")
    if len(set(names)) != len(names):
        raise ConfigError(f"--experiments: {text!r} names an experiment twice")
    return names


def validate(spec: SweepSpec) -> None:
    """Every argument checked before anything is written: ConfigError (one line) otherwise."""
    from sdfc import description
    from sdfc.errors import DescriptionError
    from sdfc.plant import family

    if isinstance(spec.arms, bool) or not isinstance(spec.arms, int) or spec.arms < 1:
        raise ConfigError(f"--arms: must be an integer >= 1, got {spec.arms!r}")
    if isinstance(spec.seed, bool) or not isinstance(spec.seed, int) or spec.seed < 0:
        raise ConfigError(f"--seed: must be an integer >= 0, got {spec.seed!r}")
    parse_experiments(",".join(spec.experiments))
    if not isinstance(spec.targets, int) or spec.targets < 1:
        raise ConfigError(f"--targets: must be an integer >= 1, got {spec.targets!r}")
    if spec.joints:
        bad = [j for j in spec.joints if j not in description.JOINTS]
        if bad:
            raise ConfigError(f"joints: unknown {bad} (J1 .. J7)")
    if spec.gains and spec.retune:
        raise ConfigError("--gains and --retune exclude each other (--retune tunes every arm from Table 6)")
    if spec.gains and spec.posture_map:
        raise ConfigError("--posture-map is a tuning option: --gains FILE is used as given (tune it with "
                          "`sdfc tune --posture-map`)")
    if spec.gains and spec.deflection_compensation:
        raise ConfigError("--deflection-compensation is a tuning option: --gains FILE is used as given (tune it "
                          "with `sdfc tune --deflection-compensation`)")
    if spec.hall_calibration and not spec.retune:
        raise ConfigError("--hall-calibration needs --retune: a Hall phase is measured on each arm (one arm's "
                          "says nothing of another's)")
    if spec.base is not None and not pathlib.Path(spec.base).is_file():
        raise ConfigError(f"--base: {spec.base}: plant file not found")
    family.draw(0, spec.base)   # the base file validated as the plant (file, field, range) and as a family base
    if spec.gains:
        if not pathlib.Path(spec.gains).is_file():
            raise ConfigError(f"--gains: {spec.gains}: file not found")
        try:
            description.load_sdfc_gains(spec.gains)
        except DescriptionError as exc:
            raise ConfigError(f"--gains: {exc}") from exc


def check_ray(address: str | None, timeout_s: float = 3.0) -> None:
    """Ray importable and, with ``address`` (``host:port`` or ``ray://host:port``; ``auto`` is left
    to ray.init), its port reachable within ``timeout_s`` [s]: ConfigError otherwise."""
    import importlib.util
    import socket

    if importlib.util.find_spec("ray") is None:
        raise ConfigError("--executor ray: ray is not installed (make setup installs the pinned ray)")
    if not address or address == "auto":
        return
    hostport = address.split("://", 1)[1] if "://" in address else address
    host, sep, port = hostport.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise ConfigError(f"--address: {address!r}: expected host:port or ray://host:port")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s):
            pass
    except OSError as exc:
        raise ConfigError(f"--address: {address}: cannot be reached within {timeout_s:g} s ({exc})") from exc


# --- the output folder ---------------------------------------------------------------------------
def _write_atomic(path: pathlib.Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(text)
    os.replace(tmp, path)


def _json(obj) -> str:
    return json.dumps(obj, indent=2, allow_nan=True) + "\n"


def prepare(out, spec: SweepSpec) -> pathlib.Path:
    """Create (or re-open) the sweep folder ``out``: ConfigError when it is a file, a folder of
    something else, or a sweep with other arguments (the first differing one named)."""
    out = pathlib.Path(out)
    ident = spec.identity()
    args_path = out / "sweep_args.json"
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out: {out} is a file, not a folder")
    if args_path.is_file():
        try:
            old = json.loads(args_path.read_text())
        except (OSError, ValueError) as exc:
            raise ConfigError(f"--out: {args_path}: unreadable ({exc})") from exc
        if old != ident:
            diff = next((k for k in sorted(set(old) | set(ident)) if old.get(k) != ident.get(k)), "?")
            raise ConfigError(f"--out: {out} holds another sweep ({diff}: {old.get(diff)!r} there, "
                              f"{ident.get(diff)!r} now); use another --out or the same arguments to resume")
    elif out.is_dir() and any(out.iterdir()):
        raise ConfigError(f"--out: {out} is not empty and holds no sweep_args.json: not a sweep folder")
    for sub in ("arms", "runs"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    if not args_path.is_file():
        _write_atomic(args_path, _json(ident))
    return out


def _clean_tmp(folder: pathlib.Path) -> None:
    """Remove what an interrupted writer left in ``folder`` (``.tmp-`` names)."""
    if folder.is_dir():
        for p in folder.iterdir():
            if ".tmp-" in p.name:
                shutil.rmtree(p) if p.is_dir() else p.unlink(missing_ok=True)


def _complete(folder: pathlib.Path) -> bool:
    return (folder / "done").is_file()


def _publish(tmp: pathlib.Path, final: pathlib.Path, done: dict) -> None:
    """Mark ``tmp`` complete (its ``done`` last) and rename it to ``final`` (replacing an
    incomplete one)."""
    (tmp / "done").write_text(_json(done))
    if final.exists():
        shutil.rmtree(final)
    os.rename(tmp, final)


def tune_into(folder: pathlib.Path, name: str, plant_file, seed: int, joints=None,
              posture_map: bool = False, deflection_compensation: bool = False,
              hall_calibration: bool = False) -> pathlib.Path:
    """``sdfc tune --plant FILE --out folder/name``'s code path (:func:`sdfc.tuning.main_tune`)
    into ``folder`` atomically (skipped when complete); returns the gains YAML. Printed progress
    goes to ``folder/tune.log``."""
    from sdfc import tuning

    if _complete(folder):
        return folder / name
    _clean_tmp(folder.parent)
    tmp = folder.with_name(f".{folder.name}.tmp-{os.getpid()}")
    tmp.mkdir(parents=True)
    t0 = time.perf_counter()
    with open(tmp / "tune.log", "w") as log, contextlib.redirect_stdout(log):
        tuning.main_tune(out_path=tmp / name, seed=seed, joints=joints, plant_file=plant_file, posture_map=posture_map,
                         deflection_compensation=deflection_compensation, hall_calibration=hall_calibration)
    _publish(tmp, folder, {"wall_seconds": time.perf_counter() - t0, "seed": seed,
                           "plant_file": str(plant_file) if plant_file else None})
    return folder / name


# --- one arm (runs in a worker process) ------------------------------------------------------------
def run_arm(task: dict) -> dict:
    """Arm ``task['index']`` of the sweep in ``task['out']``: its plant file, with retune its
    gains, then each experiment not yet complete. Returns its status (never raises: an error is
    the arm's status ``failed`` with the message, the traceback in its log.txt)."""
    out = pathlib.Path(task["out"])
    index, seed = task["index"], task["seed"]
    name = arm_name(index)
    arm_dir = out / "runs" / name
    arm_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    status = {"index": index, "seed": seed, "status": "done", "error": None, "ran": [], "wall_seconds": 0.0}
    with open(arm_dir / "log.txt", "a") as log, contextlib.redirect_stdout(log):
        try:
            plant = write_arm(out, index, seed, task["base"])
            gains = task["gains"]
            if task["retune"]:
                gains = str(tune_into(arm_dir / "gains", "tuned.yaml", plant, seed, task["joints"],
                                      task.get("posture_map", False), task.get("deflection_compensation", False),
                                      task.get("hall_calibration", False)))
            _clean_tmp(arm_dir)
            for exp in task["experiments"]:
                if _complete(arm_dir / exp):
                    continue
                _run_one(arm_dir, exp, seed, gains, plant, task)
                status["ran"].append(exp)
        except (SdfcError, Exception) as exc:  # noqa: BLE001 - one arm's failure is its status
            traceback.print_exc(file=log)
            status["status"] = "failed"
            status["error"] = f"{type(exc).__name__}: {exc}".splitlines()[0]
    status["wall_seconds"] = time.perf_counter() - t0
    return status


def member_path(out: pathlib.Path, index: int) -> pathlib.Path:
    return out / "arms" / f"{arm_name(index)}.yaml"


def write_arm(out: pathlib.Path, index: int, seed: int, base) -> pathlib.Path:
    """Arm ``index``'s plant file (:func:`sdfc.plant.family.member_text`), kept when it already
    holds exactly that text, else written atomically."""
    from sdfc.plant import family

    path = member_path(out, index)
    text = family.member_text(seed, base)
    if not (path.is_file() and path.read_text() == text):
        _write_atomic(path, text)
    return path


def _run_one(arm_dir: pathlib.Path, exp: str, seed: int, gains, plant, task: dict) -> None:
    from sdfc import experiments, report as rep

    kw = {}
    if exp == "single-axis":
        kw["n_targets"] = task["targets"]
    if exp in ("single-axis", "efficiency") and task["joints"]:
        kw["joints"] = tuple(task["joints"])
    tmp = arm_dir / f".{exp}.tmp-{os.getpid()}"
    tmp.mkdir()
    record, _log = experiments.run(exp, compensator=COMPENSATOR, seed=seed, gains_path=gains, plant_file=str(plant),
                                   friction_adaptation=task.get("friction_adaptation", False),
                                   gravity_adaptation=task.get("gravity_adaptation", False), **kw)
    text = json.dumps(record, indent=2)
    (tmp / f"{exp}-{COMPENSATOR}.json").write_text(text)
    (tmp / "report.json").write_text(text)
    (tmp / "report.md").write_text(rep.markdown_for([record]))
    _publish(tmp, arm_dir / exp, {"wall_seconds": record["wall_seconds"], "seed": seed})


# --- executors -----------------------------------------------------------------------------------
class Progress:
    """Progress on stderr: a bar redrawn in place on a terminal, one line per arm otherwise."""

    def __init__(self, total: int, stream=None):
        self.total, self.done, self.failed = total, 0, 0
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.t0 = time.perf_counter()
        self._draw(None)

    def _draw(self, status) -> None:
        el = time.perf_counter() - self.t0
        f = self.done / self.total if self.total else 1.0
        left = el / self.done * (self.total - self.done) if self.done else math.nan
        bar = "#" * int(30 * f)
        line = (f"sweep [{bar:30}] {self.done}/{self.total} arms, {self.failed} failed, {el:6.0f} s"
                + (f", ~{left:.0f} s left" if self.done and self.done < self.total else ""))
        if self.tty:
            self.stream.write("\r" + line + ("\n" if self.done == self.total else ""))
        elif status is not None:
            s = status
            self.stream.write(f"{line} (arm {s['index']} seed {s['seed']}: {s['status']}"
                              + (f": {s['error']}" if s["error"] else "") + ")\n")
        self.stream.flush()

    def __call__(self, status: dict) -> None:
        self.done += 1
        self.failed += status["status"] != "done"
        self._draw(status)


def _worker_init() -> None:
    """A pool worker ignores Ctrl-C (the sweep ends its workers itself) and, on Linux, gets
    SIGTERM when the sweep that started it dies (killed): no orphan goes on writing into DIR."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    with contextlib.suppress(Exception):
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM))   # PR_SET_PDEATHSIG


def run_local(tasks: list[dict], workers: int, on_done) -> list[dict]:
    """``tasks`` on a process pool of ``workers`` (spawn context: fresh interpreters, no forked
    MuJoCo or thread state). On KeyboardInterrupt the pool's processes are ended and it re-raises."""
    import concurrent.futures as cf
    import multiprocessing

    results = []
    pool = cf.ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                                  initializer=_worker_init)
    try:
        futures = [pool.submit(run_arm, t) for t in tasks]
        for fut in cf.as_completed(futures):
            r = fut.result()
            results.append(r)
            on_done(r)
    except BaseException:
        procs = list((pool._processes or {}).values())   # the workers this pool started
        pool.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            p.terminate()
        for p in procs:
            p.join(5)
        raise
    pool.shutdown()
    return results


@contextlib.contextmanager
def _stderr_to_file():
    """fd 2 into a temporary file while inside (Ray's C++ client logs its retries there)."""
    import tempfile

    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+") as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield tmp
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)


@contextlib.contextmanager
def ray_session(address: str | None, num_cpus: int, connect_timeout_s: int = 3):
    """Ray for the sweep: the instance this process already has (``ray.init`` before; left
    running), else the cluster at ``address`` (the connection given up after about
    ``connect_timeout_s`` [s] plus Ray's own ~10 s of set-up) or a local instance of ``num_cpus`` CPUs, shut down on leaving.
    ConfigError (one line, Ray's own retry log kept off the terminal) when it cannot start."""
    # bounds on connecting to a cluster, read when ray is first imported (a user's own value wins):
    # one attempt, its gRPC connection given up after connect_timeout_s (else ~2 min for a port
    # that accepts but is not Ray)
    limits = {"RAY_gcs_server_port_wait_time_s": "1", "RAY_py_gcs_connect_timeout_s": str(int(connect_timeout_s))}
    set_here = [k for k in limits if address and k not in os.environ]
    for k in set_here:
        os.environ[k] = limits[k]
    import ray

    if ray.is_initialized():
        for k in set_here:
            os.environ.pop(k, None)
        yield ray
        return
    try:
        with _stderr_to_file():
            if address:
                ray.init(address=address, include_dashboard=False, log_to_driver=False, logging_level="ERROR")
            else:
                ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False, logging_level="ERROR")
    except Exception as exc:  # noqa: BLE001 - ray's connection errors have no common class
        with contextlib.suppress(Exception):
            ray.shutdown()
        where = f"at {address}" if address else "locally"
        raise ConfigError(f"--executor ray: cannot start or reach Ray {where} ({str(exc).splitlines()[0]})") from exc
    finally:
        for k in set_here:
            os.environ.pop(k, None)
    try:
        yield ray
    finally:
        ray.shutdown()


def run_ray(ray, tasks: list[dict], on_done) -> list[dict]:
    """``tasks`` as Ray tasks (1 CPU each) on the session's Ray (:func:`ray_session`). A
    cluster's nodes need this project installed and ``DIR`` on a file system they all see."""
    pending, results = [], []
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(run_arm)
        pending = [remote.remote(t) for t in tasks]
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            r = ray.get(ready[0])
            results.append(r)
            on_done(r)
    except BaseException:
        for ref in pending:
            ray.cancel(ref, force=True)
        raise
    return results


def default_workers() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


# --- the sweep -----------------------------------------------------------------------------------
def run(spec: SweepSpec, out, executor: str = "local", workers: int | None = None, address: str | None = None,
        progress=True) -> dict:
    """Run (or resume) the sweep ``spec`` into ``out``; returns sweep.json's content. ConfigError
    for bad arguments before anything is written; KeyboardInterrupt leaves the folder resumable."""
    if executor not in ("local", "ray"):
        raise ConfigError(f"--executor: must be local or ray, got {executor!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ConfigError(f"--workers: must be an integer >= 1, got {workers!r}")
    if address and executor != "ray":
        raise ConfigError("--address: only with --executor ray")
    validate(spec)
    t0 = time.perf_counter()
    if executor == "ray":
        check_ray(address)
        with ray_session(address, workers or default_workers()) as ray:   # reached before anything is written
            out = prepare(out, spec).resolve()
            with _locked(out):
                return _run_locked(spec, out, t0, executor, workers, ray, progress)
    out = prepare(out, spec).resolve()
    with _locked(out):
        return _run_locked(spec, out, t0, executor, workers, None, progress)


@contextlib.contextmanager
def _locked(out: pathlib.Path):
    """Hold an exclusive lock on ``out/.lock`` (ConfigError when another sweep holds it)."""
    import fcntl

    with open(out / ".lock", "a") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            raise ConfigError(f"--out: {out}: another sweep is running in it") from exc
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _run_locked(spec: SweepSpec, out: pathlib.Path, t0: float, executor: str, workers, ray, progress) -> dict:
    from sdfc.plant import kernel

    with contextlib.suppress(Exception):
        kernel.build()   # once here, not raced by the workers (a failure: each plant's own fallback)
    base = str(pathlib.Path(spec.base).resolve()) if spec.base else None
    tune_s = 0.0
    gains = str(pathlib.Path(spec.gains).resolve()) if spec.gains else None
    if gains is None and not spec.retune:
        from sdfc.plant import family

        t1 = time.perf_counter()
        if not _complete(out / "gains") and progress:
            print(f"sweep: tuning on the base arm first ({base or family.DEFAULT_BASE}; a few minutes)",
                  file=sys.stderr)
        gains = str(tune_into(out / "gains", "base.yaml", base or str(family.DEFAULT_BASE), BASE_TUNE_SEED, spec.joints,
                              spec.posture_map, spec.deflection_compensation))
        tune_s = time.perf_counter() - t1
    tasks = [{"out": str(out), "index": i, "seed": arm_seed(spec.seed, i), "base": base, "gains": gains,
              "retune": spec.retune, "experiments": list(spec.experiments), "targets": spec.targets,
              "joints": list(spec.joints) if spec.joints else None, "posture_map": spec.posture_map,
              "deflection_compensation": spec.deflection_compensation, "hall_calibration": spec.hall_calibration,
              "friction_adaptation": spec.friction_adaptation, "gravity_adaptation": spec.gravity_adaptation}
             for i in range(spec.arms)]
    todo = [t for t in tasks if not all(_complete(out / "runs" / arm_name(t["index"]) / e) for e in spec.experiments)
            or not member_path(out, t["index"]).is_file()]
    n_workers = min(workers or default_workers(), max(1, len(todo)))
    if ray is not None:   # Ray runs as many arms at once as its CPUs
        n_workers = int(ray.cluster_resources().get("CPU", n_workers))
    statuses = {}
    if todo:
        bar = Progress(len(todo)) if progress else (lambda s: None)
        if executor == "ray":
            res = run_ray(ray, todo, bar)
        else:
            res = run_local(todo, n_workers, bar)
        statuses = {r["index"]: r for r in res}
    summary = summarise(out, spec, tasks, statuses, wall_s=time.perf_counter() - t0, tune_s=tune_s,
                        executor=executor, workers=n_workers)
    write_outputs(out, summary)
    return summary


def load_records(out: pathlib.Path, spec_experiments, n_arms: int) -> dict[int, dict]:
    """{arm index: {experiment: report dict}} of the complete runs in ``out``."""
    recs = {}
    for i in range(n_arms):
        d = out / "runs" / arm_name(i)
        recs[i] = {e: json.loads((d / e / "report.json").read_text()) for e in spec_experiments if _complete(d / e)}
    return recs


def summarise(out: pathlib.Path, spec: SweepSpec, tasks: list[dict], statuses: dict, wall_s: float,
              tune_s: float = 0.0, executor: str = "local", workers: int = 1) -> dict:
    """sweep.json's content from the records on disk (earlier runs of a resumed sweep included)."""
    recs = load_records(out, spec.experiments, spec.arms)
    arms = []
    run_wall = 0.0
    for t in tasks:
        i = t["index"]
        plant = member_path(out, i)
        complete = len(recs[i]) == len(spec.experiments)
        st = statuses.get(i)
        arms.append({"index": i, "seed": t["seed"], "plant_file": str(plant.relative_to(out)),
                     "sha256": _sha256(plant) if plant.is_file() else None,
                     "status": "done" if complete else ("failed" if st and st["status"] == "failed" else "incomplete"),
                     "error": st["error"] if st else None,
                     "experiments_done": sorted(recs[i])})
        run_wall += sum(float(r.get("wall_seconds", 0.0)) for r in recs[i].values())
    seeds = {t["index"]: t["seed"] for t in tasks}
    figs = figures(recs, seeds)
    targets = evaluate_targets(figs, recs, seeds, TARGETS_RETUNED if spec.retune else TARGETS_NOMINAL)
    return {"format": FORMAT_VERSION, "args": spec.identity(), "arm_seed_rule":
            f"SeedSequence({spec.seed}, spawn_key=({SEED_KEY}, i)).generate_state(1, uint32)[0]",
            "arms": arms, "figures": figs, "targets": targets,
            "targets_set": "retuned (issue 13's nominal targets)" if spec.retune else "nominal gains (issue 14)",
            "required_fraction": REQUIRED_FRACTION,
            "wall_seconds": wall_s, "tune_wall_seconds": tune_s, "run_wall_seconds_total": run_wall,
            "executor": executor, "workers": workers}


def _leaf(report: dict, joint: str, key: str):
    v = (report.get("joints") or {}).get(joint)
    for part in key.split("."):
        v = v.get(part) if isinstance(v, dict) else None
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None


def figure_values(recs: dict[int, dict]) -> dict[str, dict[int, float]]:
    """{figure key path: {arm index: value}} over the records (FIGURE_KEYS; every joint present)."""
    from sdfc.description import JOINTS

    vals: dict[str, dict[int, float]] = {}
    for i, by_exp in sorted(recs.items()):
        for exp, report in by_exp.items():
            joints = [j for j in JOINTS if j in (report.get("joints") or {})]
            for j in joints:
                for key in FIGURE_KEYS.get(exp, ()):
                    v = _leaf(report, j, key)
                    if v is not None:
                        vals.setdefault(f"{exp}.{j}.{key}", {})[i] = v
    return vals


def distribution(values: dict[int, float], seeds: dict[int, int]) -> dict:
    """{median, p90, worst, worst_seed, worst_arm, n, n_nan} of one figure over the arms: the
    median and the 90th percentile (linear interpolation, numpy's default) of the finite values,
    worst = the largest (a NaN, e.g. an E with no current, counts as worst), its arm's seed (the
    lowest index on a tie)."""
    idx = sorted(values)
    x = np.array([values[i] for i in idx], dtype=float)
    finite = np.isfinite(x)
    out = {"n": len(idx), "n_nan": int((~finite).sum())}
    if finite.any():
        out["median"] = float(np.median(x[finite]))
        out["p90"] = float(np.percentile(x[finite], 90))
    else:
        out["median"] = out["p90"] = math.nan
    if (~finite).any():
        w = idx[int(np.argmax(~finite))]
        out["worst"] = math.nan
    else:
        w = idx[int(np.argmax(x))]
        out["worst"] = float(values[w])
    out["worst_seed"] = seeds[w]
    out["worst_arm"] = w
    return out


def figures(recs: dict[int, dict], seeds: dict[int, int]) -> dict[str, dict]:
    """sweep.json's ``figures``: each figure key path to its :func:`distribution`."""
    return {k: distribution(v, seeds) for k, v in figure_values(recs).items()}


def _matches(key: str, pattern: str) -> bool:
    kp, pp = key.split("."), pattern.split(".")
    return len(kp) == len(pp) and all(p == "*" or p == k for k, p in zip(kp, pp))


def target_of(key: str, table: dict):
    """(operator, limit) of the figure ``key`` in a targets ``table``, or None."""
    return next((v for p, v in table.items() if _matches(key, p)), None)


def meets(value: float, op: str, limit: float) -> bool:
    if not math.isfinite(value):
        return False
    return value < limit if op == "<" else value <= limit


def evaluate_targets(figs: dict, recs: dict, seeds: dict, table: dict) -> dict:
    """Per figure with a target: the fraction of its arms meeting it, whether that reaches
    REQUIRED_FRACTION, and the failing arms (index, seed, value)."""
    vals = figure_values(recs)
    out = {}
    for key in figs:
        t = target_of(key, table)
        if t is None:
            continue
        op, limit = t
        v = vals[key]
        failing = [{"arm": i, "seed": seeds[i], "value": v[i]} for i in sorted(v) if not meets(v[i], op, limit)]
        frac = 1.0 - len(failing) / len(v) if v else math.nan
        out[key] = {"target": f"{op} {limit:g}", "op": op, "limit": limit, "fraction_met": frac,
                    "met": bool(v) and frac >= REQUIRED_FRACTION, "failing": failing}
    return out


# --- outputs: sweep.json, sweep.md, plots ---------------------------------------------------------
def paper_value(key: str):
    """The paper's figure for a key path, or None: Figure 12's < 1 deg, Table 8's experiment 1 MAE
    / SD, Table 9's E per period and servo current (sdfc_description/config/work_ranges.yaml)."""
    from sdfc import report as rep

    exp, joint, rest = key.split(".", 2)
    pf = rep.paper_figures()
    if exp == "phase" and joint == "J1" and rest == "max_dynamic_error_deg":
        return PAPER_PHASE_DEG
    if exp == "single-axis" and rest in ("mae_deg", "sd_deg"):
        return (pf["paper_results_deg"]["experiment1"].get(joint) or {}).get(rest.split("_")[0])
    if exp == "efficiency":
        row = pf["paper_efficiency"].get(joint) or {}
        if rest.startswith("E_percent."):
            return row.get("E_" + rest.split(".")[1])
        if rest == "servo_current_a":
            return row.get("servo_a")
    return None


def _groups(figs: dict) -> dict[tuple[str, str], list[str]]:
    """(experiment, figure key) -> the key paths of its joints, in order."""
    g: dict[tuple[str, str], list[str]] = {}
    for k in figs:
        exp, joint, rest = k.split(".", 2)
        g.setdefault((exp, rest), []).append(k)
    return g


def plot_boxes(summary: dict, out: pathlib.Path) -> list[pathlib.Path]:
    """One PNG per figure: a box per joint over the arms, the paper's value (x) and the target
    (dashed) drawn in. Written atomically."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    recs = load_records(out, summary["args"]["experiments"], len(summary["arms"]))
    vals = figure_values(recs)
    table = TARGETS_RETUNED if summary["args"]["retune"] else TARGETS_NOMINAL
    paths = []
    for (exp, rest), keys in _groups(summary["figures"]).items():
        fig = Figure(figsize=(max(4.0, 1.2 + 0.8 * len(keys)), 3.4), dpi=110, layout="constrained")
        FigureCanvasAgg(fig)
        ax = fig.subplots()
        data = [[v for v in vals[k].values() if math.isfinite(v)] for k in keys]
        labels = [k.split(".")[1] for k in keys]
        ax.boxplot(data, tick_labels=labels, whis=(0, 100), showfliers=False)
        for n, d in enumerate(data, start=1):   # every arm as a dot, spread sideways by its rank
            if d:
                xs = n + 0.25 * (np.argsort(np.argsort(d)) / max(1, len(d) - 1) - 0.5)
                ax.plot(xs, d, ".", color="0.4", ms=3)
        labelled = set()
        for n, k in enumerate(keys, start=1):
            pv = paper_value(k)
            if pv is not None:
                ax.plot([n], [pv], "x", color="tab:blue", ms=8, label=None if "paper" in labelled else "paper")
                labelled.add("paper")
            t = target_of(k, table)
            if t is not None:
                ax.hlines(t[1], n - 0.4, n + 0.4, colors="tab:red", linestyles="dashed",
                          label=None if "target" in labelled else f"target {t[0]} {t[1]:g}")
                labelled.add("target")
        ax.set_title(f"{exp} {rest} ({len(summary['arms'])} arms)", fontsize=9)
        ax.set_ylabel(rest)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
        path = out / f"box_{exp}_{rest.replace('.', '_')}.png"
        tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}.png")
        fig.savefig(tmp)
        os.replace(tmp, path)
        paths.append(path)
    return paths


def _f(v, d=3):
    from sdfc import report as rep

    return rep.fmt(v, d)


def markdown(summary: dict, plots: list[pathlib.Path]) -> str:
    """sweep.md: the arguments, every figure's distribution beside the paper and the target, the
    targets' verdicts with the failing arms, the arms table, the plots."""
    a = summary["args"]
    done = sum(x["status"] == "done" for x in summary["arms"])
    lines = [f"# Sweep: {a['arms']} arms of family v{a['family_version']}, seed {a['seed']}", "",
             f"Experiments {', '.join(a['experiments'])} (experiment 1: {a['targets']} targets per joint), "
             f"compensator `{a['compensator']}`, gains: "
             + ("re-tuned on each arm" if a["retune"] else (a["gains"]["path"] if a["gains"] else "tuned on the base"))
             + f"; base {a['base']['path']}. Arm seeds: `{summary['arm_seed_rule']}`.", "",
             f"{done} of {len(summary['arms'])} arms complete; wall {summary['wall_seconds']:.0f} s "
             f"(tuning {summary['tune_wall_seconds']:.0f} s), runs' own wall time summed "
             f"{summary['run_wall_seconds_total']:.0f} s, executor {summary['executor']} with {summary['workers']} "
             "worker(s).", "",
             f"## Figures (targets: {summary['targets_set']}, met by >= {100 * summary['required_fraction']:.0f} % of arms)",
             "", "| figure (report.json key path) | n | median | p90 | worst | worst seed | paper | target | arms meeting |",
             "| --- | ---: | ---: | ---: | ---: | ---: | ---: | --- | ---: |"]
    for k, d in summary["figures"].items():
        t = summary["targets"].get(k)
        pv = paper_value(k)
        lines.append(f"| `{k}` | {d['n']} | {_f(d['median'])} | {_f(d['p90'])} | {_f(d['worst'])} | {d['worst_seed']} | "
                     f"{_f(pv, 2) if pv is not None else '–'} | {t['target'] if t else '–'} | "
                     + (f"{100 * t['fraction_met']:.0f} %{'' if t['met'] else ' **no**'}" if t else "–") + " |")
    fails = {k: t for k, t in summary["targets"].items() if t["failing"]}
    if fails:
        lines += ["", "## Arms missing a target", ""]
        for k, t in fails.items():
            lines.append(f"- `{k}` {t['target']}: " + ", ".join(
                f"arm {f['arm']} (seed {f['seed']}) {_f(f['value'])}" for f in t["failing"]))
    lines += ["", "## Arms", "", "| arm | seed | plant file | sha256 | status |", "| ---: | ---: | --- | --- | --- |"]
    for x in summary["arms"]:
        lines.append(f"| {x['index']} | {x['seed']} | `{x['plant_file']}` | {(x['sha256'] or '–')[:12]} | {x['status']}"
                     + (f": {x['error']}" if x["error"] else "") + " |")
    if plots:
        lines += ["", "## Plots (box: quartiles, whiskers: min to max; x: the paper; dashed: the target)", ""]
        lines += [f"![{p.name}]({p.name})" for p in plots]
    return "\n".join(lines) + "\n"


def write_outputs(out: pathlib.Path, summary: dict) -> None:
    """sweep.json, the box plots and sweep.md, each written atomically."""
    plots = plot_boxes(summary, out) if summary["figures"] else []
    _write_atomic(out / "sweep.md", markdown(summary, plots))
    _write_atomic(out / "sweep.json", _json(summary))
