# sdfc_sim: node parameters AND the plant's physical parameters (one source).
#
# This is a ROS 2 params file (`ros2 run sdfc_sim sim_node --ros-args --params-file sim.yaml`).
# The ROS-free core (sdfc.plant.PlantParams.load) reads the `plant` subtree from the same file,
# so in-process experiments and the ROS graph use identical values. Every value under `plant`
# is chosen by us (the paper does not give it); sdfc_sim/README.md has the table with reasons.
# Table 2 values (k_t, pole pairs, gear ratio, rated current) are NOT repeated here: they come
# from sdfc_description/config/motors.yaml.
sim_node:
  ros__parameters:
    mode: lockstep            # lockstep | realtime
    seed: 0                   # plant RNG seed (noise, Hall edge errors, glitches); 0 as the README's results
    keyframe: home            # initial / reset posture (scene.xml keyframe: home, P1..P4)
    max_ticks: 0              # stop after this many ticks (0 = unbounded)
    model_path: ""            # MJCF scene; "" = sdfc_description's mjcf/scene.xml
    plant_file: ""            # plant file merged over plant.* below ("" = none; sdfc --plant FILE, config/plants/)
    republish_period_s: 0.1   # lockstep: re-send the current tick's frames while waiting
    diagnostics_period_s: 1.0
    ground_truth_every_ticks: 10  # /sdfc/sim/ground_truth every n ticks (0 = off; wiring dds: 1 recommended)
    wiring: shm               # shm: the motors' wires in shared memory (sdfc.wiring) | dds: a topic per tick
    wiring_name: ""           # shm harness name; "" = sdfc_wiring_<ROS_DOMAIN_ID> (drivers use the same)
    clock_every_ticks: 10     # wiring shm: /clock at 100 Hz (sim time advances in 10 ms steps on DDS)
    telemetry_batch_ticks: 50 # wiring shm: every tick's frames + ground truth, 50 ticks a message (20 Hz; 0 = off)
    hold_ticks: 10            # realtime: a late duty is held at most 10 ticks, then 0 (safe state)
    driver_timeout_ms: 20.0   # realtime: a driver silent for 20 ms is lost: its joints at duty 0 at once
    lockstep_timeout_s: 2.0   # lockstep: warn (and keep waiting) when a tick's duties take longer
    realtime_start_wait_s: 10.0  # realtime: wait up to 10 s for every joint's driver before the first tick (0 = start at once)
    realtime_priority: 50     # realtime: SCHED_FIFO priority asked for the tick loop (0 = don't ask)
    cpu_latency_us: 0         # realtime: PM QoS request while the tick loop runs: idle CPUs wake within 0 us (poll; -1 = leave the OS's idle states)
    duty_window_us: 500       # realtime: the sim takes the drivers' duties 500 us after their tick starts and publishes the next frames ahead; each driver ticks on its own clock (1000: the drivers act on publication)
    helper_priority: 1        # SCHED_FIFO priority of the node's other Python threads while the tick loop has realtime_priority (0 = leave them)
    # fault injection (all off; may be changed at run time with `ros2 param set`)
    fault:
      hall_glitch_rate_hz: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]      # random Hall bit flips per second
      hall_stuck_line: [-1, -1, -1, -1, -1, -1, -1]                 # 0=A 1=B 2=C, -1 none
      hall_stuck_value: [0, 0, 0, 0, 0, 0, 0]
      current_drift_a_per_s: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]    # current sensor offset drift
      external_torque_nm: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]       # on link k about joint k's axis
      obstacle_side: [0, 0, 0, 0, 0, 0, 0]                          # +1 / -1: spring beyond position
      obstacle_position_rad: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      obstacle_stiffness_nm_per_rad: 20000.0
      obstacle_damping_nms: 30.0
    plant:
      bus_voltage_v: 24.0
      # MuJoCo frictionloss constraint (static friction): stiff, so that a stuck joint
      # does not creep (README, "Static friction in MuJoCo").
      friction_timeconst_s: 0.002
      friction_impedance: 0.9999
      friction_noslip_iterations: 3
      # issue 13, the arm as built (off): link masses / centres of mass drawn uniformly within
      # these tolerances from as_built_seed (plus the per-joint link_* offsets), MuJoCo model only
      link_mass_tolerance: 0.0        # +- fraction of each link's mass [-]
      link_com_tolerance_m: 0.0       # +- per axis [m]
      as_built_seed: 0
      motor_types:
        # Electrical and rotor data per Table 2 motor type. R is the effective line-to-line
        # resistance incl. the power stage (from Table 2's rated point: (V - k_e*w_rated)/I_rated).
        type1:
          resistance_ohm: 2.0
          inductance_h: 0.004
          rotor_inertia_kgm2: 4.0e-5      # rotor + harmonic-drive wave generator, motor side
          ripple_fraction: 0.03           # six-step commutation torque ripple amplitude
          current_limit_a: 7.2            # power-stage peak limit (2 x rated), chopping
          current_limit_enabled: true
          efficiency: 1.0                 # gear efficiency on motor torque (losses are in friction)
          slot_count: 12                  # stator slots (assumed, not in Table 2): cogging lcm(slots, 2p) per rev
          cogging_torque_nm: 0.0          # (G4) A_cog [N*m at the motor shaft], 0 = off
        type2:
          resistance_ohm: 1.6
          inductance_h: 0.0005
          rotor_inertia_kgm2: 2.1e-5
          ripple_fraction: 0.03
          current_limit_a: 6.5
          current_limit_enabled: true
          efficiency: 1.0
          slot_count: 18                  # stator slots (assumed, not in Table 2): cogging lcm(slots, 2p) per rev
          cogging_torque_nm: 0.0          # (G4) A_cog [N*m at the motor shaft], 0 = off
        type3:
          resistance_ohm: 1.6
          inductance_h: 0.0005
          rotor_inertia_kgm2: 2.1e-5
          ripple_fraction: 0.03
          current_limit_a: 6.5
          current_limit_enabled: true
          efficiency: 1.0
          slot_count: 18                  # stator slots (assumed, not in Table 2): cogging lcm(slots, 2p) per rev
          cogging_torque_nm: 0.0          # (G4) A_cog [N*m at the motor shaft], 0 = off
      joints:
        # friction: motor side [N*m, N*m*s/rad at the motor shaft], gear side [N*m, N*m*s/rad
        # at the joint]; asymmetry a: positive-direction levels x (1 + a), negative x (1 - a).
        # hall_edge_error: max edge-placement error, fraction of a sector (uniform, per edge).
        # current sensor: g |i| + offset + N(0, noise) -> ADC (bits over [0, full scale]); g =
        # current_gain_ratio (optional, default 1: exact).
        J1:
          motor_coulomb_nm: 0.02
          motor_viscous_nms: 1.0e-4
          gear_breakaway_nm: 11.5
          gear_coulomb_nm: 8.5
          stribeck_velocity_rad_s: 0.02
          gear_viscous_nms: 6.0
          asymmetry: 0.05
          hall_edge_error: 0.02
          current_offset_a: 0.03
          current_noise_a: 0.02
          adc_bits: 12
          adc_full_scale_a: 10.0
          # issue 13 effects, all off (sdfc_sim/README.md, "Effects beyond eq. (12)": ranges, sources)
          hall_phase_offset: 0.0              # joint zero vs the sectors, fraction of a sector [0, 1)
          load_friction_coeff: 0.0            # (H1) mu_L: Coulomb per N*m transmitted [-]
          wave_generator_ripple: 0.0          # (H2) A_wg: gear friction x (1 + A cos(2 theta_m + phi))
          wave_generator_phase_rad: 0.0       # (H2) phi_wg [rad]
          thermal_time_constant_s: 600.0      # (H3) tau_th [s]
          thermal_resistance_k_per_w: 0.0     # (H3) R_th [K/W]
          friction_temperature_coeff_per_k: 0.0  # (H3) k_T: gear friction x exp(-k_T dT) [1/K]
          initial_temperature_rise_k: 0.0     # (H3) dT at reset [K]
          dynamic_friction: false             # (L1) LuGre instead of the static map
          lugre_stiffness_nm_per_rad: 10000.0 # (L1) sigma_0 [N*m/rad]
          lugre_damping_nms: 20.0             # (L1) sigma_1 [N*m*s/rad]
          cable_stiffness_nm_per_rad: 0.0     # (K1) k_c [N*m/rad]
          cable_neutral_rad: 0.0              # (K1) q_c [rad]
          cable_hysteresis_nm: 0.0            # (K1) H [N*m]
          cable_hysteresis_angle_rad: 0.02    # (K1) q_h [rad]
          link_mass_offset_kg: 0.0            # as built: mass added to the link [kg]
          link_com_offset_x_m: 0.0            # as built: centre-of-mass offset in the link frame [m]
          link_com_offset_y_m: 0.0
          link_com_offset_z_m: 0.0
          gear_stiffness_k1_nm_per_rad: 0.0   # (T1) K1, 0 = rigid gear [N*m/rad]
          gear_stiffness_k2_nm_per_rad: 0.0   # (T1) K2 [N*m/rad]
          gear_stiffness_k3_nm_per_rad: 0.0   # (T1) K3 [N*m/rad]
          gear_stiffness_t1_nm: 0.0           # (T1) T1 [N*m]
          gear_stiffness_t2_nm: 0.0           # (T1) T2 [N*m]
          gear_hysteresis_loss_rad: 0.0       # (T1) loop width at zero torque [rad]
          transmission_error_output_rad: 0.0  # (T1) A_1, once per output revolution [rad]
          transmission_error_output_phase_rad: 0.0
          transmission_error_wg_rad: 0.0      # (T1) A_2, twice per motor revolution [rad]
          transmission_error_wg_phase_rad: 0.0
        J2:
          motor_coulomb_nm: 0.02
          motor_viscous_nms: 1.0e-4
          gear_breakaway_nm: 5.5
          gear_coulomb_nm: 4.0
          stribeck_velocity_rad_s: 0.02
          gear_viscous_nms: 2.5
          asymmetry: -0.04
          hall_edge_error: 0.02
          current_offset_a: -0.02
          current_noise_a: 0.02
          adc_bits: 12
          adc_full_scale_a: 10.0
          # issue 13 effects, all off (sdfc_sim/README.md, "Effects beyond eq. (12)": ranges, sources)
          hall_phase_offset: 0.0              # joint zero vs the sectors, fraction of a sector [0, 1)
          load_friction_coeff: 0.0            # (H1) mu_L: Coulomb per N*m transmitted [-]
          wave_generator_ripple: 0.0          # (H2) A_wg: gear friction x (1 + A cos(2 theta_m + phi))
          wave_generator_phase_rad: 0.0       # (H2) phi_wg [rad]
          thermal_time_constant_s: 600.0      # (H3) tau_th [s]
          thermal_resistance_k_per_w: 0.0     # (H3) R_th [K/W]
          friction_temperature_coeff_per_k: 0.0  # (H3) k_T: gear friction x exp(-k_T dT) [1/K]
          initial_temperature_rise_k: 0.0     # (H3) dT at reset [K]
          dynamic_friction: false             # (L1) LuGre instead of the static map
          lugre_stiffness_nm_per_rad: 10000.0 # (L1) sigma_0 [N*m/rad]
          lugre_damping_nms: 20.0             # (L1) sigma_1 [N*m*s/rad]
          cable_stiffness_nm_per_rad: 0.0     # (K1) k_c [N*m/rad]
          cable_neutral_rad: 0.0              # (K1) q_c [rad]
          cable_hysteresis_nm: 0.0            # (K1) H [N*m]
          cable_hysteresis_angle_rad: 0.02    # (K1) q_h [rad]
          link_mass_offset_kg: 0.0            # as built: mass added to the link [kg]
          link_com_offset_x_m: 0.0            # as built: centre-of-mass offset in the link frame [m]
          link_com_offset_y_m: 0.0
          link_com_offset_z_m: 0.0
          gear_stiffness_k1_nm_per_rad: 0.0   # (T1) K1, 0 = rigid gear [N*m/rad]
          gear_stiffness_k2_nm_per_rad: 0.0   # (T1) K2 [N*m/rad]
          gear_stiffness_k3_nm_per_rad: 0.0   # (T1) K3 [N*m/rad]
          gear_stiffness_t1_nm: 0.0           # (T1) T1 [N*m]
          gear_stiffness_t2_nm: 0.0           # (T1) T2 [N*m]
          gear_hysteresis_loss_rad: 0.0       # (T1) loop width at zero torque [rad]
          transmission_error_output_rad: 0.0  # (T1) A_1, once per output revolution [rad]
          transmission_error_output_phase_rad: 0.0
          transmission_error_wg_rad: 0.0      # (T1) A_2, twice per motor revolution [rad]
          transmission_error_wg_phase_rad: 0.0
        J3:
          motor_coulomb_nm: 0.02
          motor_viscous_nms: 1.0e-4
          gear_breakaway_nm: 15.0
          gear_coulomb_nm: 11.5
          stribeck_velocity_rad_s: 0.02
          gear_viscous_nms: 8.0
          asymmetry: 0.06
          hall_edge_error: 0.02
          current_offset_a: 0.02
          current_noise_a: 0.02
          adc_bits: 12
          adc_full_scale_a: 10.0
          # issue 13 effects, all off (sdfc_sim/README.md, "Effects beyond eq. (12)": ranges, sources)
          hall_phase_offset: 0.0              # joint zero vs the sectors, fraction of a sector [0, 1)
          load_friction_coeff: 0.0            # (H1) mu_L: Coulomb per N*m transmitted [-]
          wave_generator_ripple: 0.0          # (H2) A_wg: gear friction x (1 + A cos(2 theta_m + phi))
          wave_generator_phase_rad: 0.0       # (H2) phi_wg [rad]
          thermal_time_constant_s: 600.0      # (H3) tau_th [s]
          thermal_resistance_k_per_w: 0.0     # (H3) R_th [K/W]
          friction_temperature_coeff_per_k: 0.0  # (H3) k_T: gear friction x exp(-k_T dT) [1/K]
          initial_temperature_rise_k: 0.0     # (H3) dT at reset [K]
          dynamic_friction: false             # (L1) LuGre instead of the static map
          lugre_stiffness_nm_per_rad: 10000.0 # (L1) sigma_0 [N*m/rad]
          lugre_damping_nms: 20.0             # (L1) sigma_1 [N*m*s/rad]
          cable_stiffness_nm_per_rad: 0.0     # (K1) k_c [N*m/rad]
          cable_neutral_rad: 0.0              # (K1) q_c [rad]
          cable_hysteresis_nm: 0.0            # (K1) H [N*m]
          cable_hysteresis_angle_rad: 0.02    # (K1) q_h [rad]
          link_mass_offset_kg: 0.0            # as built: mass added to the link [kg]
          link_com_offset_x_m: 0.0            # as built: centre-of-mass offset in the link frame [m]
          link_com_offset_y_m: 0.0
          link_com_offset_z_m: 0.0
          gear_stiffness_k1_nm_per_rad: 0.0   # (T1) K1, 0 = rigid gear [N*m/rad]
          gear_stiffness_k2_nm_per_rad: 0.0   # (T1) K2 [N*m/rad]
          gear_stiffness_k3_nm_per_rad: 0.0   # (T1) K3 [N*m/rad]
          gear_stiffness_t1_nm: 0.0           # (T1) T1 [N*m]
          gear_stiffness_t2_nm: 0.0           # (T1) T2 [N*m]
          gear_hysteresis_loss_rad: 0.0       # (T1) loop width at zero torque [rad]
          transmission_error_output_rad: 0.0  # (T1) A_1, once per output revolution [rad]
          transmission_error_output_phase_rad: 0.0
          transmission_error_wg_rad: 0.0      # (T1) A_2, twice per motor revolution [rad]
          transmission_error_wg_phase_rad: 0.0
        J4:
          motor_coulomb_nm: 0.02
          motor_viscous_nms: 1.0e-4
          gear_breakaway_nm: 12.0
          gear_coulomb_nm: 9.0
          stribeck_velocity_rad_s: 0.02
          gear_viscous_nms: 5.5
          asymmetry: -0.05
          hall_edge_error: 0.02
          current_offset_a: 0.025
          current_noise_a: 0.02
          adc_bits: 12
          adc_full_scale_a: 10.0
          # issue 13 effects, all off (sdfc_sim/README.md, "Effects beyond eq. (12)": ranges, sources)
          hall_phase_offset: 0.0              # joint zero vs the sectors, fraction of a sector [0, 1)
          load_friction_coeff: 0.0            # (H1) mu_L: Coulomb per N*m transmitted [-]
          wave_generator_ripple: 0.0          # (H2) A_wg: gear friction x (1 + A cos(2 theta_m + phi))
          wave_generator_phase_rad: 0.0       # (H2) phi_wg [rad]
          thermal_time_constant_s: 600.0      # (H3) tau_th [s]
          thermal_resistance_k_per_w: 0.0     # (H3) R_th [K/W]
          friction_temperature_coeff_per_k: 0.0  # (H3) k_T: gear friction x exp(-k_T dT) [1/K]
          initial_temperature_rise_k: 0.0     # (H3) dT at reset [K]
          dynamic_friction: false             # (L1) LuGre instead of the static map
          lugre_stiffness_nm_per_rad: 10000.0 # (L1) sigma_0 [N*m/rad]
          lugre_damping_nms: 20.0             # (L1) sigma_1 [N*m*s/rad]
          cable_stiffness_nm_per_rad: 0.0     # (K1) k_c [N*m/rad]
          cable_neutral_rad: 0.0              # (K1) q_c [rad]
          cable_hysteresis_nm: 0.0            # (K1) H [N*m]
          cable_hysteresis_angle_rad: 0.02    # (K1) q_h [rad]
          link_mass_offset_kg: 0.0            # as built: mass added to the link [kg]
          link_com_offset_x_m: 0.0            # as built: centre-of-mass offset in the link frame [m]
          link_com_offset_y_m: 0.0
          link_com_offset_z_m: 0.0
          gear_stiffness_k1_nm_per_rad: 0.0   # (T1) K1, 0 = rigid gear [N*m/rad]
          gear_stiffness_k2_nm_per_rad: 0.0   # (T1) K2 [N*m/rad]
          gear_stiffness_k3_nm_per_rad: 0.0   # (T1) K3 [N*m/rad]
          gear_stiffness_t1_nm: 0.0           # (T1) T1 [N*m]
          gear_stiffness_t2_nm: 0.0           # (T1) T2 [N*m]
          gear_hysteresis_loss_rad: 0.0       # (T1) loop width at zero torque [rad]
          transmission_error_output_rad: 0.0  # (T1) A_1, once per output revolution [rad]
          transmission_error_output_phase_rad: 0.0
          transmission_error_wg_rad: 0.0      # (T1) A_2, twice per motor revolution [rad]
          transmission_error_wg_phase_rad: 0.0
        J5:
          motor_coulomb_nm: 0.004
          motor_viscous_nms: 1.5e-5
          gear_breakaway_nm: 1.3
          gear_coulomb_nm: 0.95
          stribeck_velocity_rad_s: 0.03
          gear_viscous_nms: 0.2
          asymmetry: 0.04
          hall_edge_error: 0.02
          current_offset_a: -0.015
          current_noise_a: 0.015
          adc_bits: 12
          adc_full_scale_a: 10.0
          # issue 13 effects, all off (sdfc_sim/README.md, "Effects beyond eq. (12)": ranges, sources)
          hall_phase_offset: 0.0              # joint zero vs the sectors, fraction of a sector [0, 1)
          load_friction_coeff: 0.0            # (H1) mu_L: Coulomb per N*m transmitted [-]
          wave_generator_ripple: 0.0          # (H2) A_wg: gear friction x (1 + A cos(2 theta_m + phi))
          wave_generator_phase_rad: 0.0       # (H2) phi_wg [rad]
          thermal_time_constant_s: 600.0      # (H3) tau_th [s]
          thermal_resistance_k_per_w: 0.0     # (H3) R_th [K/W]
          friction_temperature_coeff_per_k: 0.0  # (H3) k_T: gear friction x exp(-k_T dT) [1/K]
          initial_temperature_rise_k: 0.0     # (H3) dT at reset [K]
          dynamic_friction: false             # (L1) LuGre instead of the static map
          lugre_stiffness_nm_per_rad: 10000.0 # (L1) sigma_0 [N*m/rad]
          lugre_damping_nms: 20.0             # (L1) sigma_1 [N*m*s/rad]
          cable_stiffness_nm_per_rad: 0.0     # (K1) k_c [N*m/rad]
          cable_neutral_rad: 0.0              # (K1) q_c [rad]
          cable_hysteresis_nm: 0.0            # (K1) H [N*m]
          cable_hysteresis_angle_rad: 0.02    # (K1) q_h [rad]
          link_mass_offset_kg: 0.0            # as built: mass added to the link [kg]
          link_com_offset_x_m: 0.0            # as built: centre-of-mass offset in the link frame [m]
          link_com_offset_y_m: 0.0
          link_com_offset_z_m: 0.0
          gear_stiffness_k1_nm_per_rad: 0.0   # (T1) K1, 0 = rigid gear [N*m/rad]
          gear_stiffness_k2_nm_per_rad: 0.0   # (T1) K2 [N*m/rad]
          gear_stiffness_k3_nm_per_rad: 0.0   # (T1) K3 [N*m/rad]
          gear_stiffness_t1_nm: 0.0           # (T1) T1 [N*m]
          gear_stiffness_t2_nm: 0.0           # (T1) T2 [N*m]
          gear_hysteresis_loss_rad: 0.0       # (T1) loop width at zero torque [rad]
          transmission_error_output_rad: 0.0  # (T1) A_1, once per output revolution [rad]
          transmission_error_output_phase_rad: 0.0
          transmission_error_wg_rad: 0.0      # (T1) A_2, twice per motor revolution [rad]
          transmission_error_wg_phase_rad: 0.0
        J6:
          motor_coulomb_nm: 0.004
          motor_viscous_nms: 1.5e-5
          gear_breakaway_nm: 3.2
          gear_coulomb_nm: 2.4
          stribeck_velocity_rad_s: 0.03
          gear_viscous_nms: 1.0
          asymmetry: -0.06
          hall_edge_error: 0.02
          current_offset_a: 0.01
          current_noise_a: 0.015
          adc_bits: 12
          adc_full_scale_a: 10.0
          # issue 13 effects, all off (sdfc_sim/README.md, "Effects beyond eq. (12)": ranges, sources)
          hall_phase_offset: 0.0              # joint zero vs the sectors, fraction of a sector [0, 1)
          load_friction_coeff: 0.0            # (H1) mu_L: Coulomb per N*m transmitted [-]
          wave_generator_ripple: 0.0          # (H2) A_wg: gear friction x (1 + A cos(2 theta_m + phi))
          wave_generator_phase_rad: 0.0       # (H2) phi_wg [rad]
          thermal_time_constant_s: 600.0      # (H3) tau_th [s]
          thermal_resistance_k_per_w: 0.0     # (H3) R_th [K/W]
          friction_temperature_coeff_per_k: 0.0  # (H3) k_T: gear friction x exp(-k_T dT) [1/K]
          initial_temperature_rise_k: 0.0     # (H3) dT at reset [K]
          dynamic_friction: false             # (L1) LuGre instead of the static map
          lugre_stiffness_nm_per_rad: 10000.0 # (L1) sigma_0 [N*m/rad]
          lugre_damping_nms: 20.0             # (L1) sigma_1 [N*m*s/rad]
          cable_stiffness_nm_per_rad: 0.0     # (K1) k_c [N*m/rad]
          cable_neutral_rad: 0.0              # (K1) q_c [rad]
          cable_hysteresis_nm: 0.0            # (K1) H [N*m]
          cable_hysteresis_angle_rad: 0.02    # (K1) q_h [rad]
          link_mass_offset_kg: 0.0            # as built: mass added to the link [kg]
          link_com_offset_x_m: 0.0            # as built: centre-of-mass offset in the link frame [m]
          link_com_offset_y_m: 0.0
          link_com_offset_z_m: 0.0
          gear_stiffness_k1_nm_per_rad: 0.0   # (T1) K1, 0 = rigid gear [N*m/rad]
          gear_stiffness_k2_nm_per_rad: 0.0   # (T1) K2 [N*m/rad]
          gear_stiffness_k3_nm_per_rad: 0.0   # (T1) K3 [N*m/rad]
          gear_stiffness_t1_nm: 0.0           # (T1) T1 [N*m]
          gear_stiffness_t2_nm: 0.0           # (T1) T2 [N*m]
          gear_hysteresis_loss_rad: 0.0       # (T1) loop width at zero torque [rad]
          transmission_error_output_rad: 0.0  # (T1) A_1, once per output revolution [rad]
          transmission_error_output_phase_rad: 0.0
          transmission_error_wg_rad: 0.0      # (T1) A_2, twice per motor revolution [rad]
          transmission_error_wg_phase_rad: 0.0
        J7:
          motor_coulomb_nm: 0.004
          motor_viscous_nms: 1.5e-5
          gear_breakaway_nm: 2.4
          gear_coulomb_nm: 1.8
          stribeck_velocity_rad_s: 0.03
          gear_viscous_nms: 0.3
          asymmetry: 0.05
          hall_edge_error: 0.02
          current_offset_a: 0.02
          current_noise_a: 0.015
          adc_bits: 12
          adc_full_scale_a: 10.0
          # issue 13 effects, all off (sdfc_sim/README.md, "Effects beyond eq. (12)": ranges, sources)
          hall_phase_offset: 0.0              # joint zero vs the sectors, fraction of a sector [0, 1)
          load_friction_coeff: 0.0            # (H1) mu_L: Coulomb per N*m transmitted [-]
          wave_generator_ripple: 0.0          # (H2) A_wg: gear friction x (1 + A cos(2 theta_m + phi))
          wave_generator_phase_rad: 0.0       # (H2) phi_wg [rad]
          thermal_time_constant_s: 600.0      # (H3) tau_th [s]
          thermal_resistance_k_per_w: 0.0     # (H3) R_th [K/W]
          friction_temperature_coeff_per_k: 0.0  # (H3) k_T: gear friction x exp(-k_T dT) [1/K]
          initial_temperature_rise_k: 0.0     # (H3) dT at reset [K]
          dynamic_friction: false             # (L1) LuGre instead of the static map
          lugre_stiffness_nm_per_rad: 10000.0 # (L1) sigma_0 [N*m/rad]
          lugre_damping_nms: 20.0             # (L1) sigma_1 [N*m*s/rad]
          cable_stiffness_nm_per_rad: 0.0     # (K1) k_c [N*m/rad]
          cable_neutral_rad: 0.0              # (K1) q_c [rad]
          cable_hysteresis_nm: 0.0            # (K1) H [N*m]
          cable_hysteresis_angle_rad: 0.02    # (K1) q_h [rad]
          link_mass_offset_kg: 0.0            # as built: mass added to the link [kg]
          link_com_offset_x_m: 0.0            # as built: centre-of-mass offset in the link frame [m]
          link_com_offset_y_m: 0.0
          link_com_offset_z_m: 0.0
          gear_stiffness_k1_nm_per_rad: 0.0   # (T1) K1, 0 = rigid gear [N*m/rad]
          gear_stiffness_k2_nm_per_rad: 0.0   # (T1) K2 [N*m/rad]
          gear_stiffness_k3_nm_per_rad: 0.0   # (T1) K3 [N*m/rad]
          gear_stiffness_t1_nm: 0.0           # (T1) T1 [N*m]
          gear_stiffness_t2_nm: 0.0           # (T1) T2 [N*m]
          gear_hysteresis_loss_rad: 0.0       # (T1) loop width at zero torque [rad]
          transmission_error_output_rad: 0.0  # (T1) A_1, once per output revolution [rad]
          transmission_error_output_phase_rad: 0.0
          transmission_error_wg_rad: 0.0      # (T1) A_2, twice per motor revolution [rad]
          transmission_error_wg_phase_rad: 0.0
