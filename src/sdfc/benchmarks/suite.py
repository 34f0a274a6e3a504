"""The whole benchmark of issue 11 in one run: ``sdfc bench`` (``make bench``), writes bench.json.

    sdfc bench [--seconds 60] [--driver-layout bus|per-joint] [--lockstep-ticks 5000]
               [--experiment2-cycles 100] [--out DIR]

Stages, each measured in this run, in this order (the real-time run first, on the quietest
machine):

1. real time: the graph of ``sdfc bringup --realtime`` (sdfc.bringup, ``--driver-layout``, the
   committed tuned gains) in its own ROS_DOMAIN_ID with loopback discovery, for ``--seconds`` of
   wall time after its first tick. A probe node in this process (its own rclpy Context) listens
   to /diagnostics, /clock, /sdfc/sim/ground_truth and /sdfc/trajectory/status, and moves the
   arm to keyframe P1 and back home (/sdfc/trajectory/joint_trajectory) so that holding and
   tracking are measured: the true errors (ground truth, evaluation only) at P1 and at the end.
   trajectory_node runs free-running and plans ahead (its default with the shared-memory wiring).
   The run is extended when ``--seconds`` is too short for the move. Figures from the last
   /diagnostics of the sim (tick, timing faults, tick lateness, scheduler) and of every driver
   (wake lateness, latched faults, scheduler).
2. lock-step real-time factor, bus and per-joint layouts: ``sdfc bringup --max-ticks N`` graphs;
   sim ticks / wall time from sim_node's exit line, after its first 100 ticks (as the in-process
   figure leaves out its first ticks: the graph's first dynamics round trips wait for discovery
   between the nodes; that time is printed and kept as ``first_ticks_wall_s``). Without the exit
   line, between the second /clock message (the first after tick 0) and the last.
3. in-process: a :class:`sdfc.experiments.Session` moving to P1 (simulated s / wall s), the
   firmware per joint tick (sdfc.benchmarks.firmware), the kinematics update and Pinocchio's RNEA
   and gravity (sdfc.benchmarks.model), and experiment 2 (multi-axis, ``--experiment2-cycles``
   cycles of P1-P4) as ``sdfc experiment multi-axis`` runs it: its wall time.

ROS-free on import (rclpy is imported inside the real-time and lock-step stages only). Figures
are printed and written, never asserted (the smoke test checks keys and signs only).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import pathlib
import sys
import threading
import time

from sdfc.description import JOINTS
from sdfc.errors import ConfigError
from sdfc.plant.params import file_info, load_plant
from sdfc.process_guard import pid_alive

KEYS = ("realtime_ticks", "realtime_late_ticks", "realtime_missed_ticks", "realtime_jitter_p50_us",
        "realtime_jitter_p99_us", "realtime_jitter_max_us", "realtime_sched", "realtime_faults",
        "ros_lockstep_rtf_bus", "ros_lockstep_rtf_per_joint", "inprocess_rtf", "startup_s",
        "firmware_us_per_joint_tick", "kinematics_us_per_update", "pinocchio_rnea_us", "pinocchio_gravity_us",
        "experiment2_full_wall_s")
# beside the issue's keys: the arm's final error, and the drivers' own scheduling latency (the
# wake-up after the later of the tick's start and the sim's publication of the frames;
# realtime_jitter_* measure the drivers from their tick's start, which contains the sim's wake-up
# and step only when it publishes late: with duty_window_us < 1000 it publishes ahead)
EXTRA_KEYS = ("realtime_final_error_deg", "realtime_driver_release_p50_us", "realtime_driver_release_p99_us",
              "realtime_driver_release_max_us")
COUNT_KEYS = ("realtime_ticks", "realtime_late_ticks", "realtime_missed_ticks", "realtime_faults")
# issue 11's targets (2 cores), printed beside the figures
TARGETS = {
    "realtime_ticks": "60 s: 60000",
    "realtime_late_ticks": "<= 0.1 % of ticks",
    "realtime_missed_ticks": "<= 0.1 % of ticks",
    "realtime_jitter_p50_us": "",
    "realtime_jitter_p99_us": "< 100 (FIFO) / < 1000",
    "realtime_jitter_max_us": "reported",
    "realtime_sched": "SCHED_FIFO where granted",
    "realtime_faults": "0",
    "realtime_final_error_deg": "arm holds and tracks",
    "realtime_driver_release_p99_us": "(the drivers' own share of the jitter)",
    "ros_lockstep_rtf_bus": ">= 2",
    "ros_lockstep_rtf_per_joint": ">= 1",
    "inprocess_rtf": "~9 (anchor)",
    "startup_s": "< 2",
    "firmware_us_per_joint_tick": "budget 1000",
    "kinematics_us_per_update": "budget 20000",
    "pinocchio_rnea_us": "",
    "pinocchio_gravity_us": "",
    "experiment2_full_wall_s": "",
}
MOVE_TIMEOUT_S = 30.0     # a move to P1 (or back) that has not succeeded by then is reported as such
STUCK_S = 5.0             # ... and one whose trajectory node's status tick does not move for this long
LOCKSTEP_STALL_S = 20.0   # a lock-step graph whose /clock does not advance for this long is stalled
SETTLE_S = 1.0            # after a move, before its error is read (as the experiments' SETTLE_S)
FIRST_TICK_TIMEOUT_S = 90.0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seconds", type=float, default=60.0,
                   help="real-time run length after its first tick [s] (default 60)")
    p.add_argument("--driver-layout", choices=("bus", "per-joint"), default="per-joint",
                   help="driver processes of the real-time run (default per-joint: seven driver nodes)")
    p.add_argument("--lockstep-ticks", type=int, default=5000,
                   help="ticks of each lock-step graph run, bus and per-joint (default 5000)")
    p.add_argument("--experiment2-cycles", type=int, default=100,
                   help="P1-P4 cycles of the in-process experiment 2 (default 100, the paper's)")
    p.add_argument("--out", default=None, help="output folder (default runs/bench-<time>): bench.json, graph logs")
    p.add_argument("--plant", metavar="FILE", default=None, help="plant file in sim.yaml's layout merged over it: "
                   "every stage runs on that arm (the graphs' sim plant_file); its path and sha256 go into bench.json")
    p.add_argument("--domain-id", type=int, default=None,
                   help="ROS_DOMAIN_ID of the benchmark's graphs (default: a free one, not the environment's)")
    p.add_argument("--compose", action="store_true",
                   help="the graphs composed (sdfc bringup --compose): the drivers in one process, the "
                        "controller nodes in another; bench.json says which")
    p.add_argument("--no-fork-server", dest="fork_server", action="store_false",
                   help="every process of the graphs a new interpreter (sdfc bringup --no-fork-server; default: "
                        "forked from the fork server); bench.json says which")


# --- helpers -------------------------------------------------------------------------------------------
def pick_domain(requested: int | None = None) -> int:
    """``requested``, else a domain (1..100) that is not this environment's and has no live
    wiring harness (another graph)."""
    if requested is not None:
        return int(requested)
    from sdfc import wiring

    own = os.environ.get("ROS_DOMAIN_ID", "").strip()
    start = (os.getpid() * 7 + 37) % 100
    for i in range(100):
        dom = 1 + (start + i) % 100
        if str(dom) == own:
            continue
        try:
            hdr = wiring.inspect(f"sdfc_wiring_{dom}")
        except Exception:  # noqa: BLE001 - an unreadable leftover: take another domain
            continue
        if hdr is None or not pid_alive(int(hdr.get("sim_pid", 0) or 0)):
            return dom
    raise RuntimeError("no free ROS domain found for the benchmark")


def _num(values: dict, key: str, default=None):
    try:
        return float(values[key])
    except (KeyError, TypeError, ValueError):
        return default


def _int(values: dict, key: str, default=0) -> int:
    v = _num(values, key)
    return default if v is None else int(v)


class _Echo:
    """The supervisor's echo: prefix and print to stderr, count warning/error lines per process."""

    def __init__(self):
        from sdfc.bringup import IMPORTANT

        self.important = IMPORTANT
        self.warnings: dict[str, int] = {}
        self.lines: list[str] = []

    def __call__(self, name: str, line: str) -> None:
        if name != "bringup" and self.important.search(line):
            self.warnings[name] = self.warnings.get(name, 0) + 1
            if len(self.lines) < 50:
                self.lines.append(f"[{name}] {line}")
        sys.stderr.write(f"  [{name}] {line}\n")
        sys.stderr.flush()


class Probe:
    """An rclpy node in a private Context on ``domain``, spun in a thread: the benchmark's ears
    (/diagnostics, /clock, ground truth, trajectory status) and its one mouth (joint trajectory)."""

    def __init__(self, domain: int):
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"   # this process's participant too
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rosgraph_msgs.msg import Clock
        from sdfc_msgs.msg import GroundTruth
        from std_msgs.msg import String
        from trajectory_msgs.msg import JointTrajectory

        from sdfc import bus

        self.context = Context()
        rclpy.init(context=self.context, domain_id=int(domain))
        self.node = rclpy.create_node("sdfc_bench_probe", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._lock = threading.Lock()
        self.reset()
        n = self.node
        n.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 50)
        n.create_subscription(Clock, "/clock", self._on_clock, 50)
        n.create_subscription(GroundTruth, bus.TOPIC_GROUND_TRUTH, self._on_truth, 50)
        n.create_subscription(String, "/sdfc/trajectory/status", self._on_status, 20)
        self._pub_traj = n.create_publisher(JointTrajectory, "/sdfc/trajectory/joint_trajectory", 10)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name="bench_probe", daemon=True)
        self._thread.start()

    def reset(self) -> None:
        with getattr(self, "_lock", threading.Lock()):
            self.clock: list[tuple[float, int]] = []      # (monotonic s, tick)
            self.truth: list[tuple[float, int, list]] = []  # (monotonic s, tick, q [rad] x 7)
            self.diag: dict[str, tuple[float, dict, int, str]] = {}  # name -> (t, values, level, message)
            self.diag_count: dict[str, int] = {}
            self.max_latches: dict[str, int] = {}           # status name -> max fault_latches seen
            self.faults_seen: dict[str, str] = {}           # joint -> a nonzero fault code seen
            self.status: dict | None = None
            self.status_log: list[dict] = []

    def _spin(self) -> None:
        while not self._stop.is_set() and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # noqa: BLE001 - shutting down
                if self._stop.is_set() or not self.context.ok():
                    return
                raise

    def _on_diag(self, msg) -> None:
        now = time.monotonic()
        with self._lock:
            for st in msg.status:
                values = {kv.key: kv.value for kv in st.values}
                level = st.level if isinstance(st.level, int) else int.from_bytes(st.level, "little")
                self.diag[st.name] = (now, values, level, st.message)
                self.diag_count[st.name] = self.diag_count.get(st.name, 0) + 1
                if st.name.startswith("sdfc_driver:"):
                    self.max_latches[st.name] = max(self.max_latches.get(st.name, 0), _int(values, "fault_latches"))
                    if values.get("fault", "0") not in ("0", "", "None"):
                        self.faults_seen[st.hardware_id or st.name] = values["fault"]

    def _on_clock(self, msg) -> None:
        tick = (msg.clock.sec * 1_000_000_000 + msg.clock.nanosec) // 1_000_000
        self.clock.append((time.monotonic(), int(tick)))

    def _on_truth(self, msg) -> None:
        try:
            tick, q = int(msg.tick), list(msg.q)
        except Exception:  # noqa: BLE001 - a malformed message is not a benchmark failure
            return
        self.truth.append((time.monotonic(), int(tick), list(q)))

    def _on_status(self, msg) -> None:
        try:
            s = json.loads(msg.data)
        except ValueError:
            return
        self.status = s
        if len(self.status_log) < 200:
            self.status_log.append(s)

    def send_target(self, q: list[float]) -> None:
        """One untimed point for all seven joints (moved at the node's speed_fraction), starting
        at the next tick."""
        from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

        msg = JointTrajectory(joint_names=list(JOINTS), points=[JointTrajectoryPoint(positions=[float(x) for x in q])])
        self._pub_traj.publish(msg)

    def matched(self) -> bool:
        """True once the probe hears the graph and the graph hears it: the trajectory node's status
        and the sim's ground truth have arrived and the trajectory topic has a subscriber. (A
        target published before that is lost, and a status read before it is not the graph's.)"""
        return self.status is not None and bool(self.truth) and self._pub_traj.get_subscription_count() >= 1

    def snapshot_diag(self) -> dict:
        with self._lock:
            return dict(self.diag)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        try:
            self.executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()
        finally:
            self.context.try_shutdown()


def _run_dir(out: pathlib.Path, name: str) -> pathlib.Path:
    d = out / "graphs" / name
    d.mkdir(parents=True, exist_ok=True)
    return d


class _Graph:
    """One sdfc.bringup graph under a Supervisor, with death bookkeeping."""

    def __init__(self, opts, run_dir: pathlib.Path, domain: int, echo: _Echo, finish_on=frozenset()):
        from sdfc import bringup

        self.specs = bringup.graph_specs(opts)
        sim = next(sp for sp in self.specs if sp.name == "sim_node")
        self.harness = next((a.split(":=", 1)[1] for a in sim.argv if a.startswith("wiring_name:=")), None)
        self.sup = bringup.Supervisor(self.specs, run_dir, env=bringup.child_environment(domain), echo=echo,
                                      finish_on=frozenset(finish_on), fork_server=opts.fork_server)
        self.exits: list[dict] = []
        self.sim_finished = False
        self.t_start = None

    def start(self, stop_event: threading.Event) -> bool:
        self.t_start = time.monotonic()
        return self.sup.start_staged(stop_event)

    def poll(self) -> bool:
        """Record children that ended; False when the sim is gone (the run cannot go on)."""
        while True:
            ex = self.sup.poll()
            if ex is None:
                break
            if ex.name in self.sup.finish_on and ex.code == 0:
                self.sim_finished = True
            else:
                self.exits.append({"name": ex.name, "code": ex.code, "tail": ex.tail[-5:]})
                sys.stderr.write("bench: a process died: " + ex.describe() + "\n")
        return "sim_node" not in self.sup.exits

    def stop(self) -> dict:
        codes = self.sup.stop()
        return {n: c for n, c in codes.items() if c != 0}


def _sleep_until(t: float, graph: _Graph) -> bool:
    while time.monotonic() < t:
        if not graph.poll():
            return False
        time.sleep(min(0.05, max(0.0, t - time.monotonic())))
    return graph.poll()


DISCOVERY_TIMEOUT_S = 20.0   # [s] the probe's wait for the graph's status, truth and trajectory subscriber


def _first_tick_wall(probe: Probe) -> float | None:
    """Wall time [monotonic s] of the first tick, from the first /clock after tick 0 (real time:
    one tick per ms, so tick k was k - 1 ms after the first)."""
    for t, k in list(probe.clock):
        if k > 0:
            return t - (k - 1) * 1e-3
    return None


def _error_deg(q, target) -> float:
    return max(abs(math.degrees(a - b)) for a, b in zip(q, target))


def _latest_q(probe: Probe):
    return probe.truth[-1][2] if probe.truth else None


def _move(probe: Probe, graph: _Graph, target: list[float], name: str) -> dict:
    """Send ``target``, wait until the trajectory node says the new goal succeeded (or
    MOVE_TIMEOUT_S), settle, read the true error."""
    prev = (probe.status or {}).get("goal_id")
    tick0 = (probe.status or {}).get("tick")
    rej0 = (probe.status or {}).get("last_rejection")
    t0 = time.monotonic()
    probe.send_target(target)
    outcome, goal = "no status", None
    while time.monotonic() - t0 < MOVE_TIMEOUT_S:
        if not graph.poll():
            outcome = "sim died"
            break
        s = probe.status or {}
        if time.monotonic() - t0 > STUCK_S and s.get("tick") == tick0:
            outcome = (f"trajectory_node does not advance (its status tick stays {tick0} for {STUCK_S:g} s; "
                       f"state {s.get('state')!r}, goal {s.get('goal_id')}, pending {s.get('pending_goal_id')})")
            break
        gid = s.get("goal_id")
        if gid is not None and gid != prev:
            goal = gid
            res = s.get("last_result") or {}
            if res.get("goal_id") == gid:
                outcome = res.get("outcome", "?")
                break
            outcome = s.get("state", "?")
        rej = s.get("last_rejection")
        if rej and rej != rej0 and goal is None:
            outcome = f"rejected: {rej.get('reason')}"
            break
        time.sleep(0.02)
    else:
        outcome = f"not ended after {MOVE_TIMEOUT_S:.0f} s ({outcome})"
    t_done = time.monotonic()
    _sleep_until(t_done + SETTLE_S, graph)
    q = _latest_q(probe)
    return {"target": name, "goal_id": goal, "outcome": outcome, "move_wall_s": round(t_done - t0, 3),
            "error_deg": None if q is None else _error_deg(q, target)}


def _wait_fresh_diagnostics(probe: Probe, graph: _Graph, names: list[str], timeout_s: float = 3.5) -> list[str]:
    """Wait until every status in ``names`` has been published after now; returns the missing."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        d = probe.snapshot_diag()
        missing = [n for n in names if n not in d or d[n][0] <= t0]
        if not missing:
            return []
        if not graph.poll():
            break
        time.sleep(0.05)
    d = probe.snapshot_diag()
    return [n for n in names if n not in d or d[n][0] <= t0]


# --- stage 1: real time ----------------------------------------------------------------------------------
def realtime_run(seconds: float, layout: str, domain: int, out: pathlib.Path, echo: _Echo,
                 probe: Probe, plant_file=None, compose: bool = False, fork_server: bool = True) -> dict:
    from sdfc import bringup, description

    postures = description.load_postures()
    home, p1 = postures["home"], postures["P1"]
    opts = bringup.GraphOptions(realtime=True, driver_layout=layout, gains_path=bringup.default_gains(),
                                plant_file=plant_file, compose=compose, fork_server=fork_server)
    graph = _Graph(opts, _run_dir(out, f"realtime-{layout}"), domain, echo)
    probe.reset()
    load_before = os.getloadavg()
    stop_event = threading.Event()
    res: dict = {"layout": layout, "seconds_asked": seconds, "processes": len(graph.specs),
                 "loadavg_before": list(load_before)}
    sim_name = "sdfc_sim: sim_node"
    drv_names = [f"sdfc_driver: {j}" for j in JOINTS]
    try:
        if not graph.start(stop_event):
            res["error"] = "the graph did not start"
            return res
        t_first = None
        end = time.monotonic() + FIRST_TICK_TIMEOUT_S
        while t_first is None and time.monotonic() < end and graph.poll():
            t_first = _first_tick_wall(probe)
            time.sleep(0.01)
        if t_first is None:
            res["error"] = f"no tick within {FIRST_TICK_TIMEOUT_S:.0f} s"
            return res
        res["startup_s"] = t_first - graph.t_start
        res["forked"] = graph.sup.fork_server     # (False also when the fork server could not start)
        t_end = t_first + seconds
        moves = []
        end = time.monotonic() + DISCOVERY_TIMEOUT_S   # the graph may tick before DDS has matched us
        while not probe.matched() and time.monotonic() < end and graph.poll():
            time.sleep(0.02)
        res["probe_matched_after_first_tick_s"] = time.monotonic() - t_first
        if _sleep_until(max(t_first, time.monotonic()) + 1.0, graph):   # hold home 1 s, then P1 and back
            moves.append(_move(probe, graph, p1, "P1"))
            if moves[-1]["outcome"].startswith("trajectory_node does not advance"):
                moves.append({"target": "home", "goal_id": None, "outcome": "not sent (the first move did not run)",
                              "move_wall_s": 0.0, "error_deg": moves[-1]["error_deg"]})
            else:
                moves.append(_move(probe, graph, home, "home"))
        t_hold = time.monotonic()
        res["moves"] = moves
        if t_hold > t_end:
            res["extended_s"] = t_hold - t_end
            sys.stderr.write(f"bench: real-time run extended by {t_hold - t_end:.1f} s to finish the move\n")
        _sleep_until(t_end, graph)
        missing = _wait_fresh_diagnostics(probe, graph, [sim_name] + drv_names)
        t_stop = time.monotonic()
        res["harness"] = _harness_snapshot(graph.harness or f"sdfc_wiring_{domain}")   # also when /diagnostics starve
        res["seconds_run"] = t_stop - t_first
        res["loadavg_end"] = list(os.getloadavg())
        diag = probe.snapshot_diag()
        q = _latest_q(probe)
        res["final_error_deg"] = None if q is None else _error_deg(q, home)
        res["final_q_deg"] = None if q is None else [round(math.degrees(x), 4) for x in q]
        hold = [rec[2] for rec in probe.truth if rec[0] >= t_hold]
        res["hold_max_error_deg"] = max((_error_deg(qq, home) for qq in hold), default=None)
        res["max_abs_q_deg"] = max((max(abs(math.degrees(x)) for x in rec[2]) for rec in probe.truth), default=None)
        res["ground_truth_messages"] = len(probe.truth)
        res["ground_truth_age_s"] = max(0.0, t_stop - probe.truth[-1][0]) if probe.truth else None
        res["diagnostics_missing"] = missing
        res["diagnostics_received"] = dict(probe.diag_count)
        res.update(_realtime_figures(diag, sim_name, drv_names, probe, layout))
        if sim_name not in diag:   # the sim's executor never published: its harness counters and log
            h = res["harness"] or {}
            res["sim_figures_from"] = "wiring harness and sim_node.log (no /diagnostics from the sim)"
            res["ticks"] = h.get("tick", 0)
            res["late_ticks"] = h.get("late_ticks", 0)
            res["missed_ticks"] = h.get("missing_ticks", 0) + h.get("lost_ticks", 0)
            res["deadlines_missed"] = None                # only the sim's /diagnostics carry it
            sched = _sim_sched_from_log(graph)
            res["sched"] = res["sched"].replace("sim: ?", f"sim: {sched or '?'}")
    finally:
        res["exits"] = graph.exits
        res["bad_exit_codes"] = graph.stop()
        res["status_last"] = probe.status
    return res


def _harness_snapshot(name: str) -> dict | None:
    """Tick and timing-fault counters (summed over the joints, and per joint) straight from the
    wiring harness of the graph on ``domain`` (sdfc.wiring.inspect); None if it cannot be read."""
    from sdfc import wiring

    try:
        hdr = wiring.inspect(name)
    except Exception as exc:  # noqa: BLE001 - evidence only
        return {"error": f"{type(exc).__name__}: {exc}"}
    if hdr is None:
        return None
    keys = ("late_ticks", "missing_ticks", "lost_ticks", "driver_losses", "stale_duties", "bad_duties")
    joints = hdr.get("joints", [])
    out = {"tick": int(hdr.get("tick", 0)), "epoch": hdr.get("epoch")}
    out.update({k: int(sum(j.get(k, 0) for j in joints)) for k in keys})
    out["per_joint"] = {j["joint"]: {k: j.get(k) for k in keys + ("safe", "answers", "frames_skipped")} for j in joints}
    return out


def _sim_pace_from_log(graph: "_Graph") -> tuple | None:
    """(ticks, wall s, real-time factor, steady or None) from sim_node's exit line, None when it is not
    there; steady: the pace after the sim's PACE_STEADY_AFTER_TICKS first ticks (a dict)."""
    try:
        text = graph.sup.child("sim_node").log_path.read_text(errors="replace")
    except (KeyError, OSError):
        return None
    return parse_pace(text)


def parse_pace(text: str) -> tuple | None:
    """sim_node's exit pace line in ``text`` (see :func:`_sim_pace_from_log`), None without one."""
    import re

    m = re.search(r"(\d+) ticks in ([0-9.]+) s of wall time after the first: ([0-9.]+) x real time"
                  r"(?:; steady: (\d+) ticks in ([0-9.]+) s after tick (\d+) \(the first \d+ took ([0-9.]+) s\): "
                  r"([0-9.]+) x real time)?", text)
    if not m:
        return None
    if m.group(4) is None:
        return int(m.group(1)), float(m.group(2)), float(m.group(3)), None
    return (int(m.group(1)), float(m.group(2)), float(m.group(3)),
            {"ticks": int(m.group(4)), "wall_s": float(m.group(5)), "from_tick": int(m.group(6)),
             "first_ticks_wall_s": float(m.group(7)), "rtf": float(m.group(8))})


def _sim_sched_from_log(graph: "_Graph") -> str | None:
    import re

    try:
        text = graph.sup.child("sim_node").log_path.read_text(errors="replace")
    except (KeyError, OSError):
        return None
    m = re.search(r"real-time tick loop: (.*)", text)
    return m.group(1).strip() if m else None


def _realtime_figures(diag: dict, sim_name: str, drv_names: list[str], probe: Probe, layout: str) -> dict:
    out: dict = {}
    sim = diag.get(sim_name, (0, {}, 0, ""))[1]
    out["sim"] = {k: sim.get(k) for k in ("tick", "real_time_factor", "scheduler", "late_ticks", "missing_ticks",
                                          "lost_ticks", "tick_lateness_p50_us", "tick_lateness_p99_us",
                                          "tick_lateness_max_us", "tick_work_p50_us", "tick_work_p99_us",
                                          "tick_work_max_us", "deadlines_missed", "startup_s", "epoch")}
    out["sim_message"] = diag.get(sim_name, (0, {}, 0, "(none)"))[3]
    out["sim_joint_timing"] = {j: sim.get(f"{j}.timing") for j in JOINTS}
    drivers = {}
    for name in drv_names:
        if name in diag:
            _, v, level, message = diag[name]
            drivers[name.split(": ", 1)[1]] = {
                "level": level, "message": message, "fault": v.get("fault"), "fault_latches": v.get("fault_latches"),
                "ticks_done": v.get("ticks_done"), "scheduler": v.get("scheduler"), "safe": v.get("safe"),
                **{k: v.get(k) for k in ("wake_lateness_p50_us", "wake_lateness_p99_us", "wake_lateness_max_us",
                                         "release_latency_p50_us", "release_latency_p99_us", "release_latency_max_us",
                                         "tick_work_p50_us", "tick_work_p99_us", "tick_work_max_us",
                                         "late_ticks", "missing_ticks", "lost_ticks", "driver_losses")}}
    out["drivers"] = drivers
    out["ticks"] = _int(sim, "tick", 0)
    out["late_ticks"] = _int(sim, "late_ticks", 0)
    out["missed_ticks"] = _int(sim, "missing_ticks", 0) + _int(sim, "lost_ticks", 0)
    out["deadlines_missed"] = _int(sim, "deadlines_missed", 0)
    jitter = {"sim": {p: _num(sim, f"tick_lateness_{p}_us") for p in ("p50", "p99", "max")}}

    def worst(key):   # the worst driver per figure
        got = {}
        for p in ("p50", "p99", "max"):
            vals = [v for v in (_num(d, f"{key}_{p}_us") for d in drivers.values()) if v is not None]
            got[p] = max(vals) if vals else None
        return got
    dj = worst("wake_lateness")
    jitter["drivers"] = dj
    out["jitter"] = jitter
    # where a real-time tick's time goes [us]: the sim's wake-up (above), its work to the frames'
    # publication, each driver's wake-up after that publication, its work to the written answer
    out["tick_profile"] = {"sim_lateness": jitter["sim"],
                           "sim_work": {p: _num(sim, f"tick_work_{p}_us") for p in ("p50", "p99", "max")},
                           "driver_release": worst("release_latency"), "driver_work": worst("tick_work"),
                           "driver_from_deadline": dj}
    for p in ("p50", "p99", "max"):
        vals = [v for v in (jitter["sim"][p], dj[p]) if v is not None]
        out[f"jitter_{p}_us"] = max(vals) if vals else None
    sched_sim = sim.get("scheduler") or ""
    sched_drv = sorted({d.get("scheduler") for d in drivers.values() if d.get("scheduler")})
    out["sched"] = f"sim: {sched_sim or '?'}; drivers: {' | '.join(sched_drv) or '?'}"
    # fault_latches counts per driver node, repeated in each of its joints' statuses: one node
    # with all seven joints (bus), or one per joint (per-joint)
    latches = list(probe.max_latches.values())
    latched = (max(latches, default=0) if layout == "bus" else sum(latches))
    faulted_now = sum(1 for d in drivers.values() if d.get("fault") not in (None, "0"))
    out["faults"] = max(latched, faulted_now, len(probe.faults_seen))
    out["faults_seen"] = dict(probe.faults_seen)
    return out


# --- stage 2: lock-step ------------------------------------------------------------------------------------
def lockstep_run(ticks: int, layout: str, domain: int, out: pathlib.Path, echo: _Echo, probe: Probe,
                 attempts: int = 2, plant_file=None, compose: bool = False, fork_server: bool = True) -> dict:
    """One ``--max-ticks`` graph; a graph that stalls (no /clock progress for LOCKSTEP_STALL_S) is
    stopped and started once more (each attempt is kept in ``attempts``)."""
    tries = []
    for i in range(attempts):
        r = _lockstep_once(ticks, layout, domain, out, echo, probe, f"lockstep-{layout}" + (f"-retry{i}" if i else ""),
                           plant_file=plant_file, compose=compose, fork_server=fork_server)
        tries.append(r)
        if r.get("rtf") is not None and not r.get("error"):
            break
        sys.stderr.write(f"bench: lock-step {layout}: {r.get('error')}" +
                         ("; trying once more\n" if i + 1 < attempts else "\n"))
    res = dict(tries[-1])
    res["attempts"] = tries[:-1]
    return res


def _lockstep_once(ticks: int, layout: str, domain: int, out: pathlib.Path, echo: _Echo, probe: Probe,
                   name: str, plant_file=None, compose: bool = False, fork_server: bool = True) -> dict:
    from sdfc import bringup

    opts = bringup.GraphOptions(max_ticks=int(ticks), driver_layout=layout, gains_path=bringup.default_gains(),
                                plant_file=plant_file, compose=compose, fork_server=fork_server)
    graph = _Graph(opts, _run_dir(out, name), domain, echo, finish_on={"sim_node"})
    probe.reset()
    res: dict = {"layout": layout, "ticks_asked": ticks, "processes": len(graph.specs), "log_dir": name}
    timeout = 90.0 + ticks * 1e-3 / 0.02            # 0.02 x real time would be a broken graph
    try:
        if not graph.start(threading.Event()):
            res["error"] = "the graph did not start"
            return res
        end = time.monotonic() + timeout
        last_progress, last_tick = time.monotonic(), None
        while time.monotonic() < end and graph.poll() and not graph.sim_finished:
            k = probe.clock[-1][1] if probe.clock else None
            if k != last_tick:
                last_progress, last_tick = time.monotonic(), k
            elif time.monotonic() - last_progress > LOCKSTEP_STALL_S:
                res["error"] = f"stalled at tick {k} (no /clock progress for {LOCKSTEP_STALL_S:g} s)"
                break
            time.sleep(0.05)
        time.sleep(0.2)                                # the last /clock in flight
        clock = list(probe.clock)
        res["clock_messages"] = len(clock)
        if not graph.sim_finished and "error" not in res:
            res["error"] = f"the sim did not finish {ticks} ticks within {timeout:.0f} s"
        after0 = [(t, k) for t, k in clock if k > 0]
        pace = _sim_pace_from_log(graph) if graph.sim_finished else None
        if pace is not None:      # the sim's own count (a short run can end before /clock is matched)
            res["last_tick"], res["wall_s"], res["rtf_all_ticks"], steady = pace
            if steady is not None:   # the pace, as the in-process figure, after the first ticks
                res["rtf"] = steady["rtf"]
                res["steady"] = steady
                res["rtf_from"] = f"sim_node's exit line, after tick {steady['from_tick']}"
            else:
                res["rtf"] = res["rtf_all_ticks"]
                res["rtf_from"] = "sim_node's exit line"
            if after0:
                res["startup_s"] = after0[0][0] - graph.t_start
        elif len(after0) >= 2 and graph.sim_finished:
            (t_a, k_a), (t_b, k_b) = after0[0], after0[-1]
            res["first_tick_after_0"], res["last_tick"] = k_a, k_b
            res["wall_s"] = t_b - t_a
            res["rtf"] = (k_b - k_a) * 1e-3 / (t_b - t_a) if t_b > t_a else None
            res["startup_s"] = t_a - graph.t_start      # to the first /clock after tick 0
        else:
            res["rtf"] = None
    finally:
        res["exits"] = graph.exits
        res["bad_exit_codes"] = graph.stop()
    return res


# --- stage 3: in-process ---------------------------------------------------------------------------------
def inprocess_rtf(plant_file=None) -> dict:
    """A Session (in-process lock-step harness) moving home -> P1 at 60 deg/s and settling."""
    from sdfc import description, experiments
    from sdfc.plant.params import load_plant

    s = experiments.Session(plant_params=load_plant(plant_file))
    s.run_for(0.2)                                       # first ticks (caches, compiled kernel) not timed
    k0, t0 = s.tick, time.perf_counter()
    s.move(description.load_postures()["P1"], 1.0)
    s.run_for(0.5)
    wall = time.perf_counter() - t0
    sim = (s.tick - k0) * experiments.TICK_S
    return {"sim_s": sim, "wall_s": wall, "rtf": sim / wall}


def experiment2(cycles: int, plant_file=None) -> dict:
    """Experiment 2 in-process as ``sdfc experiment multi-axis --cycles N`` runs it (sdfc, seed 0)."""
    from sdfc import experiments

    t0 = time.perf_counter()
    report, _log = experiments.run("multi-axis", compensator="sdfc", seed=0, cycles=int(cycles),
                                   plant_file=plant_file)
    wall = time.perf_counter() - t0
    mae = {j: round(v.get("mae_deg", float("nan")), 4) for j, v in report["joints"].items() if v}
    return {"cycles": cycles, "wall_s": wall, "sim_s": report["sim_seconds"], "mae_deg": mae}


# --- the run -----------------------------------------------------------------------------------------------
def run(args) -> dict:
    from sdfc.benchmarks import firmware, model

    out = pathlib.Path(args.out) if args.out else pathlib.Path("runs") / f"bench-{time.strftime('%Y%m%d-%H%M%S')}"
    out.mkdir(parents=True, exist_ok=True)
    domain = pick_domain(args.domain_id)
    echo = _Echo()
    plant_file = getattr(args, "plant", None)
    compose = bool(getattr(args, "compose", False))
    fork_server = bool(getattr(args, "fork_server", True))
    detail: dict = {"driver_layout": args.driver_layout, "composed": compose, "fork_server": fork_server, "domain_id": domain, "out": str(out),
                    "plant_file": file_info(plant_file),
                    "started": time.strftime("%Y-%m-%d %H:%M:%S"), "loadavg_start": list(os.getloadavg())}
    figures: dict = {}

    def stage(name):
        sys.stderr.write(f"bench: {name} ...\n")
        sys.stderr.flush()
        return time.perf_counter()

    probe = Probe(domain)
    try:
        t = stage(f"real time, {args.seconds:g} s, {args.driver_layout} drivers{', composed' if compose else ''}"
                  f"{'' if fork_server else ', new interpreters (no fork server)'} (domain {domain})")
        rt = realtime_run(args.seconds, args.driver_layout, domain, out, echo, probe, plant_file=plant_file,
                          compose=compose, fork_server=fork_server)
        detail["realtime"] = rt
        detail["realtime_stage_wall_s"] = time.perf_counter() - t
        figures.update(
            realtime_ticks=rt.get("ticks"), realtime_late_ticks=rt.get("late_ticks"),
            realtime_missed_ticks=rt.get("missed_ticks"), realtime_jitter_p50_us=rt.get("jitter_p50_us"),
            realtime_jitter_p99_us=rt.get("jitter_p99_us"), realtime_jitter_max_us=rt.get("jitter_max_us"),
            realtime_sched=rt.get("sched"), realtime_faults=rt.get("faults"), startup_s=rt.get("startup_s"),
            realtime_final_error_deg=rt.get("final_error_deg"))
        detail["jitter"] = rt.get("jitter")
        detail["tick_profile"] = rt.get("tick_profile")
        release = (rt.get("tick_profile") or {}).get("driver_release") or {}
        figures.update({f"realtime_driver_release_{p}_us": release.get(p) for p in ("p50", "p99", "max")})
        for layout, key in (("bus", "ros_lockstep_rtf_bus"), ("per-joint", "ros_lockstep_rtf_per_joint")):
            stage(f"lock-step graph, {args.lockstep_ticks} ticks, {layout} drivers")
            ls = lockstep_run(args.lockstep_ticks, layout, domain, out, echo, probe, plant_file=plant_file,
                              compose=compose, fork_server=fork_server)
            detail[f"lockstep_{layout}"] = ls
            figures[key] = ls.get("rtf")
    finally:
        probe.close()
    stage("in-process: harness, firmware, kinematics, pinocchio")
    ip = inprocess_rtf(plant_file)
    detail["inprocess"] = ip
    figures["inprocess_rtf"] = ip["rtf"]
    # the firmware the drivers run: the compiled port where it loads (its Python reference beside it)
    from sdfc.firmware import kernel as fw_kernel

    try:
        fw_kernel.load()
        figures["firmware_us_per_joint_tick"] = firmware.mean_us_per_joint_tick(5000, kernel="compiled")
        detail["firmware_kernel"] = "compiled"
    except fw_kernel.KernelUnavailable:
        figures["firmware_us_per_joint_tick"] = firmware.mean_us_per_joint_tick(5000)
        detail["firmware_kernel"] = "python"
    detail["firmware_python_us_per_joint_tick"] = firmware.mean_us_per_joint_tick(5000)
    km = model.kinematics_update_us(2000)
    detail["kinematics"] = km
    figures["kinematics_us_per_update"] = km["mean_us"]
    pn = model.pinocchio_us(5000)
    detail["pinocchio"] = pn
    figures["pinocchio_rnea_us"], figures["pinocchio_gravity_us"] = pn["rnea_us"], pn["gravity_us"]
    stage(f"in-process experiment 2, {args.experiment2_cycles} cycles")
    e2 = experiment2(args.experiment2_cycles, plant_file)
    detail["experiment2"] = e2
    figures["experiment2_full_wall_s"] = e2["wall_s"]
    detail["log_warnings"] = echo.warnings
    detail["log_warning_lines"] = echo.lines
    result = {k: figures.get(k) for k in KEYS}
    for k in EXTRA_KEYS:
        result[k] = figures.get(k)
    result["loadavg"] = list(os.getloadavg())
    result["loadavg_realtime"] = rt.get("loadavg_end")
    result["nproc"] = os.cpu_count()
    result["detail"] = detail
    (out / "bench.json").write_text(json.dumps(result, indent=2, default=str))
    return result


def _fmt(v) -> str:
    if v is None:
        return "MISSING"
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return f"{v:.3f}" if abs(v) < 100 else f"{v:.1f}"
    return str(v)


def table(result: dict) -> str:
    rows = [("figure", "value", "target (issue 11)")]
    for k in KEYS + EXTRA_KEYS:
        rows.append((k, _fmt(result.get(k)), TARGETS.get(k, "")))
    w0 = max(len(r[0]) for r in rows)
    w1 = min(60, max(len(r[1]) for r in rows))
    lines = [f"{a:{w0}}  {b:>{w1}}  {c}" for a, b, c in rows]
    lines.insert(1, "-" * len(lines[0]))
    d = result.get("detail", {})
    rt = d.get("realtime", {})
    j = d.get("jitter") or {}
    lines.append("")
    lines.append(f"jitter [us] sim tick lateness p50/p99/max: {j.get('sim')}; drivers' wake lateness (worst): "
                 f"{j.get('drivers')}")
    prof = d.get("tick_profile") or {}
    if prof:
        lines.append("where a real-time tick goes [us, p50/p99/max; drivers: the worst driver node]:")
        for key, what in (("sim_lateness", "sim tick thread's wake-up after its deadline"),
                          ("sim_work", "sim: duties, step, next frames published"),
                          ("driver_release", "driver's wake-up after its tick's start or the frames"),
                          ("driver_work", "driver: firmware tick to the answer written"),
                          ("driver_from_deadline", "driver's wake-up after its tick's start")):
            v = prof.get(key) or {}
            lines.append(f"  {what:48} {_fmt(v.get('p50'))} / {_fmt(v.get('p99'))} / {_fmt(v.get('max'))}")
    for m in rt.get("moves", []):
        lines.append(f"move to {m['target']}: {m['outcome']} in {m['move_wall_s']} s, true error after "
                     f"{SETTLE_S:g} s {_fmt(m['error_deg'])} deg")
    lines.append(f"hold after the move: max true error {_fmt(rt.get('hold_max_error_deg'))} deg; "
                 f"max |q| during the run {_fmt(rt.get('max_abs_q_deg'))} deg")
    if rt.get("sim_figures_from"):
        lines.append(f"sim figures from the {rt['sim_figures_from']}")
    if rt.get("ground_truth_messages") is not None:
        lines.append(f"ground truth messages received {rt['ground_truth_messages']} (100 Hz expected), the last "
                     f"{_fmt(rt.get('ground_truth_age_s'))} s before the end")
    if rt.get("final_q_deg") is not None:
        lines.append(f"final true q [deg]: {rt['final_q_deg']}")
    bad = {j: d.get("message") for j, d in rt.get("drivers", {}).items() if d.get("message") not in (None, "ok")}
    if bad or rt.get("faults_seen"):
        lines.append(f"drivers not ok at the end: {bad}; fault codes seen during the run: {rt.get('faults_seen')}")
    if rt.get("diagnostics_missing"):
        lines.append(f"diagnostics missing at the end: {rt['diagnostics_missing']}")
    if rt.get("seconds_run"):
        lines.append(f"real time: {rt.get('ticks')} ticks in {rt['seconds_run']:.1f} s of wall time after the first "
                     f"(sim/wall {rt.get('ticks', 0) / (1000 * rt['seconds_run']):.3f}); sim deadlines missed "
                     f"{rt.get('deadlines_missed')}; late/missed ticks summed over the 7 joints")
    for name in ("lockstep_bus", "lockstep_per-joint"):
        st = d.get(name, {}).get("steady")
        if st:
            lines.append(f"{name}: {st['ticks']} ticks in {st['wall_s']:.3f} s after tick {st['from_tick']} "
                         f"({st['rtf']:.3f} x real time); the ticks before it took "
                         f"{st['first_ticks_wall_s']:.3f} s; all ticks {_fmt(d[name].get('rtf_all_ticks'))} x")
    for name in ("realtime", "lockstep_bus", "lockstep_per-joint"):
        r = d.get(name, {})
        for a in r.get("attempts", []):
            lines.append(f"{name}: attempt failed ({a.get('error')}), logs {a.get('log_dir')}; retried")
        if r.get("exits") or r.get("bad_exit_codes") or r.get("error"):
            lines.append(f"{name}: error {r.get('error')}, deaths {[e['name'] for e in r.get('exits', [])]}, "
                         f"bad exit codes {r.get('bad_exit_codes')}")
    if d.get("log_warnings"):
        lines.append(f"warning/error log lines per process: {d['log_warnings']}")
    lines.append(f"load average {result.get('loadavg_realtime')} (end of the real-time run), "
                 f"{result.get('loadavg')} (end); nproc {result.get('nproc')}")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="sdfc bench", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(p)
    return run_from_args(p.parse_args(argv))


def run_from_args(args) -> int:
    if args.seconds <= 0 or args.lockstep_ticks < 20 or args.experiment2_cycles < 1:
        print("sdfc bench: --seconds > 0, --lockstep-ticks >= 20 and --experiment2-cycles >= 1 are needed",
              file=sys.stderr)
        return 2
    try:
        load_plant(getattr(args, "plant", None))   # a bad plant file: one line, nothing run or written
    except ConfigError as exc:
        print(f"sdfc bench: error: {exc}", file=sys.stderr)
        return 2
    result = run(args)
    print(table(result))
    print(f"written to {result['detail']['out']}/bench.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
