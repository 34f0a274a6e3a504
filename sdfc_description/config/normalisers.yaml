# Table 5 of the paper: maximum dynamic inertia M_k [kg*m^2] and gravity torque G_k [kg*m]
# over each joint's work range, and the proportional coefficients P_M, P_G (section 4.1) that
# map them to integers in [-100, 100]: M_k_norm = clip(round(P_M * M_k), -100, 100).
# P = 100 / max; J1 has no gravity torque (vertical axis), J7 none of either (no load).
# Note G_k here is "kg*m" as printed: eq. (8) with g as a unit vector's magnitude left out,
# i.e. G_k[kg*m] * 9.80665 m/s^2 = gravity torque [N*m]. See sdfc_description/README.md.
normalisers:
  J1: {M_k_max: 1.3790, P_M: 72.52, G_k_max: 0.0, P_G: 0.0}
  J2: {M_k_max: 1.3795, P_M: 72.50, G_k_max: 3.3165, P_G: 30.15}
  J3: {M_k_max: 0.2377, P_M: 420.70, G_k_max: 0.9175, P_G: 108.99}
  J4: {M_k_max: 0.2382, P_M: 419.64, G_k_max: 0.9175, P_G: 108.99}
  J5: {M_k_max: 0.0081, P_M: 12345.68, G_k_max: 0.1090, P_G: 917.43}
  J6: {M_k_max: 0.0054, P_M: 18518.52, G_k_max: 0.0758, P_G: 1319.26}
  J7: {M_k_max: 0.0, P_M: 0.0, G_k_max: 0.0, P_G: 0.0}
