# The F450 quadcopter shipped with the jsbsim wheel (aircraft/F450). Its own flight control has only
# rate PIDs (disengaged: fcs/ScasEngage = 0); we drive the external ESC inputs, engine order FR, AL, FL, AR.
jsbsim_model: F450
rotor_command_properties:
  - fcs/cmdFR_ext_nd
  - fcs/cmdAL_ext_nd
  - fcs/cmdFL_ext_nd
  - fcs/cmdAR_ext_nd
start_engines: true
description: DJI F450 with E305 motors and 9450 propellers (jsbsim's model)
