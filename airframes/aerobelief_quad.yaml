# AeroBelief's own force-based quadrotor (aerobelief_quad/aerobelief_quad.xml).
jsbsim_model: aerobelief_quad
aircraft_dir: .
rotor_command_properties:
  - fcs/esc-cmd-norm[0]
  - fcs/esc-cmd-norm[1]
  - fcs/esc-cmd-norm[2]
  - fcs/esc-cmd-norm[3]
description: 1.5 kg, 450 mm X quadrotor; 9 N linear rotors with 0.05 s motor lag
