"""The compensators a run can use, and what each one sets in the drivers (one place).

``sdfc``        the project's SDFC: eq. (12) plus its extensions (Stribeck k_s, asymmetry a_f)
                with the project's firmware defaults (driver.yaml) and the tuned gains
                (``sdfc_gains_tuned.yaml``);
``none``        the low-gain servo loops alone (with velocity feedforward, section 2.2);
``model``       the full rigid-body model (Pinocchio RNEA) as a current feedforward in place
                of the SDFC;
``sdfc-paper``  the paper's system exactly: eq. (12) (k_s = a_f = 0), the firmware switched as
                the paper's FPGA driver works (:data:`PAPER_PROFILE`) and its own gains, tuned
                by section 4.2 with that firmware (``sdfc_gains_paper.yaml``,
                ``sdfc tune --compensator sdfc-paper``).

:data:`PAPER_PROFILE` holds every firmware field the paper profile switches away from the
project's defaults; :data:`PAPER_KEEPS` every other field of driver.yaml's ``defaults`` with
the reason it stays (a test checks that the two cover the defaults exactly). The per-joint
sections of driver.yaml (motor R and L, velocity PI gains, current-loop integral gain, the
velocity LPF's k_T, over-current limit, final-approach ramp) are loop gains, limits or constants
of switched-off stages: the paper gives none of their values, so both profiles use the
project's. ROS-free; imported by the experiments, the tuning, bringup and the ROS runner.
"""
from __future__ import annotations

import pathlib
from typing import Any

from sdfc import description
from sdfc.errors import ConfigError

COMPENSATORS = ("sdfc", "none", "model", "sdfc-paper")
WITH_SDFC = ("sdfc", "sdfc-paper")   # the compensators whose drivers run eq. (12)
GAINS_FILES = {"sdfc": "sdfc_gains_tuned.yaml", "sdfc-paper": "sdfc_gains_paper.yaml"}

# The in-service friction adaptation extension's rate when a command switches it on
# (``--friction-adaptation``) [1/s]: the friction scale's error falls e-fold per second of steady
# commanded motion (joint_firmware.py step 8a); driver.yaml keeps it off (0).
FRICTION_ADAPT_RATE_PER_S = 1.0
# ... and of the gravity scale with ``--gravity-adaptation`` [1/s] (driver.yaml: off, 0)
GRAVITY_ADAPT_RATE_PER_S = 1.0

# The paper's FPGA driver (sections 2-4) against the project's firmware: the fields it switches.
PAPER_PROFILE: dict[str, Any] = {
    # section 2.1: "we adopted reference values based on output voltage directions" for the sign
    # of the single current sensor's magnitude (wrong near the zero crossing, as the paper says)
    "current_sign_method": "voltage",
    # section 2.2 and Figure 2: the driver's feedforwards are the velocity command (section 2.2)
    # and the SDFC current (section 3.3); the current loop has no R*I + back-EMF voltage feedforward
    "back_emf_feedforward_enabled": False,
    # section 6.1: the SDFC and the low-gain loops alone reach the accuracy; no final-approach /
    # hold stage is described
    "final_approach_enabled": False,
    # section 3.3: M_k, G_k come from the robot controller every 20 ms and are used as they come
    "dynamics_extrapolation_enabled": False,
    # section 2.1: three LPFs, on the current feedback, the velocity feedback and the velocity
    # controller's output; the velocity reference is not filtered
    "filter_velocity_reference": False,
    # section 2.1: the single current sensor's reading is used as measured; no power-up offset
    # calibration is described
    "current_offset_calibration_ticks": 0,
    # eq. (12): no Stribeck breakaway term; section 6.2: eq. (10) "cannot accurately calculate
    # the static friction for motor starting", and the paper leaves it so
    "k_s": 0.0,
    # section 4.2 (b): "the gain coefficients of the two directions were averaged": one friction
    # for both directions, no asymmetry factor
    "a_f": 0.0,
    # section 3.3: the SDFC's G_k is a current feedforward only; the position command is the
    # joint's own (no harmonic-drive deflection compensation)
    "gear_stiffness_nm_per_rad": 0.0,
    # eq. (12): the SDFC knows gravity through G_k only; no table of the current that goes with a
    # joint's own angle (the posture map extension: off without a span, whatever its table holds)
    "posture_q_min_rad": 0.0,
    "posture_q_max_rad": 0.0,
    # section 4.2: the gains are tuned once and used as tuned; no friction scale learned in service
    # (the in-service friction adaptation extension off, its scale 1)
    "friction_adapt_rate_per_s": 0.0,
    "friction_scale": 1.0,
    # section 4.2 (a): k_g from the holding current, used as tuned; no gravity scale learned in service
    "gravity_adapt_rate_per_s": 0.0,
    "gravity_scale": 1.0,
}

# Every other field of driver.yaml's ``defaults``: the paper's own behaviour (or a constant of a
# stage the profile switches off), kept at the project's value.
PAPER_KEEPS: dict[str, str] = {
    "dt_s": "sections 3.3, 5.3: the driver's 1 ms interrupt",
    "position_gain_per_s": "section 1: the low-gain position loop; the paper gives no value",
    "position_loop_limit_rad_s": "section 1: a low-gain (safe) loop's output limit; the paper gives no value",
    "current_kp_v_per_a": "section 2.1: the current controller's gain; the paper gives no value",
    "current_lpf_k_t_hz_per_rad_s": "section 2.1, eq. (2): the current-feedback LPF",
    "current_lpf_min_hz": "section 2.1: the current-feedback LPF",
    "current_lpf_max_hz": "section 2.1: the current-feedback LPF",
    "servo_lpf_k_t_hz_per_rad_s": "section 2.1, eq. (2): the LPF on the velocity controller's output",
    "servo_lpf_min_hz": "section 2.1: the LPF on the velocity controller's output",
    "servo_lpf_max_hz": "section 2.1: the LPF on the velocity controller's output",
    "velocity_lpf_min_hz": "section 2.1, eq. (2): the velocity-feedback LPF",
    "velocity_lpf_max_hz": "section 2.1, eq. (2): the velocity-feedback LPF",
    "edge_timeout_s": "section 2.1, eq. (1): below the minimum detectable speed the Hall velocity is 0",
    "velocity_feedforward_enabled": "section 2.2: the velocity feedforward",
    "sdfc_enabled": "section 3.3: the SDFC, eq. (12)",
    "back_emf_estimate": "unused: no back-EMF feedforward in the paper profile",
    "current_sign_hysteresis_a": "unused: the winding observer's (model/hybrid sign only)",
    "current_observer_tau_s": "unused: the winding observer's (model/hybrid sign only)",
    "current_observer_anchor_tau_s": "unused: the winding observer's (model/hybrid sign only)",
    "hall_accept_double_step": ("sections 2, 5.3: the FPGA decodes the Hall lines in its logic, at its own clock, so it "
                                "counts every edge; a +-2 sector jump within the emulation's 1 ms sample is two edges "
                                "it would have counted (taken when the velocity estimate makes it plausible)"),
    "hall_error_limit": "a driver's Hall fault protection; the paper describes none, it does not act on a healthy sensor",
    "hall_error_window_ticks": "a driver's Hall fault protection (as hall_error_limit)",
    "watchdog_ticks": "a driver's command watchdog; the paper describes none, it does not act while commands come",
    "dynamics_stale_ticks": "a status bit only (section 3.3's 20 ms updates)",
    "overcurrent_ticks": "a driver's over-current protection; the paper describes none",
    "current_offset_max_a": "unused: no offset calibration in the paper profile",
    "final_approach_in_sector": "unused: no final approach in the paper profile",
    "final_approach_hold_creep_speed": "unused: no final approach in the paper profile",
    "final_approach_window_counts": "unused: no final approach in the paper profile",
    "final_approach_settle_ticks": "unused: no final approach in the paper profile",
    "final_approach_creep_rad_s": "unused: no final approach in the paper profile",
    "final_approach_bleed_tau_s": "unused: no final approach in the paper profile",
    "adapt_min_speed_rad_s": "unused: no friction adaptation in the paper profile",
    "adapt_max_accel_rad_s2": "unused: no friction adaptation in the paper profile",
    "friction_scale_limit": "unused: no friction adaptation in the paper profile",
    "gravity_scale_limit": "unused: no gravity adaptation in the paper profile",
}


def check(compensator: str) -> str:
    """``compensator`` if it is one of :data:`COMPENSATORS`, else ConfigError (one line)."""
    if compensator not in COMPENSATORS:
        raise ConfigError(f"compensator: must be one of {', '.join(COMPENSATORS)}, got {compensator!r}")
    return compensator


def sdfc_enabled(compensator: str) -> bool:
    """Whether the drivers run eq. (12) under ``compensator``."""
    return check(compensator) in WITH_SDFC


def gains_file(compensator: str) -> pathlib.Path:
    """The committed gains file of an SDFC compensator (``sdfc``: tuned; ``sdfc-paper``: paper)."""
    if check(compensator) not in GAINS_FILES:
        raise ConfigError(f"compensator {compensator!r} has no SDFC gains (one of {', '.join(GAINS_FILES)})")
    return description.config_path(GAINS_FILES[compensator])


def default_gains_path(compensator: str = "sdfc") -> pathlib.Path | None:
    """The gains file a run of ``compensator`` uses unless told otherwise: its committed file when
    present, else None (Table 6 in SI). ``none`` and ``model`` take the ``sdfc`` file (their
    drivers carry gains, unused)."""
    path = gains_file(compensator if compensator in GAINS_FILES else "sdfc")
    return path if path.is_file() else None


def gains_path_of_parameter(value: str) -> str | None:
    """The gains file a node's ``sdfc_gains_file`` parameter names: '' -> the committed tuned gains
    when present, 'table6' -> None (Table 6 converted), else the path given."""
    if value == "table6":
        return None
    if value:
        return value
    path = default_gains_path("sdfc")
    return str(path) if path is not None else None


def firmware_overrides(compensator: str) -> dict[str, Any]:
    """Firmware fields set on every joint under ``compensator`` (field -> value; ``{}`` for the
    project's defaults); ``sdfc_enabled`` false for ``none`` and ``model``."""
    over: dict[str, Any] = {}
    if check(compensator) == "sdfc-paper":
        over.update(PAPER_PROFILE)
    if compensator not in WITH_SDFC:
        over["sdfc_enabled"] = False
    return over
