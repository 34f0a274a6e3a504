# Table 3 of the paper ("URDF table of a seven-axis robot arm"), exactly as printed, plus our
# assumptions for how each link's mass is distributed (the paper gives mass points only).
# scripts/make_models.py turns this file into urdf/sdfc_arm.urdf, mjcf/sdfc_arm.xml and
# mjcf/scene.xml; tests check those files are current. See sdfc_description/README.md.
#
# How we read Table 3 (this reading reproduces Table 5; README.md has the numbers):
# - x_mm, y_mm, z_mm: the origin of joint k relative to the frame of joint k-1 at q = 0 (J1:
#   relative to the base frame, on the floor). Every joint frame is parallel to the world frame
#   at q = 0 ("the coordinate directions of each joint are set to be the same directions as the
#   world coordinate system", section 3.2). The arm points straight up at q = 0.
# - J6's X = 15 mm is part of J6's origin: J6's axis passes 15 mm off J5's axis (+x at q = 0).
# - mass_kg, cm_mm: mass of link k (the body that joint k moves) and its centre of mass, cm_mm
#   along +z of joint k's frame.
# - axis: the rotation axis of joint k in its own frame, with the sign Table 3 prints (R).
table3:
  J1: {x_mm: 0.0,  y_mm: 0.0, z_mm: 156.0, mass_kg: 2.95, cm_mm: 31.0,  axis: "Z"}
  J2: {x_mm: 0.0,  y_mm: 0.0, z_mm: 58.5,  mass_kg: 2.17, cm_mm: 43.7,  axis: "-Y"}
  J3: {x_mm: 0.0,  y_mm: 0.0, z_mm: 63.5,  mass_kg: 4.35, cm_mm: 147.7, axis: "-Z"}
  J4: {x_mm: 0.0,  y_mm: 0.0, z_mm: 229.5, mass_kg: 2.43, cm_mm: 86.6,  axis: "-Y"}
  J5: {x_mm: 0.0,  y_mm: 0.0, z_mm: 222.4, mass_kg: 1.24, cm_mm: 48.5,  axis: "Z"}
  J6: {x_mm: 15.0, y_mm: 0.0, z_mm: 53.0,  mass_kg: 1.07, cm_mm: 70.5,  axis: "Y"}
  J7: {x_mm: 0.0,  y_mm: 0.0, z_mm: 110.7, mass_kg: 0.0,  cm_mm: 0.0,   axis: "Z"}

# Distributed inertia (our assumptions; the paper does not give link inertias).
# Each link is a few solid bodies in its joint frame. Their inertia tensors about the link's
# centre of mass add up (parallel-axis theorem) to the link's tensor. The link's total mass and
# centre of mass stay exactly Table 3's: the "rest" body's mass and centre are solved for, not
# chosen (rest = Table 3 mass - tube - modules, placed so that the CM is Table 3's).
inertia_model:
  aluminium_density_kg_m3: 2700.0
  # A joint module = BLDC motor (its weight is Table 2's, read from motors.yaml) + harmonic drive
  # + housing, as one solid cylinder centred on the joint's origin, its axis along the joint's
  # axis. The module of joint k+1 is fixed to link k (its output flange drives link k+1).
  # gear_and_housing_kg is ours: a harmonic drive for 48 N*m (type 1: 0.6 N*m * 80) with its
  # housing ~0.5 kg; for 6.5 / 15.6 N*m (types 2, 3) ~0.2 kg.
  module_types:
    type1: {gear_and_housing_kg: 0.50, diameter_mm: 80.0, length_mm: 100.0}
    type2: {gear_and_housing_kg: 0.20, diameter_mm: 45.0, length_mm: 70.0}
    type3: {gear_and_housing_kg: 0.20, diameter_mm: 45.0, length_mm: 70.0}
  # Per link: the modules it carries; an aluminium tube (thin-walled cylinder) along +z from
  # joint k's origin to joint k+1's (null: none, the link is a short bracket); the rest
  # (output flange of joint k, brackets, driver boards (80 x 65 x 35 mm, two motors each),
  # cables, screws) as a solid cylinder along +z of the stated size.
  links:
    link1:
      modules: [J2]
      tube: null
      rest: {diameter_mm: 90.0, length_mm: 20.0}
    link2:
      modules: [J3]
      tube: null
      rest: {diameter_mm: 80.0, length_mm: 30.0}
    link3:
      modules: [J4]
      tube: {outer_diameter_mm: 70.0, wall_mm: 3.0}
      rest: {diameter_mm: 64.0, length_mm: 120.0}
    link4:
      modules: [J5]
      tube: {outer_diameter_mm: 60.0, wall_mm: 3.0}
      rest: {diameter_mm: 54.0, length_mm: 100.0}
    link5:
      modules: [J6]
      tube: null
      rest: {diameter_mm: 60.0, length_mm: 40.0}
    link6:
      modules: [J7]
      tube: {outer_diameter_mm: 45.0, wall_mm: 2.5}
      rest: {diameter_mm: 40.0, length_mm: 60.0}
    link7:
      modules: []
      tube: null
      rest: null
  # Table 3 gives link 7 (no load) 0.0 kg. MuJoCo refuses a moving body without mass, so link 7
  # is J7's bare output flange: 1 g, an aluminium-like disc centred on J7's axis at its origin
  # (Table 3's CM 0.0), in both the URDF and the MJCF so they agree. 1 g is far below the
  # table's printing precision (0.0 kg) and moves Table 5's maxima by < 0.05 % (README.md).
  zero_mass_stand_in: {mass_kg: 0.001, diameter_mm: 40.0, length_mm: 0.3}
