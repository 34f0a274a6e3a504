# The harmonic drives' torsional stiffness as a datasheet gives it: one number per joint [N*m/rad,
# at the joint]. Used only by the deflection compensation extension (`sdfc tune
# --deflection-compensation` writes it into the gains file as gear_stiffness_nm_per_rad; the
# firmware then moves the position command by the wind-up k_t r k_g G_k / K that the gravity current
# causes, which the Hall sensors on the motor cannot see). The paper has no such term.
#
# Source: the catalogue-order three-segment stiffness curves of the gear sizes (K1 to T1, K2 to T2,
# K3 above; the same curves sdfc_sim/config/plants/twin_v1.yaml (T1) gives its gears), reduced to one
# number by one rule: the secant of the curve from 0 to T2, the top of the middle segment (a gear's
# working torque): K = T2 / (T1/K1 + (T2 - T1)/K2).
#   size 25 (J1-J4): K1 2.5e4, K2 3.4e4 N*m/rad, T1 14, T2 48 N*m -> 48 / (5.6e-4 + 1.0e-3) = 3.08e4
#   J5, J7:          K1 2.9e3, K2 3.7e3 N*m/rad, T1 2.0, T2 6.9 N*m -> 6.9 / (6.90e-4 + 1.32e-3) = 3.43e3
#   J6:              K1 6.7e3, K2 1.1e4 N*m/rad, T1 3.9, T2 12 N*m  -> 12 / (5.82e-4 + 7.36e-4) = 9.10e3
# Not the plant's law: the plant deflects on the whole curve with hysteresis, and each arm of the
# family (src/sdfc/plant/family.py, GEAR_STIFFNESS) has its own gears, within +-20 % of the catalogue.
# Under the URDF's largest gravity torques (J2 32.5, J3 / J4 9.0, J5 0.9, J6 0.74 N*m) the catalogue
# curve winds up 5 % (J2), 23 % (J3, J4), 18 % (J5) and 36 % (J6) more than this number predicts.
gear_stiffness_nm_per_rad:
  J1: 30800.0
  J2: 30800.0
  J3: 30800.0
  J4: 30800.0
  J5: 3430.0
  J6: 9100.0
  J7: 3430.0
