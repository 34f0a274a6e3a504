# Table 2 of the paper: specification of the three BLDC joint module types.
# Units: mass kg, voltage V, speed rpm (motor side), current A, torque N*m (motor side),
# torque constant N*m/A, resolution Hall edges per motor revolution, max joint speed deg/s.
# min_joint_resolution_deg is derived (360 / (edges_per_rev * gear_ratio)) and checked by tests
# against the printed value; it is kept here only as the paper's printed figure.
motor_types:
  type1:
    joints: [J1, J2, J3, J4]
    weight_kg: 1.050
    voltage_v: 24.0
    rated_speed_rpm: 1000.0
    rated_current_a: 3.6
    rated_torque_nm: 0.6
    torque_constant_nm_per_a: 0.16
    pole_pairs: 4
    hall_edges_per_rev: 24
    gear_ratio: 80
    min_joint_resolution_deg: 0.1875
    max_joint_speed_deg_s: 75.0
  type2:
    joints: [J5, J7]
    weight_kg: 0.150
    voltage_v: 24.0
    rated_speed_rpm: 4840.0
    rated_current_a: 3.26
    rated_torque_nm: 0.13
    torque_constant_nm_per_a: 0.037
    pole_pairs: 8
    hall_edges_per_rev: 48
    gear_ratio: 50
    min_joint_resolution_deg: 0.15
    max_joint_speed_deg_s: 576.0
  type3:
    joints: [J6]
    weight_kg: 0.150
    voltage_v: 24.0
    rated_speed_rpm: 4840.0
    rated_current_a: 3.26
    rated_torque_nm: 0.13
    torque_constant_nm_per_a: 0.037
    pole_pairs: 8
    hall_edges_per_rev: 48
    gear_ratio: 120
    min_joint_resolution_deg: 0.0625
    max_joint_speed_deg_s: 242.0
