"""The lock-step tick rule of the drivers (sdfc.firmware.lockstep) and LocalDrivers."""
import pytest

from sdfc import description
from sdfc.firmware import config
from sdfc.firmware.drivers import LocalDrivers
from sdfc.firmware.hall import code_of_count
from sdfc.firmware.lockstep import TickGate

# these tests look at the loops right after home(); the sensor-offset calibration ticks would
# only delay them (it has its own test in test_firmware_joint.py)
NO_CAL = {"current_offset_calibration_ticks": 0}


def ticks(gate):
    return [k for k, *_ in gate.ready()]


def test_tick_needs_sensor_and_setpoints_of_the_same_tick():
    g = TickGate()
    g.add_sensor(0, "s0")
    g.add_setpoints(1, "p1")
    assert ticks(g) == []
    g.add_setpoints(0, "p0")
    assert g.ready() == [(0, "s0", "p0", None, None)]


def test_ticks_run_in_order_with_their_payloads():
    g = TickGate()
    g.add_setpoints(0, "p0")
    g.add_sensor(0, "s0")
    assert g.ready() == [(0, "s0", "p0", None, None)]
    g.add_sensor(1, "s1")
    g.add_setpoints(1, "p1")
    g.add_sensor(2, "s2")
    g.add_setpoints(2, "p2")
    assert g.ready() == []  # tick 1 needs dynamics(0), and tick 2 comes after it
    g.add_dynamics(0, "d0")
    assert g.ready() == [(1, "s1", "p1", "d0", None), (2, "s2", "p2", None, None)]
    g.add_sensor(1, "late")  # older than the last tick run: dropped
    assert g.duplicates == 1 and g.ready() == []


def test_dynamics_wait_only_on_the_20_tick_grid():
    g = TickGate()
    for k in range(0, 21):
        g.add_sensor(k, k)
        g.add_setpoints(k, k)
        if k == 0:
            g.ready()
            g.add_dynamics(0, "d0")
    assert ticks(g) == list(range(1, 21))
    g.add_sensor(21, 21)
    g.add_setpoints(21, 21)
    assert ticks(g) == []  # (21-1) % 20 == 0: waits for dynamics(20)
    g.add_dynamics(20, "d20")
    out = g.ready()
    assert out == [(21, 21, 21, "d20", None)]


def test_real_time_mode_uses_the_latest_dynamics_and_may_run_without_setpoints():
    g = TickGate(wait_for_dynamics=False, wait_for_setpoints=False)
    g.add_sensor(0, "s0")
    g.add_dynamics(3, "late")
    assert g.ready() == [(0, "s0", None, None, None)]  # dynamics of a later tick are not applied early
    g.add_sensor(1, "s1")
    g.add_setpoints(1, "p1")
    g.add_sensor(5, "s5")
    assert g.ready() == [(1, "s1", "p1", None, None), (5, "s5", None, "late", None)]


def test_duplicates_are_dropped_and_counted():
    g = TickGate()
    g.add_sensor(0, "a")
    g.add_setpoints(0, "b")
    g.ready()
    g.add_sensor(0, "again")
    g.add_setpoints(0, "again")
    assert g.ready() == [] and g.duplicates == 2


def test_tick_zero_after_later_ticks_is_a_restart():
    g = TickGate()
    for k in range(3):
        g.add_sensor(k, k)
        g.add_setpoints(k, k)
        if k == 1:
            g.add_dynamics(0, "d")
    assert ticks(g) == [0, 1, 2]
    g.add_sensor(0, "new")
    assert g.restarted and g.restarts == 1
    g.add_setpoints(0, "new")
    assert ticks(g) == [0]


def test_local_drivers_home_step_reset():
    cfgs = {1: config.load("J2", NO_CAL), 5: config.load("J6", NO_CAL)}
    d = LocalDrivers(cfgs)
    codes = [code_of_count(0)] * 7
    q0 = description.load_postures()["home"]
    d.home([0.0] * 7, codes)
    sp = ([0.01] * 7, [0.0] * 7, [0.0] * 7)
    duties, states = d.step(0, codes, [0.0] * 7, sp, ([0] * 7, [50] * 7))
    assert [s.joint_index for s in states] == [1, 5] and len(duties) == 2
    assert states[0].i_sdfc_a == pytest.approx(cfgs[1].k_g * 50)
    duties, states = d.step(1, codes, [50.0] * 7, None, None)  # no setpoint: watchdog counts
    assert all(s.status & 2 for s in states)
    assert d.reset_faults() == {1: 0, 5: 0}
    assert len(q0) == 7


# --- the external current feedforward (compensator "model" on the graph) ---------------------------
def test_feedforward_bus_layout_round_trip_and_refuses_nan():
    from sdfc import bus
    from sdfc.errors import FrameError

    data = bus.pack_feedforward(12, [0, 3, 6], [0.25, -1.5, 0.0])
    assert data == [12.0, 0.0, 0.25, 3.0, -1.5, 6.0, 0.0]
    assert bus.unpack_feedforward(data) == (12, {0: 0.25, 3: -1.5, 6: 0.0})
    assert bus.layout_dims("feedforward", 7)[1] == ("field:joint_index,i_ff_a", 2, 2)
    with pytest.raises(FrameError, match="not finite"):
        bus.unpack_feedforward([1.0, 2.0, float("nan")])
    with pytest.raises(FrameError, match="out of range"):
        bus.unpack_feedforward([1.0, 7.0, 0.1])


def test_lock_step_waits_for_the_feedforward_of_the_same_tick():
    g = TickGate(feedforward=True)
    g.add_sensor(0, "s0")
    g.add_setpoints(0, "p0")
    g.add_feedforward(1, "f1")
    assert g.ready() == []  # feedforward(0) missing
    g.add_feedforward(0, "f0")
    assert g.ready() == [(0, "s0", "p0", None, "f0")]
    g.add_dynamics(0, "d0")
    g.add_sensor(1, "s1")
    g.add_setpoints(1, "p1")
    assert g.ready() == [(1, "s1", "p1", "d0", "f1")]
    g.add_feedforward(1, "again")  # a held tick's repeat: dropped
    assert g.duplicates == 1
    assert g.feedforward_held == g.feedforward_missing == 0


def test_free_running_feedforward_is_held_a_few_ticks_then_none():
    g = TickGate(wait_for_dynamics=False, feedforward=True, wait_for_feedforward=False, feedforward_hold_ticks=2)
    g.add_sensor(0, "s0")
    g.add_setpoints(0, "p0")
    assert g.ready() == [(0, "s0", "p0", None, None)]      # nothing yet: none (the driver applies 0 A)
    assert g.feedforward_missing == 1
    g.add_feedforward(1, "f1")
    for k in range(1, 6):
        g.add_sensor(k, k)
        g.add_setpoints(k, k)
    assert [ff for *_, ff in g.ready()] == ["f1", "f1", "f1", None, None]   # ticks 2, 3 hold f1 (age <= 2)
    assert g.feedforward_held == 2 and g.feedforward_missing == 3
    g.add_feedforward(5, "late")    # for a tick already run: dropped
    g.add_feedforward(6, "f6")
    g.add_sensor(6, 6)
    g.add_setpoints(6, 6)
    assert g.ready() == [(6, 6, 6, None, "f6")]


def test_local_drivers_apply_the_feedforward_in_place_of_the_sdfc():
    cfgs = {0: config.load("J1", NO_CAL | {"sdfc_enabled": True}), 1: config.load("J2", NO_CAL)}
    d = LocalDrivers(cfgs)
    codes = [code_of_count(0)] * 7
    d.home([0.0] * 7, codes)
    sp = ([0.0] * 7, [0.1] * 7, [0.5] * 7)
    duties, states = d.step(0, codes, [0.0] * 7, sp, ([10] * 7, [50] * 7), {0: 0.125, 1: -0.375})
    assert [s.i_sdfc_a for s in states] == [0.125, -0.375]   # exactly the external currents, not eq. (12)
    _, states = d.step(1, codes, [0.0] * 7, sp, None)
    assert states[1].i_sdfc_a != -0.375                       # without it: the SDFC again


def test_rejected_setpoints_do_not_block_their_tick():
    g = TickGate()
    g.add_sensor(0, "s0")
    g.add_setpoints(0, None)  # came, but unusable (the driver rejected it): run without
    assert g.ready() == [(0, "s0", None, None, None)]
    g.add_setpoints(1, "p1")
    g.add_setpoints(1, None)  # a second copy of a tick is a duplicate either way
    assert g.duplicates == 1
