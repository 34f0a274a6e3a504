# Table 8 of the paper: work ranges [deg] and the paper's measured results (for comparison in
# reports only; nothing computes from them). J5's range is printed "-90 .. -90", an evident
# typo: we use -90 .. 90, like its neighbours J3, J4 and J6 (same kind of wrist/roll axis).
# J2 is printed -30 .. 90, but the paper's own experiment-2 postures put J2 at -30, -60 and -90
# (P1-P4), outside that range. J2's axis is -Y (Table 3), so we read the printed range as given
# in the opposite sign convention and use its mirror, -90 .. 30, in the URDF's joint sign: the
# same 120 deg span, and every posture the paper drives to is inside it.
work_ranges_deg:
  J1: {min: -90.0, max: 90.0}
  J2: {min: -90.0, max: 30.0}   # printed: -30 .. 90 (see above)
  J3: {min: -90.0, max: 90.0}
  J4: {min: -90.0, max: 90.0}
  J5: {min: -90.0, max: 90.0}
  J6: {min: -90.0, max: 90.0}
  J7: {min: -360.0, max: 360.0}
paper_results_deg:
  experiment1:
    J1: {mae: 0.11, sd: 0.12}
    J2: {mae: 0.23, sd: 0.33}
    J3: {mae: 0.09, sd: 0.10}
    J4: {mae: 0.11, sd: 0.10}
    J5: {mae: 0.08, sd: 0.09}
    J6: {mae: 0.08, sd: 0.09}
    J7: {mae: 0.08, sd: 0.10}
  experiment2:
    J1: {mae: 0.06, sd: 0.06}
    J2: {mae: 0.23, sd: 0.24}
    J3: {mae: 0.08, sd: 0.07}
    J4: {mae: 0.20, sd: 0.07}
    J5: {mae: 0.12, sd: 0.20}
    J6: {mae: 0.08, sd: 0.06}
    J7: {mae: 0.09, sd: 0.17}
# Table 9 of the paper (experiment 3), for comparison in reports only.
paper_efficiency:
  J1: {E_I: 8.56, E_II: 2.01, E_III: 2.18, servo_a: 0.07, total_a: 1.67}
  J2: {E_I: 10.67, E_II: 39.68, E_III: 6.08, servo_a: 0.17, total_a: 1.51}
  J3: {E_I: 10.64, E_II: 8.12, E_III: 4.48, servo_a: 0.16, total_a: 2.32}
  J4: {E_I: 12.12, E_II: 4.99, E_III: 4.49, servo_a: 0.13, total_a: 1.88}
  J5: {E_I: 7.26, E_II: 6.49, E_III: 1.51, servo_a: 0.05, total_a: 0.91}
  J6: {E_I: 11.80, E_II: 3.71, E_III: 4.34, servo_a: 0.06, total_a: 1.07}
  J7: {E_I: 8.22, E_II: 3.99, E_III: 4.00, servo_a: 0.08, total_a: 1.41}
