# twin_v1: twin_v0 (the first twin, its header below) with the harmonic drives' torsional
# compliance and transmission error (T1) on every joint, a plant file (`--plant FILE`).
#
# (T1) values: a cup-type harmonic drive of the size each joint's rated torque needs, at the order
# of magnitude of CSF/SHF catalogue values (our reading of typical values, within about +-30 %; the
# paper names only a Taiwanese harmonic drive at 400 USD): J1-J4 (ratio 80, type 1 motor: 0.58 N*m x
# 80 = 46 N*m rated) size 25; J6 (ratio 120, 14 N*m) size 17; J5, J7 (ratio 50, 6 N*m) size 14.
#   size 25: T1 14, T2 48 N*m; K1 2.5e4, K2 3.4e4, K3 4.4e4 N*m/rad; hysteresis loss 1 arcmin;
#            transmission accuracy 1 arcmin peak to peak (A_1 0.5 arcmin, A_2 0.15 arcmin)
#   size 17: T1 3.9, T2 12 N*m; K1 6.7e3, K2 1.1e4, K3 1.2e4; loss 1 arcmin; accuracy 1.5 arcmin
#   size 14: T1 2.0, T2 6.9 N*m; K1 2.9e3, K2 3.7e3, K3 4.7e3 (ratio 50: softer); loss 2 arcmin; accuracy 2 arcmin
# Under the arm's own weight (P3, arm horizontal) J2 winds up 1.1 mrad (0.063 deg) and J4 0.36 mrad:
# a link-side error of the accuracy targets' order that the Hall sensors on the motor cannot see.
# The phases are fixed arbitrary draws (how each gear was assembled).
#
# --- twin_v0's header ---
# twin_v0: the first twin of the paper's arm, a plant file (`--plant FILE`, sim_node `plant_file`).
#
# sim.yaml with the issue 13 effects switched on, each at a value inside the range that
# sdfc_sim/README.md ("Effects beyond eq. (12)") documents, and each with its reason. Not yet
# fitted to the paper's measurements (issue 13 item 3): these are first physical guesses, so
# that held-out figures (issue 14) have an arm the compensator was not written beside.
# Values not named here are sim.yaml's. Validated like sim.yaml (PlantParams.load(overrides=...)).
sim_node:
  ros__parameters:
    plant:
      # the arm as built: masses +-8 % (cabling, fasteners, electronics the CAD model lacks;
      # README range 5-10 %), centres of mass +-5 mm per axis (the README's value), one fixed
      # arm instance drawn from seed 14 (independent of the noise seed)
      link_mass_tolerance: 0.08
      link_com_tolerance_m: 0.005
      as_built_seed: 14
      motor_types:
        # (G4) cogging at 2 % of rated torque (README range 1-5 %): type 1 rated 0.58 N*m
        # (k_t 0.16 x 3.6 A) -> 0.012; types 2/3 rated 0.12 N*m (0.037 x 3.26 A) -> 0.0024
        type1:
          cogging_torque_nm: 0.012
        type2:
          cogging_torque_nm: 0.0024
        type3:
          cogging_torque_nm: 0.0024
      joints:
        J1:
          gear_stiffness_k1_nm_per_rad: 25000.0  # (T1) size 25: catalogue-order three-segment stiffness
          gear_stiffness_k2_nm_per_rad: 34000.0
          gear_stiffness_k3_nm_per_rad: 44000.0
          gear_stiffness_t1_nm: 14.0
          gear_stiffness_t2_nm: 48.0
          gear_hysteresis_loss_rad: 2.9089e-04  # (T1) 1 arcmin
          transmission_error_output_rad: 1.4544e-04  # (T1) A_1: half the transmission accuracy (peak to peak), once per output revolution
          transmission_error_output_phase_rad: 0.9
          transmission_error_wg_rad: 4.3633e-05  # (T1) A_2: 15 % of the accuracy at twice the motor revolution
          transmission_error_wg_phase_rad: 4.0
          load_friction_coeff: 0.08             # (H1) mu_L, lower half of 0.05-0.2: a size-20/25 CSF gear loses ~8 % of the transmitted torque beyond its no-load loss
          wave_generator_ripple: 0.05           # (H2) A_wg, 5 % at 2x the motor revolution (range 0.02-0.15)
          wave_generator_phase_rad: 0.7          # (H2) phi_wg: where the wave generator sits to the motor zero, arbitrary per joint
          friction_temperature_coeff_per_k: 0.01     # (H3) k_T, mid of 0.005-0.02 /K: a 20 K warm-up lowers gear friction ~18 %
          thermal_resistance_k_per_w: 1.5       # (H3) R_th, mid of 0.5-3 K/W
          thermal_time_constant_s: 900.0        # (H3) tau_th, minutes (range 300-1800 s); the small joints 600 s (less mass)
          initial_temperature_rise_k: 0.0       # (H3) a cold arm at tick 0: every run starts its warm-up from ambient
          dynamic_friction: true                # (L1) LuGre on: pre-sliding, hysteresis and frictional lag, which a static map of speed shaped like the compensator cannot give
          lugre_stiffness_nm_per_rad: 2.0e+04    # (L1) sigma_0 in 1e4-3e4 (the catalogues K1 of sizes 20-25), below the 1 ms stability limits (6.4e4 J1-J4, 1.3e4 J5/J7, 7.5e4 J6)
          lugre_damping_nms: 30.0                # (L1) sigma_1 ~ 0.2 x 2 sqrt(sigma_0 J): about 30 (J1-J4, J6), 8 (J5, J7); limits 128 / 26 / 151
          hall_phase_offset: 0.37                # Hall sectors at an arbitrary phase to the joint zero (magnet mounting), uniform in [0, 1): fixed draws
          cable_stiffness_nm_per_rad: 2.0        # (K1) harness across the base joints, k_c in 0.5-5 N*m/rad; J2 stiffer (the harness bends over the shoulder)
          cable_neutral_rad: 0.0                 # (K1) relaxed at home (all zero)
          cable_hysteresis_nm: 0.3               # (K1) H in 0.1-1 N*m: slip friction of the harness in its guides
          cable_hysteresis_angle_rad: 0.05      # (K1) q_h: the hysteresis builds up over ~3 deg of travel
        J2:
          gear_stiffness_k1_nm_per_rad: 25000.0
          gear_stiffness_k2_nm_per_rad: 34000.0
          gear_stiffness_k3_nm_per_rad: 44000.0
          gear_stiffness_t1_nm: 14.0
          gear_stiffness_t2_nm: 48.0
          gear_hysteresis_loss_rad: 2.9089e-04
          transmission_error_output_rad: 1.4544e-04
          transmission_error_output_phase_rad: 2.6
          transmission_error_wg_rad: 4.3633e-05
          transmission_error_wg_phase_rad: 0.4
          load_friction_coeff: 0.08
          wave_generator_ripple: 0.05
          wave_generator_phase_rad: 2.1
          friction_temperature_coeff_per_k: 0.01
          thermal_resistance_k_per_w: 1.5
          thermal_time_constant_s: 900.0
          initial_temperature_rise_k: 0.0
          dynamic_friction: true
          lugre_stiffness_nm_per_rad: 2.0e+04
          lugre_damping_nms: 30.0
          hall_phase_offset: 0.81
          cable_stiffness_nm_per_rad: 3.0        # (K1) J2: the harness bends over the shoulder
          cable_neutral_rad: 0.0
          cable_hysteresis_nm: 0.5
          cable_hysteresis_angle_rad: 0.05
        J3:
          gear_stiffness_k1_nm_per_rad: 25000.0
          gear_stiffness_k2_nm_per_rad: 34000.0
          gear_stiffness_k3_nm_per_rad: 44000.0
          gear_stiffness_t1_nm: 14.0
          gear_stiffness_t2_nm: 48.0
          gear_hysteresis_loss_rad: 2.9089e-04
          transmission_error_output_rad: 1.4544e-04
          transmission_error_output_phase_rad: 5.1
          transmission_error_wg_rad: 4.3633e-05
          transmission_error_wg_phase_rad: 2.2
          load_friction_coeff: 0.08
          wave_generator_ripple: 0.05
          wave_generator_phase_rad: 4.0
          friction_temperature_coeff_per_k: 0.01
          thermal_resistance_k_per_w: 1.5
          thermal_time_constant_s: 900.0
          initial_temperature_rise_k: 0.0
          dynamic_friction: true
          lugre_stiffness_nm_per_rad: 2.0e+04
          lugre_damping_nms: 30.0
          hall_phase_offset: 0.12
        J4:
          gear_stiffness_k1_nm_per_rad: 25000.0
          gear_stiffness_k2_nm_per_rad: 34000.0
          gear_stiffness_k3_nm_per_rad: 44000.0
          gear_stiffness_t1_nm: 14.0
          gear_stiffness_t2_nm: 48.0
          gear_hysteresis_loss_rad: 2.9089e-04
          transmission_error_output_rad: 1.4544e-04
          transmission_error_output_phase_rad: 1.7
          transmission_error_wg_rad: 4.3633e-05
          transmission_error_wg_phase_rad: 5.5
          load_friction_coeff: 0.08
          wave_generator_ripple: 0.05
          wave_generator_phase_rad: 5.3
          friction_temperature_coeff_per_k: 0.01
          thermal_resistance_k_per_w: 1.5
          thermal_time_constant_s: 900.0
          initial_temperature_rise_k: 0.0
          dynamic_friction: true
          lugre_stiffness_nm_per_rad: 2.0e+04
          lugre_damping_nms: 30.0
          hall_phase_offset: 0.64
        J5:
          gear_stiffness_k1_nm_per_rad: 2900.0
          gear_stiffness_k2_nm_per_rad: 3700.0
          gear_stiffness_k3_nm_per_rad: 4700.0
          gear_stiffness_t1_nm: 2.0
          gear_stiffness_t2_nm: 6.9
          gear_hysteresis_loss_rad: 5.8178e-04
          transmission_error_output_rad: 2.9089e-04
          transmission_error_output_phase_rad: 3.3
          transmission_error_wg_rad: 8.7266e-05
          transmission_error_wg_phase_rad: 1.3
          load_friction_coeff: 0.06             # (H1) small gears: a little less than J1-J4
          wave_generator_ripple: 0.05
          wave_generator_phase_rad: 1.4
          friction_temperature_coeff_per_k: 0.01
          thermal_resistance_k_per_w: 1.5
          thermal_time_constant_s: 600.0
          initial_temperature_rise_k: 0.0
          dynamic_friction: true
          lugre_stiffness_nm_per_rad: 1.0e+04
          lugre_damping_nms: 8.0
          hall_phase_offset: 0.29
        J6:
          gear_stiffness_k1_nm_per_rad: 6700.0
          gear_stiffness_k2_nm_per_rad: 11000.0
          gear_stiffness_k3_nm_per_rad: 12000.0
          gear_stiffness_t1_nm: 3.9
          gear_stiffness_t2_nm: 12.0
          gear_hysteresis_loss_rad: 2.9089e-04
          transmission_error_output_rad: 2.1817e-04
          transmission_error_output_phase_rad: 4.6
          transmission_error_wg_rad: 6.5450e-05
          transmission_error_wg_phase_rad: 3.0
          load_friction_coeff: 0.06
          wave_generator_ripple: 0.05
          wave_generator_phase_rad: 3.3
          friction_temperature_coeff_per_k: 0.01
          thermal_resistance_k_per_w: 1.5
          thermal_time_constant_s: 600.0
          initial_temperature_rise_k: 0.0
          dynamic_friction: true
          lugre_stiffness_nm_per_rad: 2.0e+04
          lugre_damping_nms: 30.0
          hall_phase_offset: 0.93
        J7:
          gear_stiffness_k1_nm_per_rad: 2900.0
          gear_stiffness_k2_nm_per_rad: 3700.0
          gear_stiffness_k3_nm_per_rad: 4700.0
          gear_stiffness_t1_nm: 2.0
          gear_stiffness_t2_nm: 6.9
          gear_hysteresis_loss_rad: 5.8178e-04
          transmission_error_output_rad: 2.9089e-04
          transmission_error_output_phase_rad: 0.2
          transmission_error_wg_rad: 8.7266e-05
          transmission_error_wg_phase_rad: 5.9
          load_friction_coeff: 0.06
          wave_generator_ripple: 0.05
          wave_generator_phase_rad: 0.2
          friction_temperature_coeff_per_k: 0.01
          thermal_resistance_k_per_w: 1.5
          thermal_time_constant_s: 600.0
          initial_temperature_rise_k: 0.0
          dynamic_friction: true
          lugre_stiffness_nm_per_rad: 1.0e+04
          lugre_damping_nms: 8.0
          hall_phase_offset: 0.55
