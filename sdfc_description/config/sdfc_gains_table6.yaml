# Table 6 of the paper: SDFC compensation gains as printed, in the paper's driver units.
# The paper does not state the units. Our reading (it reproduces Table 9's J1 mean current of
# 1.67 A from k_v0 + k_v * mean|qd| = 0.145 A + 40 * 40 deg/s = 1.745 A):
#   current in mA; qd in deg/s; qdd in rad/s^2; M_k and G_k enter as the normalised integer / 100.
# sdfc.description.gains_from_table6() converts these to the SI gains the firmware uses
# (see sdfc_gains.yaml for the layout and units). They are initial values for tuning only.
units_note: "paper driver units (not stated in the paper); see comment above"
gains:
  J1: {k_g: 0, k_v: 40, k_v0: 145, k_a: 200, k_a0: 50}
  J2: {k_g: -1250, k_v: 40, k_v0: 180, k_a: 150, k_a0: 100}
  J3: {k_g: -230, k_v: 50, k_v0: 220, k_a: 150, k_a0: 67}
  J4: {k_g: -230, k_v: 50, k_v0: 200, k_a: 100, k_a0: 100}
  J5: {k_g: -120, k_v: 10, k_v0: 100, k_a: 10, k_a0: 20}
  J6: {k_g: -50, k_v: 35, k_v0: 80, k_a: 40, k_a0: 50}
  J7: {k_g: 0, k_v: 30, k_v0: 160, k_a: 0, k_a0: 30}
