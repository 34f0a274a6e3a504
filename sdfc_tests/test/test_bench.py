"""`sdfc bench` (the whole benchmark of issue 11) runs briefly end to end and writes bench.json.

A smoke test: every key is there and every figure is a positive number (counts non-negative
integers, the scheduler a non-empty string). No figure is compared with a target here: the
figures are printed and written by `sdfc bench`, never asserted (the machine is shared).
"""
import json
import math
import os
import pathlib
import subprocess
import sys

import pytest

from sdfc.benchmarks import suite



def _sdfc() -> list[str]:
    """The `sdfc` command of this venv (else the same through ``python -m sdfc.cli``)."""
    exe = pathlib.Path(sys.executable).parent / "sdfc"
    return [str(exe)] if exe.is_file() else [sys.executable, "-m", "sdfc.cli"]


@pytest.mark.ros
@pytest.mark.slow
def test_sdfc_bench_short_run_writes_every_figure(tmp_path):
    out = tmp_path / "bench"
    cmd = _sdfc() + ["bench", "--seconds", "3", "--lockstep-ticks", "300",
           "--experiment2-cycles", "1", "--driver-layout", "bus", "--out", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=900, env=dict(os.environ))
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    result = json.loads((out / "bench.json").read_text())
    missing = [k for k in suite.KEYS if k not in result]
    assert not missing, f"missing keys {missing}"
    for key in suite.KEYS:
        v = result[key]
        if key == "realtime_sched":
            assert isinstance(v, str) and v.strip(), (key, v)
        elif key in suite.COUNT_KEYS and key != "realtime_ticks":
            assert isinstance(v, int) and not isinstance(v, bool) and v >= 0, (key, v)
        else:
            assert isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0, (key, v)
    assert isinstance(result["realtime_ticks"], int)
    err = result["realtime_final_error_deg"]
    assert isinstance(err, (int, float)) and math.isfinite(err) and err >= 0
    assert isinstance(result["nproc"], int) and result["nproc"] >= 1
    assert len(result["loadavg"]) == 3
    j = result["detail"]["jitter"]
    assert set(j) == {"sim", "drivers"}
    for key in ("realtime_driver_release_p50_us", "realtime_driver_release_p99_us", "realtime_driver_release_max_us"):
        v = result[key]                                      # measured in the drivers: >= 0 us, finite
        assert isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= 0, (key, v)
    prof = result["detail"]["tick_profile"]                  # where a real-time tick's time goes
    assert set(prof) == {"sim_lateness", "sim_work", "driver_release", "driver_work", "driver_from_deadline"}
    for part in prof.values():
        assert all(isinstance(part[p], (int, float)) and part[p] >= 0 for p in ("p50", "p99", "max")), prof
    assert prof["sim_work"]["p50"] > 0 and prof["driver_work"]["p50"] > 0   # a step and a firmware tick take time
    assert "where a real-time tick goes" in proc.stdout
    assert "realtime_jitter_p99_us" in proc.stdout          # the table is printed


def test_bench_subcommands_still_take_their_own_arguments():
    out = subprocess.run(_sdfc() + ["bench", "model", "--poses", "20"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "kinematics update" in out.stdout
