"""`sdfc sweep` (sdfc.sweep, issue 14): the arm seeds, the distributions on hand-made reports,
tiny sweeps (2 arms, short experiments) equal on 1 and 2 workers and on a local Ray instance,
resume after an interruption, the base tuning and --retune, and bad input refused (exit 2)."""
from __future__ import annotations

import json
import math
import os
import pathlib
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from sdfc import cli, experiments, sweep, tuning
from sdfc.plant import family
from sdfc.process_guard import pid_alive

GAINS = str(experiments.default_gains_path())   # committed gains: no tuning in the fast tests
SHORT = ("J7",)                                  # efficiency / single-axis / tuning on one joint


def _spec(**kw) -> sweep.SweepSpec:
    base = dict(arms=2, seed=3, experiments=("phase",), targets=1, gains=GAINS)
    base.update(kw)
    return sweep.SweepSpec(**base)


def _numbers(out: pathlib.Path) -> dict:
    """What must not depend on the executor, the workers or the folder: each run's figures,
    simulated time, seed and plant hash, and sweep.json's figures, targets and arms."""
    runs = {}
    for rep in sorted(out.glob("runs/*/*/report.json")):
        r = json.loads(rep.read_text())
        runs[f"{rep.parent.parent.name}/{rep.parent.name}"] = (r["joints"], r["sim_seconds"], r["seed"],
                                                               r["plant_file"]["sha256"])
    s = json.loads((out / "sweep.json").read_text())
    arms = [{k: a[k] for k in ("index", "seed", "plant_file", "sha256", "status")} for a in s["arms"]]
    return {"runs": runs, "figures": s["figures"], "targets": s["targets"], "arms": arms}


# --- seeds ----------------------------------------------------------------------------------------
def test_arm_seeds_follow_the_documented_rule_and_do_not_depend_on_n():
    seeds = [sweep.arm_seed(1, i) for i in range(64)]
    assert seeds[3] == int(np.random.SeedSequence(1, spawn_key=(sweep.SEED_KEY, 3)).generate_state(1, np.uint32)[0])
    assert len(set(seeds)) == 64 and all(0 <= s < 2 ** 32 for s in seeds)
    assert sweep.arm_seed(2, 0) != sweep.arm_seed(1, 0)
    assert [sweep.arm_seed(1, i) for i in range(8)] == seeds[:8]   # arm i of a smaller sweep is the same arm


# --- distributions on hand-made reports -------------------------------------------------------------
def _fake_sweep(tmp_path, values: list[float], e_ii: list[float]) -> pathlib.Path:
    out = tmp_path / "fake"
    for i, (v, e) in enumerate(zip(values, e_ii)):
        for exp, joints in (("phase", {"J1": {"max_dynamic_error_deg": v, "delay_ms": 2.0 * i, "mae_deg": 0.01}}),
                            ("efficiency", {"J2": {"E_percent": {"I": 1.0, "II": e, "III": 3.0},
                                                   "servo_current_a": 0.03 * (i + 1), "total_current_a": 1.0}})):
            d = out / "runs" / sweep.arm_name(i) / exp
            d.mkdir(parents=True)
            (d / "report.json").write_text(json.dumps({"experiment": exp, "joints": joints}))
            (d / "done").write_text("{}")
    # an incomplete run (no done marker) is not a record
    d = out / "runs" / sweep.arm_name(len(values)) / "phase"
    d.mkdir(parents=True)
    (d / "report.json").write_text(json.dumps({"experiment": "phase", "joints": {"J1": {"max_dynamic_error_deg": 99.0}}}))
    return out


def test_distributions_and_targets_on_hand_made_reports(tmp_path):
    vals = [0.4, 2.0, 0.9, 0.7, 0.6]
    out = _fake_sweep(tmp_path, vals, [4.0, 16.0, math.nan, 5.0, 6.0])
    recs = sweep.load_records(out, ("phase", "efficiency"), 6)
    assert recs[5] == {} and len(recs[0]) == 2
    seeds = {i: 100 + i for i in range(6)}
    figs = sweep.figures(recs, seeds)
    d = figs["phase.J1.max_dynamic_error_deg"]
    assert d["median"] == 0.7 and d["worst"] == 2.0 and d["worst_seed"] == 101 and d["worst_arm"] == 1
    assert d["p90"] == pytest.approx(0.9 + 0.6 * (2.0 - 0.9))   # sorted .4 .6 .7 .9 2.0: rank 3.6
    assert d["n"] == 5
    e = figs["efficiency.J2.E_percent.II"]   # NaN: left out of median and p90, counted as the worst
    assert e["median"] == pytest.approx(5.5) and math.isnan(e["worst"]) and e["worst_seed"] == 102 and e["n_nan"] == 1
    assert figs["efficiency.J2.servo_current_a"]["worst"] == pytest.approx(0.15)
    assert "efficiency.J2.total_current_a" not in figs and "phase.J1.delay_ms" in figs
    targets = sweep.evaluate_targets(figs, recs, seeds, sweep.TARGETS_NOMINAL)
    t = targets["phase.J1.max_dynamic_error_deg"]
    assert t["fraction_met"] == pytest.approx(0.8) and not t["met"] and t["failing"] == [{"arm": 1, "seed": 101, "value": 2.0}]
    t = targets["efficiency.J2.E_percent.II"]   # < 15: 16 and NaN fail
    assert t["fraction_met"] == pytest.approx(0.6) and [f["arm"] for f in t["failing"]] == [1, 2]
    assert targets["efficiency.J2.servo_current_a"]["met"] and targets["efficiency.J2.E_percent.I"]["fraction_met"] == 1.0
    assert "phase.J1.delay_ms" not in targets
    assert sweep.evaluate_targets(figs, recs, seeds, sweep.TARGETS_RETUNED)["phase.J1.max_dynamic_error_deg"][
        "fraction_met"] == pytest.approx(0.2)   # < 0.5: only arm 0 (0.4)
    assert sweep.meets(0.15, "<=", 0.15) and not sweep.meets(15.0, "<", 15.0) and not sweep.meets(math.nan, "<", 1.0)
    assert sweep.paper_value("efficiency.J2.E_percent.II") == pytest.approx(39.68)
    assert sweep.paper_value("single-axis.J2.mae_deg") == pytest.approx(0.23)


# --- tiny sweeps ---------------------------------------------------------------------------------
def test_a_tiny_sweep_writes_the_records_and_the_same_numbers_on_one_and_two_workers(tmp_path):
    spec = _spec(experiments=("phase", "efficiency", "single-axis"), joints=SHORT)
    one, two = tmp_path / "one", tmp_path / "two"
    s1 = sweep.run(spec, one, workers=1, progress=False)
    sweep.run(spec, two, workers=2, progress=False)
    assert _numbers(one) == _numbers(two)
    assert s1["workers"] == 1 and [a["status"] for a in s1["arms"]] == ["done", "done"]
    for i, arm in enumerate(s1["arms"]):
        plant = one / arm["plant_file"]
        assert arm["seed"] == sweep.arm_seed(3, i)
        assert plant.read_text() == family.member_text(arm["seed"])   # `sdfc arm draw --seed seed_i`
        for exp in spec.experiments:
            d = one / "runs" / sweep.arm_name(i) / exp
            assert {p.name for p in d.iterdir()} == {"report.json", "report.md", f"{exp}-sdfc.json", "done"}
            r = json.loads((d / "report.json").read_text())
            assert r["seed"] == arm["seed"] and r["plant_file"]["sha256"] == arm["sha256"] and r["compensator"] == "sdfc"
    keys = set(s1["figures"])
    assert {"phase.J1.max_dynamic_error_deg", "efficiency.J7.E_percent.I", "single-axis.J7.mae_deg"} <= keys
    assert s1["figures"]["phase.J1.max_dynamic_error_deg"]["worst"] == max(
        json.loads((one / "runs" / sweep.arm_name(i) / "phase" / "report.json").read_text())["joints"]["J1"][
            "max_dynamic_error_deg"] for i in range(2))
    md = (one / "sweep.md").read_text()
    assert "`phase.J1.max_dynamic_error_deg`" in md and "box_phase_max_dynamic_error_deg.png" in md
    assert (one / "box_efficiency_E_percent_I.png").stat().st_size > 1000
    assert not list(one.rglob("*.tmp-*"))


def test_the_cli_sweep_and_a_resume_after_an_interrupted_run(tmp_path, capsys):
    out = tmp_path / "sw"
    argv = ["sweep", "--arms", "2", "--seed", "3", "--experiments", "phase", "--gains", GAINS, "--workers", "1",
            "--out", str(out)]
    assert cli.main(argv) == 0
    assert "2/2 arms complete" in capsys.readouterr().out
    ref = _numbers(out)
    kept = out / "runs" / "arm-0000" / "phase" / "report.json"
    stamp = kept.stat().st_mtime_ns
    # arm 1 cut off mid-write: its marker missing, a temporary folder beside it; no sweep.json yet
    half = out / "runs" / "arm-0001" / "phase"
    (half / "done").unlink()
    (half / "report.json").write_text('{"cut": ')
    (out / "runs" / "arm-0001" / ".phase.tmp-99999").mkdir()
    (out / "sweep.json").unlink()
    assert cli.main(argv) == 0
    assert kept.stat().st_mtime_ns == stamp                      # a complete run is not repeated
    assert (half / "done").is_file() and not list(out.rglob("*.tmp-*"))   # the half-written one is redone
    assert _numbers(out) == ref


def test_a_sweep_interrupted_by_ctrl_c_resumes_to_the_same_numbers(tmp_path):
    argv = [sys.executable, "-m", "sdfc.cli", "sweep", "--arms", "3", "--seed", "5", "--experiments", "phase",
            "--gains", GAINS, "--workers", "1"]
    ref = tmp_path / "ref"
    assert sweep.run(_spec(arms=3, seed=5), ref, workers=1, progress=False)["arms"][2]["status"] == "done"
    out = tmp_path / "cut"
    # Ctrl-C as a terminal delivers it: a test run started in the background inherits SIGINT ignored
    proc = subprocess.Popen(argv + ["--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    first = out / "runs" / "arm-0000" / "phase" / "done"
    t0 = time.monotonic()
    while not first.exists() and proc.poll() is None and time.monotonic() - t0 < 120:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    if proc.returncode == 0:
        pytest.fail("the sweep ended before the interrupt (nothing was interrupted)")
    assert proc.returncode == 130 and "the same command resumes" in err
    assert not (out / "sweep.json").exists()
    done = sorted(p.parent.parent.name for p in out.glob("runs/*/phase/done"))
    assert done[:1] == ["arm-0000"] and len(done) < 3
    run = subprocess.run(argv + ["--out", str(out)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert _numbers(out) == _numbers(ref)


def _children(pid: int) -> list[int]:
    try:
        return [int(c) for c in pathlib.Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []




def test_a_killed_sweep_takes_its_workers_along_and_resumes_to_the_same_numbers(tmp_path):
    ref = tmp_path / "ref"
    sweep.run(_spec(arms=3, seed=6), ref, workers=2, progress=False)
    out = tmp_path / "killed"
    argv = [sys.executable, "-m", "sdfc.cli", "sweep", "--arms", "3", "--seed", "6", "--experiments", "phase",
            "--targets", "1", "--gains", GAINS, "--workers", "2", "--out", str(out)]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    t0 = time.monotonic()
    while not list(out.glob("runs/*/phase/done")) and proc.poll() is None and time.monotonic() - t0 < 120:
        time.sleep(0.05)
    workers = _children(proc.pid)
    proc.kill()
    proc.wait(timeout=30)
    assert workers, "no worker processes seen"
    t0 = time.monotonic()
    while any(pid_alive(w) for w in workers) and time.monotonic() - t0 < 20:
        time.sleep(0.1)
    assert not any(pid_alive(w) for w in workers), "a worker outlived the killed sweep"
    assert not (out / "sweep.json").exists()
    run = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert _numbers(out) == _numbers(ref)


def test_a_pool_worker_dies_with_the_process_that_started_it():
    """sweep._worker_init (the pool's initializer): a worker of a killed sweep gets SIGTERM."""
    child = ("from sdfc import sweep; import time; sweep._worker_init(); print('ready', flush=True); time.sleep(60)")
    parent = (f"import subprocess, sys, time; p = subprocess.Popen([sys.executable, '-c', {child!r}], "
              "stdout=subprocess.PIPE, text=True); p.stdout.readline(); print(p.pid, flush=True); time.sleep(60)")
    proc = subprocess.Popen([sys.executable, "-c", parent], stdout=subprocess.PIPE, text=True)
    pid = int(proc.stdout.readline())
    assert pid_alive(pid)
    proc.kill()
    proc.wait(timeout=10)
    t0 = time.monotonic()
    while pid_alive(pid) and time.monotonic() - t0 < 10:
        time.sleep(0.05)
    assert not pid_alive(pid), "the worker outlived its killed parent"


def test_a_second_sweep_into_a_running_ones_folder_is_refused(tmp_path, capsys):
    import fcntl

    out = tmp_path / "sw"
    sweep.prepare(out, _spec())
    with open(out / ".lock", "a") as held:
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        assert cli.main(["sweep", "--arms", "2", "--seed", "3", "--experiments", "phase", "--targets", "1",
                         "--gains", GAINS, "--out", str(out)]) == 2
    assert "another sweep is running in it" in capsys.readouterr().err
    assert not list((out / "runs").iterdir())


def test_a_local_ray_instance_gives_the_local_pool_numbers(tmp_path):
    ray = pytest.importorskip("ray", reason="ray is pinned in requirements.txt; make setup installs it")
    spec = _spec()
    sweep.run(spec, tmp_path / "pool", workers=2, progress=False)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="ERROR")
    try:
        s = sweep.run(spec, tmp_path / "ray", executor="ray", workers=2, progress=False)
    finally:
        ray.shutdown()
    assert s["executor"] == "ray"
    assert _numbers(tmp_path / "ray") == _numbers(tmp_path / "pool")


def test_gains_are_tuned_once_on_the_base_or_on_every_arm_with_retune(tmp_path):
    """The default (no --gains): `sdfc tune`'s code path on the base arm, one joint to keep it short."""
    out = tmp_path / "base"
    s = sweep.run(_spec(arms=1, gains=None, joints=SHORT), out, workers=1, progress=False)
    g = out / "gains" / "base.yaml"
    assert (out / "gains" / "done").is_file() and (out / "gains" / "base.fits.json").is_file()
    prov = yaml.safe_load(g.read_text())["provenance"]
    assert f"plant file {family.DEFAULT_BASE} (sha256" in prov and "--seed 0" in prov
    assert json.loads((out / "runs" / "arm-0000" / "phase" / "report.json").read_text())["gains"].endswith("base.yaml")
    assert s["tune_wall_seconds"] > 0
    out = tmp_path / "retune"
    s = sweep.run(_spec(arms=1, gains=None, retune=True, joints=SHORT), out, workers=1, progress=False)
    tuned = out / "runs" / "arm-0000" / "gains" / "tuned.yaml"
    assert (tuned.parent / "done").is_file() and not (out / "gains").exists()
    prov = yaml.safe_load(tuned.read_text())["provenance"]
    assert f"--seed {s['arms'][0]['seed']}" in prov and f"plant file {out / 'arms' / 'arm-0000.yaml'}" in prov
    assert json.loads((out / "runs" / "arm-0000" / "phase" / "report.json").read_text())["gains"].endswith("tuned.yaml")
    assert s["targets_set"].startswith("retuned")
    assert s["targets"]["phase.J1.max_dynamic_error_deg"]["limit"] == 0.5


def test_posture_map_reaches_the_tuning_on_the_base_and_on_each_arm(tmp_path, monkeypatch):
    calls = []

    def fake_tune(out_path, **kw):   # records the call and writes the committed gains as its result
        calls.append(kw)
        pathlib.Path(out_path).write_text(pathlib.Path(GAINS).read_text())
    monkeypatch.setattr(tuning, "main_tune", fake_tune)
    spec = _spec(arms=1, gains=None, joints=SHORT, posture_map=True)
    assert spec.identity()["posture_map"] is True and "posture_map" not in _spec(arms=1).identity()
    sweep.tune_into(tmp_path / "g", "base.yaml", None, 0, SHORT, spec.posture_map)
    sweep.tune_into(tmp_path / "h", "base.yaml", None, 0, SHORT)
    assert [c["posture_map"] for c in calls] == [True, False]


def test_the_adaptations_reach_every_run_and_the_identity(tmp_path):
    spec = _spec(arms=1, gravity_adaptation=True)
    ident = spec.identity()
    assert ident["gravity_adaptation"] is True and "friction_adaptation" not in ident
    assert not {"friction_adaptation", "gravity_adaptation"} & set(_spec(arms=1).identity())
    sweep.run(spec, tmp_path / "ga", workers=1, progress=False)
    r = json.loads((tmp_path / "ga" / "runs" / "arm-0000" / "phase" / "report.json").read_text())["adaptation"]
    assert (r["gravity"], r["friction"]) == (True, False)
    assert r["gravity_rate_per_s"] == experiments.GRAVITY_ADAPT_RATE_PER_S and r["friction_rate_per_s"] == 0.0
    assert set(r["after_warm_up"]["gravity_scale"]) == {f"J{i}" for i in range(1, 8)}


# --- bad input -----------------------------------------------------------------------------------
def _bad_plant(tmp_path, body: str) -> str:
    p = tmp_path / "bad_base.yaml"
    p.write_text(body)
    return str(p)


@pytest.mark.parametrize("case,needle", [
    ("malformed base", "bad_base.yaml"),
    ("out-of-range base", "gear_coulomb_nm: must be >= 0"),
    ("missing base", "plant file not found"),
    ("unknown experiment", "unknown experiment 'multi-axis'"),
    ("no arms", "--arms: must be an integer >= 1, got 0"),
    ("no workers", "--workers: must be an integer >= 1, got 0"),
    ("unreachable ray", "--address: 127.0.0.1:9: cannot be reached"),
    ("a port that is not ray", "cannot start or reach Ray at 127.0.0.1:"),
    ("address without ray", "--address: only with --executor ray"),
    ("out is a file", "is a file, not a folder"),
    ("bad gains", "--gains"),
    ("gains and retune", "exclude each other"),
    ("gains and posture map", "--posture-map is a tuning option"),
    ("gains and deflection compensation", "--deflection-compensation is a tuning option"),
    ("hall calibration without retune", "--hall-calibration needs --retune"),
])
def test_bad_input_is_one_line_exit_2_and_nothing_written(tmp_path, capsys, request, case, needle):
    out = tmp_path / "out"
    argv = ["sweep", "--arms", "2", "--seed", "1", "--experiments", "phase", "--gains", GAINS, "--out", str(out)]

    def with_(flag, value):
        i = argv.index(flag)
        argv[i + 1] = value
    if case == "malformed base":
        argv += ["--base", _bad_plant(tmp_path, "sim_node: [unclosed\n")]
    elif case == "out-of-range base":
        argv += ["--base", _bad_plant(tmp_path, "sim_node:\n  ros__parameters:\n    plant:\n      joints:\n"
                                      "        J1:\n          gear_coulomb_nm: -1.0\n")]
    elif case == "missing base":
        argv += ["--base", str(tmp_path / "none.yaml")]
    elif case == "unknown experiment":
        with_("--experiments", "phase,multi-axis")
    elif case == "no arms":
        with_("--arms", "0")
    elif case == "no workers":
        argv += ["--workers", "0"]
    elif case == "unreachable ray":
        argv += ["--executor", "ray", "--address", "127.0.0.1:9"]
    elif case == "a port that is not ray":   # accepts connections, speaks no Ray
        import socket

        server = socket.socket()
        server.bind(("127.0.0.1", 0))
        server.listen(8)
        request.addfinalizer(server.close)
        argv += ["--executor", "ray", "--address", f"127.0.0.1:{server.getsockname()[1]}"]
    elif case == "address without ray":
        argv += ["--address", "127.0.0.1:6379"]
    elif case == "out is a file":
        out.write_text("x")
    elif case == "bad gains":
        with_("--gains", _bad_plant(tmp_path, "gains: {J1: {k_g: text}}\n"))
    elif case == "gains and retune":
        argv += ["--retune"]
    elif case == "gains and posture map":
        argv += ["--posture-map"]
    elif case == "gains and deflection compensation":
        argv += ["--deflection-compensation"]
    elif case == "hall calibration without retune":
        i = argv.index("--gains")
        del argv[i:i + 2]
        argv += ["--hall-calibration"]
    t0 = time.monotonic()
    if case == "a port that is not ray":   # a fresh interpreter, as from a shell: ray not imported yet
        run = subprocess.run([sys.executable, "-m", "sdfc.cli", *argv], capture_output=True, text=True, timeout=120)
        rc, err = run.returncode, run.stderr
    else:
        rc, err = cli.main(argv), capsys.readouterr().err
    assert rc == 2
    assert err.startswith("sdfc sweep: error: ") and needle in err, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert time.monotonic() - t0 < 60   # a short timeout (Ray alone takes ~2 min to give up on such a port)
    if case == "out is a file":
        assert out.read_text() == "x"
    else:
        assert not out.exists()


def test_another_sweep_into_the_same_folder_is_refused_and_leaves_it_as_it_was(tmp_path, capsys):
    out = tmp_path / "sw"
    sweep.prepare(out, _spec())   # the folder of a sweep with these arguments (nothing run yet)
    before = (out / "sweep_args.json").read_bytes()
    assert cli.main(["sweep", "--arms", "3", "--seed", "3", "--experiments", "phase", "--targets", "1",
                     "--gains", GAINS, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "holds another sweep (arms: 2 there, 3 now)" in err and len(err.strip().splitlines()) == 1
    assert (out / "sweep_args.json").read_bytes() == before and sorted(p.name for p in out.iterdir()) == [
        "arms", "runs", "sweep_args.json"]
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    assert cli.main(["sweep", "--arms", "1", "--seed", "3", "--experiments", "phase", "--gains", GAINS,
                     "--out", str(other)]) == 2
    assert "not a sweep folder" in capsys.readouterr().err and sorted(os.listdir(other)) == ["notes.txt"]
