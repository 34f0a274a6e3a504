# twin_v2: sdfc_sim/config/plants/twin_v1.yaml (sha256 bccc283e3f9c0b218803b206adb153bef3281dd519d6f324cdcf8c77c3f574cf) with its gear friction levels fitted to the paper's Table 9
# total currents by `sdfc twin fit` (src/sdfc/twin_fit.py: the procedure; fit.json: every iterate).
# Fields scaled per joint by s_j: gear_breakaway_nm, gear_coulomb_nm, gear_viscous_nms; bounds [0.5, 2.5]; the paper's system (sdfc-paper, gains <fit folder>/gains/round-2.yaml), experiment 3, seed 0, round 3 of 3.
#   J1: s 1.1437, total current 1.627 A against the paper's 1.67 A (-2.6 %)
#   J2: s 1 (the base level): not fitted, at the bound s 2.5 the current was still -46.6 % off the paper's 1.51 A
#   J3: s 1.4618, total current 2.381 A against the paper's 2.32 A (+2.6 %)
#   J4: s 2.1410, total current 1.909 A against the paper's 1.88 A (+1.6 %)
#   J5: s 1.2844, total current 0.911 A against the paper's 0.91 A (+0.1 %)
#   J6: s 1.7152, total current 1.222 A against the paper's 1.07 A (+14.2 %)
#   J7: s 1.0000, total current 1.375 A against the paper's 1.41 A (-2.5 %)
# Every other value, and its reason: sdfc_sim/config/plants/twin_v1.yaml (its header and comments).
# A plant file (--plant FILE), validated like sim.yaml.
sim_node:
  ros__parameters:
    plant:
      link_mass_tolerance: 0.08
      link_com_tolerance_m: 0.005
      as_built_seed: 14
      motor_types:
        type1:
          cogging_torque_nm: 0.012
        type2:
          cogging_torque_nm: 0.0024
        type3:
          cogging_torque_nm: 0.0024
      joints:
        J1:
          gear_stiffness_k1_nm_per_rad: 25000.0
          gear_stiffness_k2_nm_per_rad: 34000.0
          gear_stiffness_k3_nm_per_rad: 44000.0
          gear_stiffness_t1_nm: 14.0
          gear_stiffness_t2_nm: 48.0
          gear_hysteresis_loss_rad: 0.00029089
          transmission_error_output_rad: 0.00014544
          transmission_error_output_phase_rad: 0.9
          transmission_error_wg_rad: 4.3633e-05
          transmission_error_wg_phase_rad: 4.0
          load_friction_coeff: 0.08
          wave_generator_ripple: 0.05
          wave_generator_phase_rad: 0.7
          friction_temperature_coeff_per_k: 0.01
          thermal_resistance_k_per_w: 1.5
          thermal_time_constant_s: 900.0
          initial_temperature_rise_k: 0.0
          dynamic_friction: true
          lugre_stiffness_nm_per_rad: 20000.0
          lugre_damping_nms: 30.0
          hall_phase_offset: 0.37
          cable_stiffness_nm_per_rad: 2.0
          cable_neutral_rad: 0.0
          cable_hysteresis_nm: 0.3
          cable_hysteresis_angle_rad: 0.05
          gear_breakaway_nm: 13.152183005826723
          gear_coulomb_nm: 9.721178743437143
          gear_viscous_nms: 6.86200852477916
        J2:
          gear_stiffness_k1_nm_per_rad: 25000.0
          gear_stiffness_k2_nm_per_rad: 34000.0
          gear_stiffness_k3_nm_per_rad: 44000.0
          gear_stiffness_t1_nm: 14.0
          gear_stiffness_t2_nm: 48.0
          gear_hysteresis_loss_rad: 0.00029089
          transmission_error_output_rad: 0.00014544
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
          lugre_stiffness_nm_per_rad: 20000.0
          lugre_damping_nms: 30.0
          hall_phase_offset: 0.81
          cable_stiffness_nm_per_rad: 3.0
          cable_neutral_rad: 0.0
          cable_hysteresis_nm: 0.5
          cable_hysteresis_angle_rad: 0.05
          gear_breakaway_nm: 5.5
          gear_coulomb_nm: 4.0
          gear_viscous_nms: 2.5
        J3:
          gear_stiffness_k1_nm_per_rad: 25000.0
          gear_stiffness_k2_nm_per_rad: 34000.0
          gear_stiffness_k3_nm_per_rad: 44000.0
          gear_stiffness_t1_nm: 14.0
          gear_stiffness_t2_nm: 48.0
          gear_hysteresis_loss_rad: 0.00029089
          transmission_error_output_rad: 0.00014544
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
          lugre_stiffness_nm_per_rad: 20000.0
          lugre_damping_nms: 30.0
          hall_phase_offset: 0.12
          gear_breakaway_nm: 21.927418688803698
          gear_coulomb_nm: 16.8110209947495
          gear_viscous_nms: 11.694623300695305
        J4:
          gear_stiffness_k1_nm_per_rad: 25000.0
          gear_stiffness_k2_nm_per_rad: 34000.0
          gear_stiffness_k3_nm_per_rad: 44000.0
          gear_stiffness_t1_nm: 14.0
          gear_stiffness_t2_nm: 48.0
          gear_hysteresis_loss_rad: 0.00029089
          transmission_error_output_rad: 0.00014544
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
          lugre_stiffness_nm_per_rad: 20000.0
          lugre_damping_nms: 30.0
          hall_phase_offset: 0.64
          gear_breakaway_nm: 25.692177225665823
          gear_coulomb_nm: 19.269132919249365
          gear_viscous_nms: 11.77558122843017
        J5:
          gear_stiffness_k1_nm_per_rad: 2900.0
          gear_stiffness_k2_nm_per_rad: 3700.0
          gear_stiffness_k3_nm_per_rad: 4700.0
          gear_stiffness_t1_nm: 2.0
          gear_stiffness_t2_nm: 6.9
          gear_hysteresis_loss_rad: 0.00058178
          transmission_error_output_rad: 0.00029089
          transmission_error_output_phase_rad: 3.3
          transmission_error_wg_rad: 8.7266e-05
          transmission_error_wg_phase_rad: 1.3
          load_friction_coeff: 0.06
          wave_generator_ripple: 0.05
          wave_generator_phase_rad: 1.4
          friction_temperature_coeff_per_k: 0.01
          thermal_resistance_k_per_w: 1.5
          thermal_time_constant_s: 600.0
          initial_temperature_rise_k: 0.0
          dynamic_friction: true
          lugre_stiffness_nm_per_rad: 10000.0
          lugre_damping_nms: 8.0
          hall_phase_offset: 0.29
          gear_breakaway_nm: 1.669779059456693
          gear_coulomb_nm: 1.220223158833737
          gear_viscous_nms: 0.25688908607026045
        J6:
          gear_stiffness_k1_nm_per_rad: 6700.0
          gear_stiffness_k2_nm_per_rad: 11000.0
          gear_stiffness_k3_nm_per_rad: 12000.0
          gear_stiffness_t1_nm: 3.9
          gear_stiffness_t2_nm: 12.0
          gear_hysteresis_loss_rad: 0.00029089
          transmission_error_output_rad: 0.00021817
          transmission_error_output_phase_rad: 4.6
          transmission_error_wg_rad: 6.545e-05
          transmission_error_wg_phase_rad: 3.0
          load_friction_coeff: 0.06
          wave_generator_ripple: 0.05
          wave_generator_phase_rad: 3.3
          friction_temperature_coeff_per_k: 0.01
          thermal_resistance_k_per_w: 1.5
          thermal_time_constant_s: 600.0
          initial_temperature_rise_k: 0.0
          dynamic_friction: true
          lugre_stiffness_nm_per_rad: 20000.0
          lugre_damping_nms: 30.0
          hall_phase_offset: 0.93
          gear_breakaway_nm: 5.488681901883024
          gear_coulomb_nm: 4.116511426412267
          gear_viscous_nms: 1.715213094338445
        J7:
          gear_stiffness_k1_nm_per_rad: 2900.0
          gear_stiffness_k2_nm_per_rad: 3700.0
          gear_stiffness_k3_nm_per_rad: 4700.0
          gear_stiffness_t1_nm: 2.0
          gear_stiffness_t2_nm: 6.9
          gear_hysteresis_loss_rad: 0.00058178
          transmission_error_output_rad: 0.00029089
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
          lugre_stiffness_nm_per_rad: 10000.0
          lugre_damping_nms: 8.0
          hall_phase_offset: 0.55
          gear_breakaway_nm: 2.4
          gear_coulomb_nm: 1.8
          gear_viscous_nms: 0.3
