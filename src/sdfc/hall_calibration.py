"""Commissioning: each joint's Hall phase to the joint zero, measured against an external reference.

Why. A Hall-sensored joint knows its angle to one sector (J1-J4: 0.1875 deg at the link) and where
the sectors sit against the joint zero depends on where the magnet ring landed on the rotor when
the joint was built (``hall_phase_offset`` of the simulated arm: anywhere in a sector). Without a
measurement, homing takes the sector the arm stands in to be at the homing angle
(:meth:`sdfc.firmware.hall.HallDecoder.home`), which leaves every later angle off by up to half a
count (0.094 deg): on some arms of the family the whole of experiment 1's 0.1 deg budget. A robot
is zeroed once when it is built ("mastering": a fixture or a reference instrument on the link; a
new gear or motor means doing it again), and the result is kept in its configuration; this is that
step for the Hall sectors.

The procedure (:func:`calibrate`), all joints together, on the arm under its own cascade (the gains
just tuned): from the start posture each joint moves :data:`SPAN_DEG` up, twice that down and back,
slowly. At every Hall edge the driver sees at constant speed (the code it samples changes by one
sector in the direction of motion) the reference instrument is read; the edge between the sector of
code index n (mod 6) and n + 1 is at (n + phase + 1/2) * resolution on the motor side, so each edge
gives one estimate of the phase, modulo the code pattern's 6 sectors. The instrument reads the
link; the motor side is the link plus the gear's wind-up, which the driver's own deflection model
(k_t r k_g G_k / K, with K from the gains: zero without ``--deflection-compensation``) adds back;
the wind-up from friction changes sign with the direction and cancels between the up and down
crossings. The estimate is the circular mean over the edges (period 6 sectors).

The reference instrument (:class:`ReferenceInstrument`) is the one place the commissioning reads
the simulator, as a fixture reads the real link; it carries its documented error, and its reading
goes into the gains file, never into the control path. On hardware its readings come from the
fixture (a reference encoder on the link, or a precision inclinometer on the joints that gravity
loads); this module is the procedure and the simulated instrument.
"""
from __future__ import annotations

import math
import random

from sdfc.description import JOINTS
from sdfc.firmware.hall import sector_of_code

SPAN_DEG = 12.0
"""Each way from the start posture [deg]: J1-J4 64 Hall counts, J5/J7 80, J6 192 (many electrical
cycles of edges, so the edges' placement errors, 1-3 % of a sector, average out); the same angle on
every joint, so all move at the same speed."""
SPEED_FRACTION = 0.3
"""The moves' speed, a fraction of the joints' top speed (J1-J4: 22.5 deg/s; the others move in the
same time), a speed experiment 1 moves at. Slower is not better: below about 10 deg/s the SDFC's
friction feedforward (its sign from the command) breaks a joint away ahead of a crawling command
and it moves in jumps, and a joint whose static friction exceeds the tuned Coulomb friction sticks
while the low-gain servo loop winds up (J3 of one arm of the family stood still for 0.5 s of an
11 deg/s move). An edge falls between two 1 ms samples 0.023 deg apart, read at their mean."""
RAMP_S = 0.2
"""Acceleration and deceleration time of each move [s] (2.25 deg each at 22.5 deg/s); only edges
crossed at constant speed count."""
REFERENCE_SIGMA_DEG = 0.005
"""The reference's reading noise, one standard deviation [deg]: an optical reference encoder's
interpolation error on a fixture (+-0.005-0.01 deg class), or a 0.01-deg inclinometer."""
REFERENCE_ZERO_DEG = 0.01
"""The reference's zero against the joint zero: uniform within +- this per joint [deg]. How well
the fixture itself defines the joint's zero (its seat on the link flange); it does not average out
and sets the accuracy of the result."""


class ReferenceInstrument:
    """The commissioning fixture's reading of one link angle [rad]: the simulator's link angle plus
    the fixture's zero error (fixed per joint) and reading noise, both drawn from ``seed``."""

    def __init__(self, seed: int, joint: str):
        self._rng = random.Random(f"hall-calibration:{seed}:{joint}")
        self.zero_error_rad = math.radians(self._rng.uniform(-REFERENCE_ZERO_DEG, REFERENCE_ZERO_DEG))
        self.sigma_rad = math.radians(REFERENCE_SIGMA_DEG)

    def read(self, q_link_true_rad: float) -> float:
        return q_link_true_rad + self.zero_error_rad + self._rng.gauss(0.0, self.sigma_rad)


def phase_of_edge(edge_rad: float, lower_sector: int, resolution_rad: float) -> float:
    """The phase [sector, in [-3, 3)] that puts the edge between the sector with code index
    ``lower_sector`` (0..5) and the next one at ``edge_rad`` [rad, motor side over the ratio]."""
    x = edge_rad / resolution_rad - 0.5
    n = round(x)
    n += ((lower_sector - n) % 6 + 3) % 6 - 3    # nearest n = lower_sector (mod 6)
    p = x - n
    return (p + 3.0) % 6.0 - 3.0


def circular_mean(phases: list[float], period: float = 6.0) -> tuple[float, float]:
    """(mean in [-period/2, period/2), spread) of values on a circle of ``period``; the spread is the
    circular standard deviation in the same unit."""
    c = sum(math.cos(2.0 * math.pi * p / period) for p in phases) / len(phases)
    s = sum(math.sin(2.0 * math.pi * p / period) for p in phases) / len(phases)
    r = math.hypot(c, s)
    mean = math.atan2(s, c) * period / (2.0 * math.pi)
    mean = (mean + period / 2.0) % period - period / 2.0
    spread = math.sqrt(max(0.0, -2.0 * math.log(r))) * period / (2.0 * math.pi) if r > 0.0 else math.inf
    return mean, spread


def calibrate(gains_path, plant=None, seed: int = 0, joints=JOINTS, progress=print) -> dict:
    """Measure each joint's Hall phase on the arm ``plant`` (PlantParams; None: sim.yaml's) running
    the gains file ``gains_path``. Returns ``{joint: {"hall_phase_sectors", "edges",
    "spread_sectors", "reference_zero_error_deg"}}``; raises RuntimeError when a joint crossed
    fewer than 2 edges (it did not move)."""
    from sdfc import experiments
    from sdfc import trajectory as tj
    from sdfc.firmware import config as fw_config
    from sdfc.runlog import DRIVER_COL

    s = experiments.Session(seed=seed, gains_path=gains_path, plant_params=plant)
    s.run_for(0.5)
    q0 = list(s.traj.q_final)
    cfgs = {j: fw_config.load(j, gains_path=gains_path) for j in joints}
    up, down = list(q0), list(q0)
    for j in joints:
        k = JOINTS.index(j)
        span = math.radians(SPAN_DEG)
        up[k] += span
        down[k] -= span
    k0 = s.tick
    ramp = tj.RampTimes(RAMP_S, RAMP_S)
    for target in (up, down, q0):
        s.move(target, SPEED_FRACTION, None, ramp=ramp)
        s.run_for(0.2)
    log = s.log
    q_sensed = [log.column("driver_state", i, DRIVER_COL["q_hall_rad"]) for i in range(len(JOINTS))]
    out = {}
    for j in joints:
        k = JOINTS.index(j)
        cfg = cfgs[j]
        res = cfg.resolution_rad
        codes = log.column("sensor_frames", k, 0)
        q_true = log.truth_q(k)
        qd_d, qdd_d = log.setpoint(k, 1), log.setpoint(k, 2)
        k_defl = (cfg.k_t_nm_per_a * cfg.gear_ratio * cfg.k_g / cfg.gear_stiffness_nm_per_rad
                  if cfg.gear_stiffness_nm_per_rad > 0.0 else 0.0)
        ref = ReferenceInstrument(seed, j)
        phases = []
        for i in range(max(1, k0), len(codes)):
            a, b = sector_of_code(int(codes[i - 1])), sector_of_code(int(codes[i]))
            if a < 0 or b < 0 or a == b:
                continue
            d = (b - a) % 6
            # an edge crossed one sector in the commanded direction at the creep's constant speed
            if not ((d == 1 and qd_d[i] > 0.0) or (d == 5 and qd_d[i] < 0.0)) or qdd_d[i] != 0.0:
                continue
            lower = a if d == 1 else b
            # the code changed between the samples i - 1 and i: the reference read at both, the mean
            edge = 0.5 * (ref.read(float(q_true[i - 1])) + ref.read(float(q_true[i])))
            if k_defl:   # the driver's wind-up model at the sensed posture: link -> motor side
                _, G_k = s.kinematics([float(q[i]) for q in q_sensed])
                edge += k_defl * G_k[k]
            phases.append(phase_of_edge(edge, lower, res))
        if len(phases) < 2:
            raise RuntimeError(f"hall calibration {j}: {len(phases)} Hall edges crossed in the creep (the joint "
                               f"did not move); nothing written")
        mean, spread = circular_mean(phases)
        out[j] = {"hall_phase_sectors": mean, "edges": len(phases), "spread_sectors": spread,
                  "reference_zero_error_deg": math.degrees(ref.zero_error_rad)}
        progress(f"tune hall calibration {j}: phase {mean:+.4f} sector ({math.degrees(mean * res):+.4f} deg) "
                 f"from {len(phases)} edges, spread {spread:.4f} sector")
    return out


def phase_error_deg(measured_sectors: float, true_offset: float, resolution_rad: float) -> float:
    """Evaluation: the measured phase against the simulated arm's ``hall_phase_offset`` [deg]."""
    e = (measured_sectors - true_offset + 3.0) % 6.0 - 3.0
    return math.degrees(e * resolution_rad)


__all__ = ["ReferenceInstrument", "calibrate", "circular_mean", "phase_of_edge", "phase_error_deg"]
