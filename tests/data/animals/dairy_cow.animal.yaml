# The dairy cow mesh animal (dairy_cow.ply), written by make_mesh_animal.
species: cattle
unit_m: 1.0
frame:
  origin: [0.0, 0.0, 0.0]
  forward: [1.0, 0.0, 0.0]
  up: [0.0, 0.0, 1.0]
landmarks:
  withers_x: 0.37379999999999997
  hip_x: -0.5874
  girth_x: 0.291
  shoulder_z: 0.9662
  pin_z: 1.1825
  region_half_length: 0.10679999999999999
  region_half_width: 0.135
parts:
  trunk: [trunk]
  head: [head]
  neck: [neck]
  legs: [leg_fl, leg_fr, leg_hl, leg_hr]
