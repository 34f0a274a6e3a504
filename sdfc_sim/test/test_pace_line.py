"""sim_node's exit pace line, as `sdfc bench` reads it for the lock-step real-time factor."""
from sdfc.benchmarks.suite import parse_pace
from sdfc_sim.sim_node import PACE_STEADY_AFTER_TICKS, pace_line


def test_the_exit_pace_line_is_read_back_by_the_bench_with_and_without_its_steady_part():
    n, first, wall, steady = 5000, 0, 10.0, 8.0
    ticks, w, rtf, st = parse_pace("[INFO] [1.2] [sim_node]: " + pace_line(n, wall, first, steady) + "\n")
    assert (ticks, w, rtf) == (n, wall, 0.5)
    assert st == {"ticks": n - PACE_STEADY_AFTER_TICKS, "wall_s": steady, "from_tick": first + PACE_STEADY_AFTER_TICKS,
                  "first_ticks_wall_s": wall - steady, "rtf": round((n - PACE_STEADY_AFTER_TICKS) * 1e-3 / steady, 3)}
    assert parse_pace(pace_line(50, 0.2, 7, None)) == (50, 0.2, 0.25, None)
    assert parse_pace("no such line") is None
