"""The `sdfc` front door: bad input gives one clear line and exit code 2, no traceback."""
import pytest

from sdfc import cli


@pytest.mark.parametrize("argv,needle", [
    (["experiment", "phase", "--seed", "-1"], "seed: must be a non-negative integer"),
    (["experiment", "phase", "--compensator", "mpc"], "compensator: must be one of sdfc, none, model, sdfc-paper"),
    (["experiment", "phase", "--compensator", "sdfc-paper,mpc"], "got 'mpc'"),
    (["experiment", "phase", "--compensator", "sdfc_paper"], "compensator: must be one of sdfc, none, model, sdfc-paper"),
    (["experiment", "phase", "--gains", "/no/such/gains.yaml"], "/no/such/gains.yaml"),
    (["experiment", "phase", "--mode", "ros", "--compensator", "mpc"], "compensator: must be one of"),
])
def test_bad_input_is_one_error_line_and_exit_2(argv, needle, tmp_path, capsys):
    rc = cli.main(argv + ["--no-bag", "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert rc == 2
    assert f"sdfc experiment: error: " in err and needle in err
    assert "Traceback" not in err
    if "compensator" in needle or "mpc" in needle:   # refused before any run: one line, nothing written
        assert len(err.strip().splitlines()) == 1 and not (tmp_path / "run").exists()


def test_unknown_subcommand_is_argparse_usage_error(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["no-such-command"])
    assert exc.value.code == 2
