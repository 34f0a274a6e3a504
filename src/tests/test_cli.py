"""The `sdfc` front door: bad input gives one clear line and exit code 2, no traceback."""
import pathlib

import pytest

from sdfc import cli


@pytest.mark.parametrize("argv,needle", [
    (["experiment", "phase", "--seed", "-1"], "seed: must be a non-negative integer"),
    (["experiment", "phase", "--compensator", "mpc"], "compensator: must be one of sdfc, none, model, sdfc-paper"),
    (["experiment", "phase", "--compensator", "sdfc-paper,mpc"], "got 'mpc'"),
    (["experiment", "phase", "--compensator", "sdfc_paper"], "compensator: must be one of sdfc, none, model, sdfc-paper"),
    (["experiment", "phase", "--gains", "/no/such/gains.yaml"], "/no/such/gains.yaml"),
    (["experiment", "phase", "--mode", "ros", "--compensator", "mpc"], "compensator: must be one of"),
    (["experiment", "phase", "--compensator", "sdfc-paper", "--friction-adaptation"],
     "--friction-adaptation is an extension of compensator sdfc"),
    (["experiment", "phase", "--mode", "ros", "--friction-adaptation"], "--friction-adaptation runs in-process"),
    (["experiment", "phase", "--compensator", "none", "--gravity-adaptation"],
     "--gravity-adaptation is an extension of compensator sdfc"),
])
def test_bad_input_is_one_error_line_and_exit_2(argv, needle, tmp_path, capsys):
    rc = cli.main(argv + ["--no-bag", "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert rc == 2
    assert f"sdfc experiment: error: " in err and needle in err
    assert "Traceback" not in err
    if "compensator" in needle or "mpc" in needle or "friction" in needle:   # refused before any run: one line, nothing written
        assert len(err.strip().splitlines()) == 1 and not (tmp_path / "run").exists()


def test_unknown_subcommand_is_argparse_usage_error(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["no-such-command"])
    assert exc.value.code == 2


# --- --plant FILE ------------------------------------------------------------------------------------
def _plant(tmp_path, body: str, name: str) -> "pathlib.Path":
    path = tmp_path / name
    path.write_text(body and "sim_node:\n  ros__parameters:\n    plant:\n" + body)
    return path


def _phase(tmp_path, name, *extra):
    import json

    out = tmp_path / name
    assert cli.main(["experiment", "phase", "--no-bag", "--out", str(out), *extra]) == 0
    return json.loads((out / "report.json").read_text())


def test_plant_file_changes_the_phase_figure_and_an_empty_one_does_not(tmp_path, capsys):
    import hashlib

    plain = _phase(tmp_path, "plain")
    empty = _plant(tmp_path, "", "empty.yaml")
    same = _phase(tmp_path, "empty", "--plant", str(empty))
    heavier = _plant(tmp_path, "      joints:\n        J1:\n          gear_coulomb_nm: 10.0\n", "j1_friction.yaml")
    other = _phase(tmp_path, "heavier", "--plant", str(heavier))
    key = ("joints", "J1", "max_dynamic_error_deg")

    def fig(r):
        return r[key[0]][key[1]][key[2]]
    assert plain["plant_file"] is None
    assert fig(same) == fig(plain) and same["joints"] == plain["joints"]
    assert fig(other) != fig(plain)
    assert other["plant_file"] == {"path": str(heavier), "sha256": hashlib.sha256(heavier.read_bytes()).hexdigest()}


@pytest.mark.parametrize("argv", [
    ["experiment", "phase", "--no-bag"],
    ["experiment", "phase", "--no-bag", "--mode", "ros"],
    ["demo", "--no-bag"],
    ["tune", "--joints", "J1"],
    ["twin", "compare"],
    ["twin", "fit"],
])
def test_a_bad_plant_file_is_refused_in_one_line_before_anything_runs(tmp_path, capsys, argv):
    bad = _plant(tmp_path, "      joints:\n        J2:\n          gear_viscous_nms: -2.0\n", "bad.yaml")
    rc = cli.main(argv + ["--plant", str(bad), "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.strip() == (f"sdfc {argv[0]}: error: {bad}: plant.joints.J2.gear_viscous_nms: must be >= 0.0, got -2.0 "
                           f"(range [0.0, 500.0] N*m*s/rad at the joint)")
    assert not (tmp_path / "run").exists()


def test_bench_refuses_a_bad_plant_file_before_any_stage(tmp_path, capsys):
    bad = _plant(tmp_path, "      bus_voltage_v: fast\n", "bad.yaml")
    assert cli.main(["bench", "--plant", str(bad), "--out", str(tmp_path / "bench")]) == 2
    err = capsys.readouterr().err
    assert f"{bad}: plant.bus_voltage_v: must be a number, got 'fast'" in err and "bench: real time" not in err
    assert not (tmp_path / "bench").exists()


def test_tune_on_a_plant_file_needs_its_own_out_file(tmp_path, capsys):
    good = _plant(tmp_path, "      joints:\n        J1:\n          load_friction_coeff: 0.05\n", "good.yaml")
    assert cli.main(["tune", "--joints", "J1", "--plant", str(good)]) == 2
    assert "--plant needs --out FILE" in capsys.readouterr().err
    assert cli.main(["demo", "--retune", "--plant", str(good), "--out", str(tmp_path / "d")]) == 2
    assert "--retune with --plant" in capsys.readouterr().err and not (tmp_path / "d").exists()


def test_tune_out_in_a_missing_folder_is_created_and_bad_folders_fail_before_tuning(tmp_path, monkeypatch):
    """`sdfc tune --out` checks its folder first (it failed after minutes of tuning when the folder
    was missing): created when missing, a clear error for a file in the way or a folder as --out."""
    from sdfc import tuning
    from sdfc.errors import ConfigError

    def no_tuning(*a, **k):
        raise AssertionError("tuning ran before the output was checked")

    monkeypatch.setattr(tuning, "tune_all", no_tuning)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(ConfigError, match="is a file, not a folder"):
        tuning.main_tune(out_path=blocker / "gains.yaml", joints=("J7",))
    with pytest.raises(ConfigError, match="is a folder; give a file name"):
        tuning.main_tune(out_path=tmp_path, joints=("J7",))
    with pytest.raises(AssertionError, match="tuning ran"):     # the folder was fine: created, then tuning
        tuning.main_tune(out_path=tmp_path / "new" / "deeper" / "gains.yaml", joints=("J7",))
    assert (tmp_path / "new" / "deeper").is_dir()


def test_twin_compare_sets_the_papers_system_against_every_figure_of_the_paper(tmp_path, capsys):
    import json

    out = tmp_path / "twin"
    assert cli.main(["twin", "compare", "--targets", "1", "--out", str(out)]) == 0
    result = json.loads((out / "twin.json").read_text())
    rows = result["rows"]
    assert result["total"] == len(rows) == 2 + 7 * 5 + 2 * 7   # Figure 12 twice, Table 9 x 5, Table 8 x 2
    assert result["met"] == sum(r["ok"] for r in rows)
    lag = rows[0]
    assert lag["figure"].startswith("Figure 12 without SDFC") and lag["ok"]   # sim.yaml lags 12.4 deg, 204 ms
    totals = {r["joint"]: r for r in rows if r["figure"] == "Table 9 total current [A]"}
    assert totals["J4"]["paper"] == 1.88 and totals["J4"]["ok"] == (abs(totals["J4"]["twin"] - 1.88) <= 0.47)
    md = (out / "twin.md").read_text()
    assert f"{result['met']} of {result['total']} figures within tolerance" in md and md in capsys.readouterr().out


def test_twin_compare_refuses_a_run_length_below_one(tmp_path, capsys):
    assert cli.main(["twin", "compare", "--cycles", "0", "--out", str(tmp_path / "t")]) == 2
    assert "--cycles and --targets: must be >= 1" in capsys.readouterr().err and not (tmp_path / "t").exists()
