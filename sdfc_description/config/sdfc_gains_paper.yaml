# SDFC gains, eq. (12), in SI; Table 6's layout. Written by `sdfc tune`.
units:
  k_g: A per G_k count
  k_v: A*s/rad
  k_v0: A
  k_a: A*s^2/rad per M_k count
  k_a0: A*s^2/rad
provenance: 'sdfc tune --compensator sdfc-paper --seed 0 (section 4.2 as the paper
  describes it, eq. (12) only: k_s = a_f = 0, the paper profile firmware, on the simulated
  arm)'
gains:
  J1:
    k_g: 0.0
    k_v: 0.5206413877886892
    k_v0: 0.8187780782006394
    k_a: 0.0010454796985832403
    k_a0: 0.06851105777698259
    k_s: 0.0
    v_s: 0.05
    a_f: 0.0
    gear_stiffness_nm_per_rad: 0.0
  J2:
    k_g: -0.02198842340260113
    k_v: 0.35939685339573246
    k_v0: 0.7091525620593381
    k_a: 0.0
    k_a0: 0.0
    k_s: 0.0
    v_s: 0.05
    a_f: 0.0
    gear_stiffness_nm_per_rad: 0.0
  J3:
    k_g: 0.0025571306211911284
    k_v: 0.6755162624336282
    k_v0: 1.0432170279748885
    k_a: 0.0002029472121635729
    k_a0: 0.07210054083988766
    k_s: 0.0
    v_s: 0.05
    a_f: 0.0
    gear_stiffness_nm_per_rad: 0.0
  J4:
    k_g: -0.003113016837694791
    k_v: 0.6230559626150163
    k_v0: 0.7023731357264236
    k_a: 0.000937970804397523
    k_a0: 0.10112344189325548
    k_s: 0.0
    v_s: 0.05
    a_f: 0.0
    gear_stiffness_nm_per_rad: 0.0
  J5:
    k_g: -0.0033856610609363665
    k_v: 0.09225967650791078
    k_v0: 0.635936262246316
    k_a: 5.057185130071276e-05
    k_a0: 0.045012072709671426
    k_s: 0.0
    v_s: 0.05
    a_f: 0.0
    gear_stiffness_nm_per_rad: 0.0
  J6:
    k_g: -0.0005000000000000001
    k_v: 0.31623293693325594
    k_v0: 0.6159848862914974
    k_a: 0.0004
    k_a0: 0.07967718052307578
    k_s: 0.0
    v_s: 0.05
    a_f: 0.0
    gear_stiffness_nm_per_rad: 0.0
  J7:
    k_g: 0.0
    k_v: 0.1136239779574311
    k_v0: 1.1571734724361527
    k_a: 0.0
    k_a0: 0.054667091062413804
    k_s: 0.0
    v_s: 0.05
    a_f: 0.0
    gear_stiffness_nm_per_rad: 0.0
