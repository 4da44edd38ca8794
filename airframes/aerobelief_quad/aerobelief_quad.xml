<?xml version="1.0"?>
<!--
  AeroBelief quadrotor: about 1.5 kg, 450 mm motor-to-motor diagonal, X configuration.

  Force-based rotors (the design of PX4's JSBSim bridge): each rotor is an external body force whose
  magnitude is linear in its normalised command fcs/esc-cmd-norm[i] after a first-order motor lag,
  plus one yaw reaction moment from the four rotor torques. Rotor order follows PX4's quad X:
  0 front right (CCW), 1 rear left (CCW), 2 front left (CW), 3 rear right (CW).
  Locations are in JSBSim's structural frame (x aft, y right, z up), metres.
  BOGEY contacts are the landing skids; STRUCTURE contacts sit at the rotor tips and on top so that a
  flip or a hard tip strike shows up as a structure contact.
-->
<fdm_config name="aerobelief_quad" version="2.0" release="BETA">
  <fileheader>
    <author>AeroBelief</author>
    <description>Force-based 1.5 kg quadrotor for software-in-the-loop flight</description>
  </fileheader>

  <metrics>
    <wingarea unit="M2"> 0.04 </wingarea>
    <wingspan unit="M"> 0.45 </wingspan>
    <chord unit="M"> 0.1 </chord>
    <location name="AERORP" unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
    <location name="EYEPOINT" unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
    <location name="VRP" unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
  </metrics>

  <mass_balance>
    <ixx unit="KG*M2"> 0.015 </ixx>
    <iyy unit="KG*M2"> 0.015 </iyy>
    <izz unit="KG*M2"> 0.027 </izz>
    <emptywt unit="KG"> 1.5 </emptywt>
    <location name="CG" unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
  </mass_balance>

  <ground_reactions>
    <contact type="BOGEY" name="skid_front_left">
      <location unit="M"> <x> -0.09 </x> <y> -0.10 </y> <z> -0.12 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <rolling_friction> 0.5 </rolling_friction>
      <spring_coeff unit="N/M"> 2000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 60 </damping_coeff>
    </contact>
    <contact type="BOGEY" name="skid_front_right">
      <location unit="M"> <x> -0.09 </x> <y> 0.10 </y> <z> -0.12 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <rolling_friction> 0.5 </rolling_friction>
      <spring_coeff unit="N/M"> 2000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 60 </damping_coeff>
    </contact>
    <contact type="BOGEY" name="skid_rear_left">
      <location unit="M"> <x> 0.09 </x> <y> -0.10 </y> <z> -0.12 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <rolling_friction> 0.5 </rolling_friction>
      <spring_coeff unit="N/M"> 2000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 60 </damping_coeff>
    </contact>
    <contact type="BOGEY" name="skid_rear_right">
      <location unit="M"> <x> 0.09 </x> <y> 0.10 </y> <z> -0.12 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <rolling_friction> 0.5 </rolling_friction>
      <spring_coeff unit="N/M"> 2000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 60 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="tip_front_right">
      <location unit="M"> <x> -0.244 </x> <y> 0.244 </y> <z> 0.03 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 2000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 60 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="tip_rear_left">
      <location unit="M"> <x> 0.244 </x> <y> -0.244 </y> <z> 0.03 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 2000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 60 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="tip_front_left">
      <location unit="M"> <x> -0.244 </x> <y> -0.244 </y> <z> 0.03 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 2000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 60 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="tip_rear_right">
      <location unit="M"> <x> 0.244 </x> <y> 0.244 </y> <z> 0.03 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 2000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 60 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="top">
      <location unit="M"> <x> 0 </x> <y> 0 </y> <z> 0.08 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 2000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 60 </damping_coeff>
    </contact>
  </ground_reactions>

  <system name="motors">
    <!-- Maximum static thrust of one rotor (9 N) and the yaw reaction torque per unit thrust (0.016 m). -->
    <property value="2.02328">fcs/rotor-max-thrust-lbs</property>
    <property value="0.052493">fcs/rotor-yaw-moment-ft</property>
    <property value="0.0">fcs/esc-cmd-norm[0]</property>
    <property value="0.0">fcs/esc-cmd-norm[1]</property>
    <property value="0.0">fcs/esc-cmd-norm[2]</property>
    <property value="0.0">fcs/esc-cmd-norm[3]</property>
    <channel name="motor_lag">
      <!-- First-order motor lag, time constant 0.05 s (c1 = 1 / tau). -->
      <lag_filter name="fcs/rotor-thrust-norm[0]">
        <input>fcs/esc-cmd-norm[0]</input>
        <c1>20.0</c1>
        <clipto> <min>0.0</min> <max>1.0</max> </clipto>
      </lag_filter>
      <lag_filter name="fcs/rotor-thrust-norm[1]">
        <input>fcs/esc-cmd-norm[1]</input>
        <c1>20.0</c1>
        <clipto> <min>0.0</min> <max>1.0</max> </clipto>
      </lag_filter>
      <lag_filter name="fcs/rotor-thrust-norm[2]">
        <input>fcs/esc-cmd-norm[2]</input>
        <c1>20.0</c1>
        <clipto> <min>0.0</min> <max>1.0</max> </clipto>
      </lag_filter>
      <lag_filter name="fcs/rotor-thrust-norm[3]">
        <input>fcs/esc-cmd-norm[3]</input>
        <c1>20.0</c1>
        <clipto> <min>0.0</min> <max>1.0</max> </clipto>
      </lag_filter>
    </channel>
  </system>

  <external_reactions>
    <force name="rotor0" frame="BODY">
      <function>
        <product>
          <property>fcs/rotor-thrust-norm[0]</property>
          <property>fcs/rotor-max-thrust-lbs</property>
        </product>
      </function>
      <location unit="M"> <x> -0.159 </x> <y> 0.159 </y> <z> 0.03 </z> </location>
      <direction> <x> 0 </x> <y> 0 </y> <z> -1 </z> </direction>
    </force>
    <force name="rotor1" frame="BODY">
      <function>
        <product>
          <property>fcs/rotor-thrust-norm[1]</property>
          <property>fcs/rotor-max-thrust-lbs</property>
        </product>
      </function>
      <location unit="M"> <x> 0.159 </x> <y> -0.159 </y> <z> 0.03 </z> </location>
      <direction> <x> 0 </x> <y> 0 </y> <z> -1 </z> </direction>
    </force>
    <force name="rotor2" frame="BODY">
      <function>
        <product>
          <property>fcs/rotor-thrust-norm[2]</property>
          <property>fcs/rotor-max-thrust-lbs</property>
        </product>
      </function>
      <location unit="M"> <x> -0.159 </x> <y> -0.159 </y> <z> 0.03 </z> </location>
      <direction> <x> 0 </x> <y> 0 </y> <z> -1 </z> </direction>
    </force>
    <force name="rotor3" frame="BODY">
      <function>
        <product>
          <property>fcs/rotor-thrust-norm[3]</property>
          <property>fcs/rotor-max-thrust-lbs</property>
        </product>
      </function>
      <location unit="M"> <x> 0.159 </x> <y> 0.159 </y> <z> 0.03 </z> </location>
      <direction> <x> 0 </x> <y> 0 </y> <z> -1 </z> </direction>
    </force>
    <!-- Rotor reaction torques: CCW rotors (0, 1) yaw the body clockwise (positive about body z down). -->
    <moment name="rotor_yaw" frame="BODY">
      <function>
        <product>
          <property>fcs/rotor-max-thrust-lbs</property>
          <property>fcs/rotor-yaw-moment-ft</property>
          <difference>
            <sum>
              <property>fcs/rotor-thrust-norm[0]</property>
              <property>fcs/rotor-thrust-norm[1]</property>
            </sum>
            <sum>
              <property>fcs/rotor-thrust-norm[2]</property>
              <property>fcs/rotor-thrust-norm[3]</property>
            </sum>
          </difference>
        </product>
      </function>
      <direction> <x> 0 </x> <y> 0 </y> <z> 1 </z> </direction>
    </moment>
  </external_reactions>

  <aerodynamics>
    <axis name="DRAG">
      <!-- Isotropic body drag, C_D * S = 0.04 m^2. -->
      <function name="aero/force/drag_body">
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <value> 1.0 </value>
        </product>
      </function>
    </axis>
    <axis name="ROLL"/>
    <axis name="PITCH"/>
    <axis name="YAW"/>
  </aerodynamics>
</fdm_config>
