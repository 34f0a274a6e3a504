# sdfc_driver parameters. Two readers:
#  * sdfc.firmware.config.load(joint) merges Table 2 (motors.yaml) + `defaults` + the joint's
#    section + the SDFC gains (Table 6 in SI, or a tuned gains file) into a FirmwareConfig;
#  * it is also a ROS 2 params file: `ros2 run sdfc_driver driver_node --ros-args --params-file
#    driver.yaml -p joint:=J2`. The node's parameters are `<joint>.<field>` (e.g.
#    J2.position_gain_per_s); their defaults come from the loader, so the `defaults` keys here are
#    read by the loader (point the node at another copy with -p config_file:=...).
# Field meanings, units and allowed ranges: sdfc.firmware.config.SCHEMA (one source).
# Table 2 values (k_t, poles, gear, rated current, bus voltage) are NOT repeated here.
#
# Closed-loop revision (lead, with the simulated plant; see README "Closed loop"): velocity P
# gains x4.8 (J1 0.25 -> 1.2 A per rad/s: about twice the joints' viscous slope, so that speed
# errors are corrected at all; J1 still lags 12.5 deg at 60 deg/s without the SDFC, the paper's
# low-gain signature), position gain 4 /s, current-loop integral x2.7 on datasheet R, back-EMF
# feedforward from the filtered Hall velocity (the observer variant erred more at start-up).
# Wrist joints J5-J7: their friction currents are as large as J1's (sdfc_sim README) although
# their inertia is tiny, so their velocity P gains follow friction, not inertia: 0.6-0.8.
# How the initial gains were chosen (hand-set, before the tuning issue; see CALIBRATION.md):
#  - position gain ~2 /s, velocity PI ~0.5 Hz bandwidth on an assumed joint-side inertia
#    (link, Table 5 / 2, plus an assumed reflected rotor inertia): kp = 2*pi*0.5*J/(k_t*N),
#    integral corner ~0.3 Hz (ki = kp * 2 rad/s). J1: J ~ 1 kg*m^2, k_t*N = 12.8 N*m/A.
#  - velocity LPF: f_c = k_T*|qd_d| with k_T ~ 1/40 of the Hall edge rate per rad/s
#    (|qd|/resolution edges/s), floor 1 Hz; servo-output LPF floor 5 Hz; current LPF 100 Hz.
#  - current PI: integral crossover ~20 Hz on the winding resistance (ki ~ 2*pi*20*R), small kp;
#    the voltage feedforward R*I + k_e*w does most of the work.
#  - motor R, L: datasheet values as a driver designer would enter them: 10 % below the plant's
#    hot winding (sdfc_sim: 2.0 ohm / 4 mH type 1, 1.6 ohm / 0.5 mH types 2-3), i.e. the
#    cold 20 degC figure of a winding that runs ~25 K warmer (copper +0.39 %/K).
/**:
  ros__parameters:
    use_sim_time: false       # a driver's time is its tick (the frames' tick number): it stamps with it and never needs
                              # /clock, which at 100 Hz costs each driver's executor ~3 % of a core (measured on the graph)
    defaults:
      dt_s: 0.001
      position_gain_per_s: 4.0
      position_loop_limit_rad_s: 1.0
      current_kp_v_per_a: 0.3
      current_lpf_k_t_hz_per_rad_s: 0.0
      current_lpf_min_hz: 100.0
      current_lpf_max_hz: 100.0
      servo_lpf_k_t_hz_per_rad_s: 10.0
      servo_lpf_min_hz: 5.0
      servo_lpf_max_hz: 20.0
      velocity_lpf_min_hz: 1.0
      velocity_lpf_max_hz: 25.0
      edge_timeout_s: 0.25
      filter_velocity_reference: true
      velocity_feedforward_enabled: true
      sdfc_enabled: true
      back_emf_feedforward_enabled: true
      back_emf_estimate: velocity
      current_sign_method: hybrid   # voltage: the paper; model: winding physics; hybrid: physics or the locked observer, else the command sign
      current_sign_hysteresis_a: 0.1
      current_observer_tau_s: 0.02
      current_observer_anchor_tau_s: 0.05
      hall_accept_double_step: true
      hall_error_limit: 10
      hall_error_window_ticks: 1000
      watchdog_ticks: 20
      dynamics_stale_ticks: 60
      overcurrent_ticks: 50
      current_offset_calibration_ticks: 20
      current_offset_max_a: 0.15
      dynamics_extrapolation_enabled: false
      final_approach_enabled: true
      final_approach_in_sector: true     # stop at the target's place inside its sector, not its centre
      final_approach_hold_creep_speed: true   # keep the creep ramp while the joint is slower than the creep speed
      final_approach_window_counts: 80   # 15 deg on J1-J4 (0.1875 deg/count); J5-J7 below
      final_approach_settle_ticks: 150
      final_approach_creep_rad_s: 0.02   # ~1.1 deg/s: slow enough to stop within a sector
      final_approach_bleed_tau_s: 0.2
      # in-service friction adaptation (extension, off: rate 0). On (`--friction-adaptation`: 0.5 /s), the
      # friction scale lambda follows the servo current while a joint is commanded at a steady speed of at
      # least 0.1 rad/s (5.7 deg/s, friction well above the servo noise) and at most 0.05 rad/s^2 (the
      # trajectory's constant-speed phase; its ramps are 1-4 rad/s^2), within 1 +- 0.4 (the family of arms
      # spans friction x0.8-1.2 and 0-20 K of warm-up; 0.4 bounds what a wrong estimate adds to ~0.3 A on J1)
      friction_adapt_rate_per_s: 0.0
      adapt_min_speed_rad_s: 0.1
      adapt_max_accel_rad_s2: 0.05
      friction_scale: 1.0
      friction_scale_limit: 0.4
      # in-service gravity adaptation (extension, off: rate 0; on with `--gravity-adaptation`: 1 /s): the
      # gravity scale mu of k_g*G_k, learned jointly with lambda (a payload on link 7, link masses as built),
      # within 1 +- 0.3 on J1-J4 (the family's +-10 % link masses and a 0.5 kg payload change J2's and J4's
      # gravity by up to ~20 %); the wrist joints' limit is wider (their sections): link 7 is a flange of
      # 1 g in the URDF, so a 0.5 kg payload about doubles J6's gravity torque
      gravity_adapt_rate_per_s: 0.0
      gravity_scale: 1.0
      gravity_scale_limit: 0.3
    # type 1 motors (J1-J4): k_t 0.16 N*m/A, 1:80, 0.1875 deg per count
    J1:
      motor_resistance_ohm: 1.8
      motor_inductance_h: 0.0036
      velocity_kp_a_per_rad_s: 1.2
      velocity_ki_a_per_rad: 0.5
      current_ki_v_per_a_s: 400.0
      velocity_lpf_k_t_hz_per_rad_s: 7.5
      overcurrent_limit_a: 7.2
      final_approach_ramp_a_per_s: 2.0
      final_approach_ramp_max_a: 1.5
    J2:
      motor_resistance_ohm: 1.8
      motor_inductance_h: 0.0036
      velocity_kp_a_per_rad_s: 1.2
      velocity_ki_a_per_rad: 0.5
      current_ki_v_per_a_s: 400.0
      velocity_lpf_k_t_hz_per_rad_s: 7.5
      overcurrent_limit_a: 7.2
      final_approach_ramp_a_per_s: 2.0
      final_approach_ramp_max_a: 1.5
    J3:
      motor_resistance_ohm: 1.8
      motor_inductance_h: 0.0036
      velocity_kp_a_per_rad_s: 0.672
      velocity_ki_a_per_rad: 0.28
      current_ki_v_per_a_s: 400.0
      velocity_lpf_k_t_hz_per_rad_s: 7.5
      overcurrent_limit_a: 7.2
      final_approach_ramp_a_per_s: 2.0
      final_approach_ramp_max_a: 1.5
    J4:
      motor_resistance_ohm: 1.8
      motor_inductance_h: 0.0036
      velocity_kp_a_per_rad_s: 0.672
      velocity_ki_a_per_rad: 0.28
      current_ki_v_per_a_s: 400.0
      velocity_lpf_k_t_hz_per_rad_s: 7.5
      overcurrent_limit_a: 7.2
      final_approach_ramp_a_per_s: 2.0
      final_approach_ramp_max_a: 1.5
    # type 2 motors (J5, J7): k_t 0.037 N*m/A, 1:50, 0.15 deg per count
    J5:
      final_approach_window_counts: 100
      motor_resistance_ohm: 1.45
      motor_inductance_h: 0.00045
      position_loop_limit_rad_s: 2.0
      velocity_kp_a_per_rad_s: 0.6
      velocity_ki_a_per_rad: 0.5
      current_ki_v_per_a_s: 270.0
      velocity_lpf_k_t_hz_per_rad_s: 9.5
      overcurrent_limit_a: 6.5
      final_approach_ramp_a_per_s: 1.0
      final_approach_ramp_max_a: 0.8
      gravity_scale_limit: 1.5   # a payload on link 7 (defaults above)
    J7:
      final_approach_window_counts: 100
      motor_resistance_ohm: 1.45
      motor_inductance_h: 0.00045
      position_loop_limit_rad_s: 2.0
      velocity_kp_a_per_rad_s: 0.6
      velocity_ki_a_per_rad: 0.5
      current_ki_v_per_a_s: 270.0
      velocity_lpf_k_t_hz_per_rad_s: 9.5
      overcurrent_limit_a: 6.5
      final_approach_ramp_a_per_s: 1.0
      final_approach_ramp_max_a: 0.8
      gravity_scale_limit: 1.5   # a payload on link 7 (defaults above)
    # type 3 motor (J6): k_t 0.037 N*m/A, 1:120, 0.0625 deg per count
    J6:
      final_approach_window_counts: 240
      motor_resistance_ohm: 1.45
      motor_inductance_h: 0.00045
      velocity_kp_a_per_rad_s: 0.8
      velocity_ki_a_per_rad: 0.5
      current_ki_v_per_a_s: 270.0
      velocity_lpf_k_t_hz_per_rad_s: 23.0
      overcurrent_limit_a: 6.5
      final_approach_ramp_a_per_s: 1.0
      final_approach_ramp_max_a: 0.8
      gravity_scale_limit: 1.5   # a payload on link 7 (defaults above)
