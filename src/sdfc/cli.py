"""`sdfc`: the project's command-line front door (set-up installs it into the venv).

Each subcommand is a thin layer over the core library; `sdfc <cmd> --help` explains each.
"""
from __future__ import annotations

import argparse
import sys

from sdfc.errors import ConfigError, SdfcError

PLANT_HELP = ("plant file in sim.yaml's layout (any subset of plant.*, e.g. sdfc_sim/config/plants/twin_v0.yaml) "
              "merged over sim.yaml: the arm to run on (default: sim.yaml's); its path and sha256 go into the report")


def _cmd_tables(args) -> int:
    """Print Table 5 as the model computes it from the URDF (eq. 7, 8) beside the printed one."""
    from sdfc import description, model, urdf

    chain = urdf.load_chain(description.urdf_path())
    maxima = model.table5_maxima(chain, description.load_work_ranges())
    printed = description.load_table5()
    print("Table 5 from the URDF (eq. 7, 8 over Table 8's work ranges) vs the paper")
    print(f"{'joint':5} {'M_k max':>9} {'paper':>8} {'dev %':>7} {'G_k max':>9} {'paper':>8} {'dev %':>7}")
    for j in description.JOINTS:
        m, g = maxima[j]["M_k_max"], maxima[j]["G_k_max"]
        pm, pg = printed[j]["M_k_max"], printed[j]["G_k_max"]
        dm = f"{100 * (m - pm) / pm:+7.2f}" if pm else "      -"
        dg = f"{100 * (g - pg) / pg:+7.2f}" if pg else "      -"
        print(f"{j:5} {m:9.4f} {pm:8.4f} {dm} {g:9.4f} {pg:8.4f} {dg}")
    return 0


def _cmd_bench(args) -> int:
    """``sdfc bench``: the whole benchmark (sdfc.benchmarks.suite, bench.json); ``sdfc bench
    NAME [ARGS]``: one cost benchmark, its arguments passed on."""
    import importlib

    if args.what is None:
        from sdfc.benchmarks import suite

        if args.rest:
            raise SystemExit(f"sdfc bench: unexpected arguments {args.rest}")
        return suite.run_from_args(args)
    mod = importlib.import_module(f"sdfc.benchmarks.{args.what}")
    rest = args.rest[1:] if args.rest[:1] == ["--"] else args.rest
    return int(mod.main(rest) or 0)


class Progress:
    """A one-line progress bar on stderr (no dependency): ``Progress(total, label)(done)``."""

    def __init__(self, total_ticks: int, label: str):
        self.total = max(1, total_ticks)
        self.label = label
        self.enabled = sys.stderr.isatty()

    def __call__(self, done_ticks: int) -> None:
        if not self.enabled:
            return
        f = min(1.0, done_ticks / self.total)
        bar = "#" * int(30 * f)
        sys.stderr.write(f"\r{self.label:24} [{bar:30}] {100 * f:5.1f} %")
        sys.stderr.flush()

    def done(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")


def _out_dir(path, name: str):
    import pathlib
    import time

    if path:
        out = pathlib.Path(path)
    else:
        out = pathlib.Path("runs") / f"{name}-{time.strftime('%Y%m%d-%H%M%S')}"
    out.mkdir(parents=True, exist_ok=True)
    return out


def _kwargs_for(name: str, args) -> dict:
    kw = {}
    if name == "single-axis":
        kw["n_targets"] = args.targets
        if args.joints:
            kw["joints"] = tuple(args.joints)
    elif name == "multi-axis":
        kw["cycles"] = args.cycles
    elif name == "efficiency" and args.joints:
        kw["joints"] = tuple(args.joints)
    return kw


def _run_experiment(name: str, compensator: str, args, out) -> dict:
    import json

    from sdfc import bags, experiments

    print(f"-- {name} / {compensator} (seed {args.seed})", file=sys.stderr)
    if args.mode == "ros":
        from sdfc import rosrun

        report, log = rosrun.run_ros(name, compensator=compensator, seed=args.seed, gains_path=args.gains,
                                     driver_layout=args.driver_layout, log_dir=out / f"{name}-{compensator}-logs",
                                     plant_file=args.plant, realtime=args.realtime,
                                     fork_server=getattr(args, "fork_server", True), **_kwargs_for(name, args))
    else:
        ours = compensator == "sdfc"   # the adaptation is its extension (checked in _cmd_experiment)
        report, log = experiments.run(name, compensator=compensator, seed=args.seed, gains_path=args.gains,
                                      plant_file=args.plant,
                                      friction_adaptation=ours and getattr(args, "friction_adaptation", False),
                                      gravity_adaptation=ours and getattr(args, "gravity_adaptation", False),
                                      **_kwargs_for(name, args))
    stem = f"{name}-{compensator}"
    (out / f"{stem}.json").write_text(json.dumps(report, indent=2))
    if not args.no_bag:
        bag_path = out / f"{stem}.bag"
        bags.write_runlog(bag_path, log, storage=args.storage, compression=args.bag_compression)
        report["bag"] = str(bag_path)
    return report, log


def _write_report(out, reports, logs) -> str:
    import json

    from sdfc import plots, report as rep

    md = rep.markdown_for(reports)
    figures = []
    by = {(r["experiment"], r["compensator"]): (r, logs[i]) for i, r in enumerate(reports)}
    if ("phase", "sdfc") in by and ("phase", "none") in by:
        figures.append(plots.plot_phase(by[("phase", "sdfc")][1], by[("phase", "none")][1], out / "figure12_phase.png"))
    if ("efficiency", "sdfc") in by:
        log = by[("efficiency", "sdfc")][1]
        for j in ("J1", "J2"):
            try:
                figures.append(plots.plot_currents(log, out / f"figure18_currents_{j}.png", joint=j))
            except Exception as exc:  # noqa: BLE001 - a missing joint is not a failed report
                print(f"report: no current plot for {j}: {exc}", file=sys.stderr)
    for exp, fig in (("single-axis", "figure15_single_axis.png"), ("multi-axis", "figure17_multi_axis.png")):
        acc = [r for r in reports if r["experiment"] == exp]
        if acc:
            figures.append(plots.plot_accuracy(acc, out / fig))
    if figures:
        md += "\n## Figures\n\n" + "\n".join(f"![{p.name}]({p.name})" for p in figures) + "\n"
    (out / "report.md").write_text(md)
    (out / "report.json").write_text(json.dumps(reports if len(reports) > 1 else reports[0], indent=2))
    return md


def _check_plant(args):
    """The ``--plant`` file's arm (PlantParams), or None without one: a bad file is a ConfigError
    naming the file, the field and its range, raised before anything runs or is written."""
    from sdfc.plant.params import load_plant

    return load_plant(getattr(args, "plant", None))


def _cmd_experiment(args) -> int:
    from sdfc import compensators

    comps = args.compensator.split(",")
    for c in comps:   # every name before any run (a typo at the end of a list costs nothing)
        compensators.check(c)
    if getattr(args, "realtime", False) and args.mode != "ros":
        raise ConfigError("--realtime needs --mode ros (in-process runs are lock-step by construction)")
    for flag, on in (("--friction-adaptation", args.friction_adaptation), ("--gravity-adaptation", args.gravity_adaptation)):
        if not on:
            continue
        if "sdfc" not in comps:
            raise ConfigError(f"{flag} is an extension of compensator sdfc (not in --compensator)")
        if args.mode != "inprocess":
            raise ConfigError(f"{flag} runs in-process (on the ROS graph: sdfc bringup {flag}, or the drivers' "
                              "*_adapt_rate_per_s parameters)")
    _check_plant(args)
    out = _out_dir(args.out, args.name)
    reports, logs = [], []
    for c in comps:
        r, log = _run_experiment(args.name, c, args, out)
        reports.append(r)
        logs.append(log)
    print(_write_report(out, reports, logs))
    print(f"written to {out}/ (report.json, report.md, figures, bags)")
    return 0


def _cmd_tune(args) -> int:
    from sdfc import tuning

    profile = {comp: prof for prof, comp in tuning.PROFILES.items()}[args.compensator]
    _check_plant(args)
    if args.plant and not args.out:   # the committed gains are the nominal arm's: never overwritten by a twin's
        raise ConfigError("--plant needs --out FILE (the default gains file is tuned on sim.yaml's arm)")
    tuning.main_tune(out_path=args.out, seed=args.seed, joints=args.joints or None, profile=profile,
                     plant_file=args.plant, posture_map=args.posture_map,
                     deflection_compensation=args.deflection_compensation, hall_calibration=args.hall_calibration)
    return 0


def _cmd_demo(args) -> int:
    """The main job: tuned gains, phase with/without SDFC, short experiments 1-3, report."""
    from sdfc import experiments

    plant = _check_plant(args)
    if args.plant and args.retune:   # --retune writes the committed gains, which are the nominal arm's
        raise ConfigError("--retune with --plant: tune that arm with `sdfc tune --plant FILE --out G`, then "
                          "`sdfc demo --plant FILE --gains G`")
    out = _out_dir(args.out, "demo")
    if not experiments.default_gains_path().is_file() or args.retune:
        from sdfc import tuning

        tuning.main_tune(out_path=experiments.default_gains_path(), seed=args.seed)
    plan = [("phase", "sdfc"), ("phase", "none"), ("phase", "model"),
            ("efficiency", "sdfc"), ("single-axis", "sdfc"), ("multi-axis", "sdfc")]
    reports, logs = [], []
    for name, comp in plan:
        r, log = _run_experiment(name, comp, args, out)
        reports.append(r)
        logs.append(log)
    # evaluation only: the tuned k_g against the simulator's true gravity current (Table 6's
    # gains cannot be checked so on hardware); a "tune" report for the targets table
    import json

    from sdfc import description, tuning

    gains = description.load_sdfc_gains(args.gains or experiments.default_gains_path())
    check = tuning.gravity_truth_check(gains, seed=args.seed, plant=plant)
    from sdfc.plant.params import file_info

    tune_report = {"experiment": "tune", "compensator": "sdfc", "mode": "inprocess", "seed": args.seed,
                   "sim_seconds": 0.0, "wall_seconds": 0.0, "plant_file": file_info(args.plant), "joints": check}
    (out / "tune-check.json").write_text(json.dumps(tune_report, indent=2))
    reports.append(tune_report)
    logs.append(None)
    md = _write_report(out, reports, logs)
    print(md)
    print(f"demo written to {out}/ (report.md, report.json, PNG figures, one bag per run)")
    return 0


def _cmd_report(args) -> int:
    import json
    import pathlib

    from sdfc import bags, metrics

    src = pathlib.Path(args.source)
    if src.is_dir() and (src / "metadata.yaml").exists() or src.suffix == ".bag":
        log = bags.read_runlog(src)
        print(json.dumps({"meta": log.meta, "ticks": int(log.ticks("driver_state").size)}, indent=2, default=str))
        return 0
    reports = json.loads((src / "report.json" if src.is_dir() else src).read_text())
    from sdfc import report as rep

    print(rep.markdown_for(reports if isinstance(reports, list) else [reports]))
    return 0


def _cmd_arm_draw(args) -> int:
    """``sdfc arm draw``: write one member of the family of arms (sdfc.plant.family) as a plant file."""
    from sdfc.plant import family

    if args.seed < 0:
        raise ConfigError(f"--seed: must be a non-negative integer, got {args.seed}")
    out = family.write(args.out, args.seed, base=args.base)
    print(f"{out}: family v{family.FAMILY_VERSION} member seed {args.seed} "
          f"(base {args.base or family.DEFAULT_BASE}); run it with --plant {out}")
    return 0


def _cmd_sweep(args) -> int:
    """``sdfc sweep``: the experiments on N arms of the family (sdfc.sweep), in parallel."""
    from sdfc import sweep

    spec = sweep.SweepSpec(arms=args.arms, seed=args.seed, experiments=sweep.parse_experiments(args.experiments),
                           targets=args.targets, gains=args.gains, retune=args.retune, base=args.base,
                           posture_map=args.posture_map, deflection_compensation=args.deflection_compensation,
                           hall_calibration=args.hall_calibration, friction_adaptation=args.friction_adaptation,
                           gravity_adaptation=args.gravity_adaptation)
    try:
        summary = sweep.run(spec, args.out, executor=args.executor, workers=args.workers, address=args.address)
    except KeyboardInterrupt:
        print(f"sdfc sweep: interrupted; complete runs are kept in {args.out}: the same command resumes",
              file=sys.stderr)
        return 130
    done = sum(a["status"] == "done" for a in summary["arms"])
    met = sum(t["met"] for t in summary["targets"].values())
    print(f"sweep: {done}/{len(summary['arms'])} arms complete in {summary['wall_seconds']:.0f} s wall; "
          f"{met}/{len(summary['targets'])} figures meet their target on >= 90 % of arms; "
          f"written to {args.out}/ (sweep.json, sweep.md, box plots, runs/)")
    return 0 if done == len(summary["arms"]) else 1


def _cmd_twin_fit(args) -> int:
    """``sdfc twin fit``: the gear friction levels fitted to Table 9's total currents (sdfc.twin_fit)."""
    import re

    from sdfc import twin_fit

    _check_plant(args)
    if args.iterations < 1 or args.rounds < 1:
        raise ConfigError(f"--iterations and --rounds: must be >= 1, got {args.iterations} and {args.rounds}")
    if not re.fullmatch(r"[A-Za-z0-9_.-]+", args.name):
        raise ConfigError(f"--name: letters, digits, '_', '.', '-' only, got {args.name!r}")
    record = twin_fit.fit(args.plant, args.out, gains_path=args.gains, seed=args.seed, iterations=args.iterations,
                          rounds=args.rounds, name=args.name, progress=lambda m: print(m, file=sys.stderr, flush=True))
    print(twin_fit.markdown(record), end="")
    print(f"written to {args.out}/ ({args.name}.yaml, fit.json, iterations/)")
    return 0


def _cmd_twin_compare(args) -> int:
    """``sdfc twin compare``: the paper's system on an arm, figure by figure against the paper (sdfc.twin)."""
    import json
    import pathlib

    from sdfc import twin

    _check_plant(args)
    if args.cycles < 1 or args.targets < 1:
        raise ConfigError(f"--cycles and --targets: must be >= 1, got {args.cycles} and {args.targets}")
    out = pathlib.Path(args.out) if args.out else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    result = twin.compare(args.plant, seed=args.seed, cycles=args.cycles, targets=args.targets, gains_path=args.gains,
                          progress=lambda m: print(m, file=sys.stderr, flush=True))
    text = twin.markdown(result)
    print(text, end="")
    if out is not None:
        (out / "twin.json").write_text(json.dumps(result, indent=1) + "\n")
        (out / "twin.md").write_text(text)
        print(f"written to {out}/ (twin.json, twin.md)")
    return 0


def _cmd_bag(args) -> int:
    from sdfc import bags

    if args.action == "info":
        print(bags.format_bag_info(bags.bag_info(args.path)))
        return 0
    raise SystemExit(f"sdfc bag {args.action}: use `ros2 run sdfc_controller bag_{'recorder' if args.action == 'record' else 'player'}`")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="sdfc", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True, metavar="COMMAND")
    from sdfc import bringup

    bringup.add_subcommands(sub)

    s = sub.add_parser("tables", help="print Table 5 (M_k, G_k maxima) computed from the URDF")
    s.set_defaults(fn=_cmd_tables)

    from sdfc.benchmarks import suite

    s = sub.add_parser("bench", help="the whole benchmark (real time, lock-step, in-process; bench.json), "
                       "or one cost benchmark: plant, firmware, model, recorder",
                       description="Without NAME: the whole benchmark of issue 11 in one run, a table printed "
                       "and --out DIR/bench.json written (sdfc/benchmarks/suite.py). With NAME: that cost "
                       "benchmark, the arguments after it passed to it (`sdfc bench firmware --help`).")
    s.add_argument("what", nargs="?", default=None, choices=["plant", "firmware", "model", "recorder"],
                   metavar="NAME", help="one benchmark: plant, firmware, model or recorder (default: all, "
                   "the flags below)")
    s.add_argument("rest", nargs=argparse.REMAINDER, help="arguments passed to benchmark NAME")
    suite.add_arguments(s)
    s.set_defaults(fn=_cmd_bench)

    def common(sp):
        sp.add_argument("--seed", type=int, default=0, help="plant noise / target seed (default 0)")
        sp.add_argument("--gains", default=None, help="SDFC gains YAML in SI (default: the committed tuned gains)")
        sp.add_argument("--plant", metavar="FILE", default=None, help=PLANT_HELP)
        sp.add_argument("--out", default=None, help="output folder (default runs/<name>-<time>)")
        sp.add_argument("--storage", choices=["mcap", "sqlite3"], default="mcap", help="bag storage (default mcap)")
        sp.add_argument("--no-bag", action="store_true", help="do not write bags")
        sp.add_argument("--bag-compression", choices=["none", "zstd"], default="none",
                        help="bag compression (zstd: ~4x smaller, e.g. for committed samples)")
        sp.add_argument("--targets", type=int, default=20, help="single-axis: targets per joint (paper: 20)")
        sp.add_argument("--cycles", type=int, default=100, help="multi-axis: P1-P4 cycles (paper: 100)")
        sp.add_argument("--joints", nargs="*", default=None, help="restrict to these joints (J1 .. J7)")
        sp.add_argument("--mode", choices=["inprocess", "ros"], default="inprocess",
                        help="inprocess, or ros: the same run on the ROS graph (separate processes, lock-step, same numbers)")
        sp.add_argument("--driver-layout", choices=["bus", "per-joint"], default="bus", help="--mode ros: driver processes")
        sp.add_argument("--realtime", action="store_true",
                        help="--mode ros: the graph on the wall clock (the sim free-running at 1 kHz, each goal sent "
                             "ahead of its start tick); the figures then include real time's timing faults")
        sp.add_argument("--no-fork-server", dest="fork_server", action="store_false",
                        help="--mode ros: every process of the graph a new interpreter (sdfc bringup "
                             "--no-fork-server; default: forked from the fork server, the same figures)")

    s = sub.add_parser("experiment", help="run one of the paper's experiments on the simulated arm",
                       description="Experiments: phase (Figure 12), single-axis (experiment 1), "
                       "multi-axis (experiment 2), efficiency (experiment 3). Writes report.json, "
                       "report.md, PNG figures and a bag per run into --out.")
    s.add_argument("name", choices=["phase", "single-axis", "multi-axis", "efficiency"])
    s.add_argument("--compensator", default="sdfc",
                   help="sdfc (eq. 12 + the project's extensions) | none | model | sdfc-paper (the paper's "
                        "system: eq. 12 exactly, the paper profile's firmware, sdfc_gains_paper.yaml), or a "
                        "comma list to compare (e.g. sdfc,sdfc-paper,none)")
    common(s)
    s.add_argument("--friction-adaptation", action="store_true",
                   help="extension (compensator sdfc, in-process): the in-service friction adaptation, each "
                        "driver's friction scale learned from its servo current in a warm-up motion first "
                        "(one joint at a time, +-90 deg about home at 45 deg/s) and kept adapting during the experiment")
    s.add_argument("--gravity-adaptation", action="store_true",
                   help="extension (compensator sdfc, in-process): the same for each driver's gravity scale (a "
                        "payload, link masses as built); with --friction-adaptation both are learned jointly")
    s.set_defaults(fn=_cmd_experiment)

    s = sub.add_parser("tune", help="section 4.2 tuning: gravity, friction, inertia gains per joint")
    s.add_argument("--compensator", choices=["sdfc", "sdfc-paper"], default="sdfc",
                   help="sdfc: the project's gains with the extensions (k_s, a_f) on the project's firmware "
                        "(default); sdfc-paper: section 4.2 as the paper describes it, eq. (12) only, with the "
                        "paper profile's firmware")
    s.add_argument("--out", default=None, help="gains YAML to write (default: sdfc_description/config/"
                   "sdfc_gains_tuned.yaml, or sdfc_gains_paper.yaml with --compensator sdfc-paper)")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--joints", nargs="*", default=None)
    s.add_argument("--plant", metavar="FILE", default=None, help=PLANT_HELP + "; needs --out")
    s.add_argument("--posture-map", action="store_true",
                   help="extension (project profile only): after section 4.2, sweep each joint over its range and "
                        "tune the posture map, the current eq. (12) misses as a function of the joint's own angle "
                        "(a cable harness); a few seconds more per joint")
    s.add_argument("--deflection-compensation", action="store_true",
                   help="extension (project profile only): write each joint's datasheet gear stiffness "
                        "(sdfc_description/config/gears.yaml) into the gains, so the firmware moves the position "
                        "command by the gear's wind-up under the gravity current")
    s.add_argument("--hall-calibration", action="store_true",
                   help="commissioning (project profile only): after the tuning, move every joint 12 deg each "
                        "way and measure its Hall phase to the joint zero against the fixture's reference "
                        "(sdfc.hall_calibration); homing then puts each count at its sector's centre")
    s.set_defaults(fn=_cmd_tune)

    s = sub.add_parser("demo", help="the main job: phase, short experiments 1-3, report and bags")
    common(s)
    s.add_argument("--retune", action="store_true", help="re-run the tuning first")
    s.set_defaults(fn=_cmd_demo, targets=3, cycles=2)

    s = sub.add_parser("report", help="print report.md from a run folder / report.json, or read a bag")
    s.add_argument("source", help="run folder, report.json or bag folder")
    s.set_defaults(fn=_cmd_report)

    s = sub.add_parser("arm", help="the family of arms: `sdfc arm draw --seed S --out FILE` writes one member")
    arm = s.add_subparsers(dest="arm_cmd", required=True, metavar="ACTION")
    s = arm.add_parser("draw", help="write family member S as a plant file (--plant FILE runs it)",
                       description="One arm of the documented family around a base plant file "
                       "(src/sdfc/plant/family.py; sdfc_sim/README.md, \"A family of arms\"): the same seed "
                       "gives the same file. Never overwrites FILE.")
    s.add_argument("--seed", type=int, required=True, help="member seed, an integer >= 0")
    s.add_argument("--out", metavar="FILE", required=True, help="plant file to write (must not exist)")
    s.add_argument("--base", metavar="FILE", default=None,
                   help="base plant file the family is drawn around (default sdfc_sim/config/plants/twin_v2.yaml)")
    s.set_defaults(fn=_cmd_arm_draw)

    s = sub.add_parser("sweep", help="run experiments on N arms of the family in parallel (sweep.json, sweep.md)",
                       description="Tune once on the base arm (or take --gains; --retune tunes every arm), "
                       "then run the experiments on N arms of the family (sdfc.sweep; README \"Sweeps\"). "
                       "Each run's record goes to DIR/runs/<arm>/<experiment>/; DIR/sweep.json holds every "
                       "figure's distribution over the arms. Re-running the same command resumes.")
    s.add_argument("--arms", type=int, required=True, metavar="N", help="number of arms, >= 1")
    s.add_argument("--seed", type=int, required=True, metavar="S", help="sweep seed, >= 0 (arm i's seed derives from it)")
    s.add_argument("--experiments", required=True, metavar="LIST",
                   help="comma list of phase, efficiency, single-axis")
    s.add_argument("--targets", type=int, default=5, metavar="N",
                   help="single-axis: random targets per joint (default 5, the issue's target table)")
    s.add_argument("--gains", metavar="FILE", default=None,
                   help="gains YAML for every arm (default: tuned on the base arm first, DIR/gains/base.yaml)")
    s.add_argument("--retune", action="store_true", help="section 4.2's tuning on each arm before its experiments")
    s.add_argument("--posture-map", action="store_true",
                   help="tune the posture map extension too (`sdfc tune --posture-map`), on the base arm or, with "
                        "--retune, on each arm")
    s.add_argument("--deflection-compensation", action="store_true",
                   help="the tuning writes the datasheet gear stiffness too (`sdfc tune --deflection-compensation`), "
                        "on the base arm or, with --retune, on each arm")
    s.add_argument("--hall-calibration", action="store_true",
                   help="with --retune: each arm's Hall phase measured after its tuning (`sdfc tune "
                        "--hall-calibration`); one arm's phase says nothing of another's, so not without --retune")
    s.add_argument("--friction-adaptation", action="store_true",
                   help="every run with the in-service friction adaptation extension after its warm-up motion "
                        "(`sdfc experiment --friction-adaptation`)")
    s.add_argument("--gravity-adaptation", action="store_true",
                   help="every run with the in-service gravity adaptation extension (`sdfc experiment "
                        "--gravity-adaptation`)")
    s.add_argument("--executor", choices=["local", "ray"], default="local",
                   help="local: a process pool (default); ray: Ray tasks (a local instance, or --address)")
    s.add_argument("--address", metavar="ADDR", default=None, help="--executor ray: the cluster (host:port, ray://host:port, auto)")
    s.add_argument("--workers", type=int, default=None, metavar="N",
                   help="parallel arms (default: the cores; ray without --address: the local instance's CPUs)")
    s.add_argument("--base", metavar="FILE", default=None,
                   help="base plant file of the family (default sdfc_sim/config/plants/twin_v2.yaml)")
    s.add_argument("--out", metavar="DIR", required=True, help="sweep folder (created; the same DIR resumes)")
    s.set_defaults(fn=_cmd_sweep)

    s = sub.add_parser("twin", help="the twin against the paper: `sdfc twin compare [--plant FILE]`")
    tw = s.add_subparsers(dest="twin_cmd", required=True, metavar="ACTION")
    s = tw.add_parser("compare", help="the paper's system (sdfc-paper) on an arm, each of the paper's hardware "
                      "figures against the twin's with issue 13's tolerance",
                      description="Figure 12 (none, sdfc-paper), Table 9 (currents, E per period) and Table 8 "
                      "(Hall-sensed MAE of experiments 1 and 2) of the paper's system on the arm, in-process, "
                      "against the paper's figures (src/sdfc/twin.py).")
    s.add_argument("--plant", metavar="FILE", default=None, help=PLANT_HELP)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--cycles", type=int, default=1, help="experiment 2 cycles (the paper: 100; default 1)")
    s.add_argument("--targets", type=int, default=20, help="experiment 1 targets per joint (default 20, the paper's)")
    s.add_argument("--gains", metavar="FILE", default=None,
                   help="the paper's system's gains (default: sdfc_gains_paper.yaml, tuned on sim.yaml)")
    s.add_argument("--out", metavar="DIR", default=None, help="also write twin.json and twin.md into DIR")
    s.set_defaults(fn=_cmd_twin_compare)
    s = tw.add_parser("fit", help="fit each joint's gear friction level to the paper's Table 9 total currents "
                      "(the paper's system, experiment 3)",
                      description="Scales each joint's gear breakaway, Coulomb and viscous friction by one factor "
                      "s_j in [0.5, 2.5] until the paper's system draws Table 9's total current in experiment 3 "
                      "(src/sdfc/twin_fit.py: the procedure). Writes DIR/<name>.yaml (the fitted arm, a plant "
                      "file), DIR/fit.json and DIR/iterations/.")
    s.add_argument("--plant", metavar="FILE", required=True, help="the base arm: " + PLANT_HELP)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--iterations", type=int, default=5, help="experiment-3 runs per round at most (default 5)")
    s.add_argument("--rounds", type=int, default=1,
                   help="fit, then tune the paper's system on the fitted arm and fit again: R rounds (default 1)")
    s.add_argument("--gains", metavar="FILE", default=None,
                   help="the paper's system's gains (default: sdfc_gains_paper.yaml)")
    s.add_argument("--name", default="twin_fitted", help="the fitted arm's file name in DIR, without .yaml")
    s.add_argument("--out", metavar="DIR", required=True, help="a new (or empty) folder")
    s.set_defaults(fn=_cmd_twin_fit)

    s = sub.add_parser("bag", help="bag info (record/play: the bag_recorder / bag_player nodes)")
    s.add_argument("action", choices=["info", "record", "play"])
    s.add_argument("path")
    s.set_defaults(fn=_cmd_bag)
    return p


def main(argv=None) -> int:
    """Run one subcommand; an SdfcError (bad parameter, file or option: the message says which)
    is printed as one line and exits with 2, like argparse's own usage errors."""
    args = build_parser().parse_args(argv)
    try:
        return args.fn(args)
    except SdfcError as exc:
        print(f"sdfc {args.cmd}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
