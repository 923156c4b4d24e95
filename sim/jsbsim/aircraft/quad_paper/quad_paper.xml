<?xml version="1.0"?>
<!--
  perimeter-mav: the paper's 1.8 kg X quadrotor (sim/airframes/quad_paper.toml) as a JSBSim aircraft.

  JSBSim owns the rigid body (6-DOF equations of motion, quaternion attitude, integration), the
  atmosphere (standard atmosphere, steady wind and 1-cosine gusts) and the ground reactions (four
  spring-damper contacts). The rotors are NOT JSBSim propulsion: sim/jsbsim/backend.py computes each
  rotor's thrust from its own first-order motor model every physics step and writes it into the four
  external forces below (lbf); the rotors' summed reaction torque goes into the yaw moment (lbf ft).
  The linear body drag of the native model (F = -C v_air, M = -c_rot omega) is JSBSim aerodynamics on
  the air-relative body velocities, so wind enters the drag exactly as in the native model.

  Frames: JSBSim's structural frame is X aft, Y right, Z up (here in metres, CG at the origin); its
  body frame is X forward, Y right, Z down (= FRD). Rotor i at body (x_i, y_i, 0) FRD sits at
  structural (-x_i, y_i, 0). d = arm_length / sqrt(2) = 0.3042 / sqrt(2) = 0.21510 m.
  Rotor numbering (PX4 quad X): 0 front-right CCW, 1 back-left CCW, 2 front-left CW, 3 back-right CW.

  Values must match quad_paper.toml; tests/unit/sim_jsbsim/test_aircraft.py checks it. For another
  airframe, backend.py writes a copy of this file with the airframe's values substituted.
-->
<fdm_config name="quad_paper" version="2.0" release="BETA">
  <fileheader>
    <author>perimeter-mav</author>
    <description>1.8 kg X quadrotor, 735 x 735 x 200 mm, rotors applied as external reactions</description>
  </fileheader>

  <metrics>
    <!-- reference values for JSBSim's aerodynamic bookkeeping only: the drag below is dimensional -->
    <wingarea unit="M2">0.540</wingarea>  <!-- 0.735 x 0.735 m planform -->
    <wingspan unit="M">0.735</wingspan>
    <chord unit="M">0.735</chord>
    <location name="AERORP" unit="M"> <x>0.0</x> <y>0.0</y> <z>0.0</z> </location>
    <location name="EYEPOINT" unit="M"> <x>0.0</x> <y>0.0</y> <z>0.0</z> </location>
    <location name="VRP" unit="M"> <x>0.0</x> <y>0.0</y> <z>0.0</z> </location>
  </metrics>

  <mass_balance>
    <!-- box + arms + point-motor model, docs/sim-physics.md "Inertia" -->
    <ixx unit="KG*M2">0.02627</ixx>
    <iyy unit="KG*M2">0.02627</iyy>
    <izz unit="KG*M2">0.04966</izz>
    <ixy unit="KG*M2">0.0</ixy>
    <ixz unit="KG*M2">0.0</ixz>
    <iyz unit="KG*M2">0.0</iyz>
    <emptywt unit="KG">1.8</emptywt>
    <location name="CG" unit="M"> <x>0.0</x> <y>0.0</y> <z>0.0</z> </location>
  </mass_balance>

  <ground_reactions>
    <!-- Four contacts under the motors. Each sits delta = m g / (4 k) = 0.000883 m below the CG, so the
         vehicle at rest on its gear has its CG at z_ned = 0, the native model's ground plane.
         k = 5000 N/m each (stiff: 0.9 mm static deflection), damping near critical. -->
    <contact type="BOGEY" name="CONTACT_FR">
      <location unit="M"> <x>-0.21510</x> <y>0.21510</y> <z>-0.000883</z> </location>
      <static_friction>1.0</static_friction>
      <dynamic_friction>0.8</dynamic_friction>
      <rolling_friction>0.8</rolling_friction>
      <spring_coeff unit="N/M">5000</spring_coeff>
      <damping_coeff unit="N/M/SEC">90</damping_coeff>
      <max_steer unit="DEG">0</max_steer>
      <brake_group>NONE</brake_group>
      <retractable>0</retractable>
    </contact>
    <contact type="BOGEY" name="CONTACT_BL">
      <location unit="M"> <x>0.21510</x> <y>-0.21510</y> <z>-0.000883</z> </location>
      <static_friction>1.0</static_friction>
      <dynamic_friction>0.8</dynamic_friction>
      <rolling_friction>0.8</rolling_friction>
      <spring_coeff unit="N/M">5000</spring_coeff>
      <damping_coeff unit="N/M/SEC">90</damping_coeff>
      <max_steer unit="DEG">0</max_steer>
      <brake_group>NONE</brake_group>
      <retractable>0</retractable>
    </contact>
    <contact type="BOGEY" name="CONTACT_FL">
      <location unit="M"> <x>-0.21510</x> <y>-0.21510</y> <z>-0.000883</z> </location>
      <static_friction>1.0</static_friction>
      <dynamic_friction>0.8</dynamic_friction>
      <rolling_friction>0.8</rolling_friction>
      <spring_coeff unit="N/M">5000</spring_coeff>
      <damping_coeff unit="N/M/SEC">90</damping_coeff>
      <max_steer unit="DEG">0</max_steer>
      <brake_group>NONE</brake_group>
      <retractable>0</retractable>
    </contact>
    <contact type="BOGEY" name="CONTACT_BR">
      <location unit="M"> <x>0.21510</x> <y>0.21510</y> <z>-0.000883</z> </location>
      <static_friction>1.0</static_friction>
      <dynamic_friction>0.8</dynamic_friction>
      <rolling_friction>0.8</rolling_friction>
      <spring_coeff unit="N/M">5000</spring_coeff>
      <damping_coeff unit="N/M/SEC">90</damping_coeff>
      <max_steer unit="DEG">0</max_steer>
      <brake_group>NONE</brake_group>
      <retractable>0</retractable>
    </contact>
  </ground_reactions>

  <external_reactions>
    <!-- rotor thrusts along body -z (up), magnitude in lbf written by the backend every physics step -->
    <force name="rotor0" frame="BODY">
      <location unit="M"> <x>-0.21510</x> <y>0.21510</y> <z>0.0</z> </location>
      <direction> <x>0.0</x> <y>0.0</y> <z>-1.0</z> </direction>
    </force>
    <force name="rotor1" frame="BODY">
      <location unit="M"> <x>0.21510</x> <y>-0.21510</y> <z>0.0</z> </location>
      <direction> <x>0.0</x> <y>0.0</y> <z>-1.0</z> </direction>
    </force>
    <force name="rotor2" frame="BODY">
      <location unit="M"> <x>-0.21510</x> <y>-0.21510</y> <z>0.0</z> </location>
      <direction> <x>0.0</x> <y>0.0</y> <z>-1.0</z> </direction>
    </force>
    <force name="rotor3" frame="BODY">
      <location unit="M"> <x>0.21510</x> <y>0.21510</y> <z>0.0</z> </location>
      <direction> <x>0.0</x> <y>0.0</y> <z>-1.0</z> </direction>
    </force>
    <!-- summed rotor reaction torque about body z (FRD: positive = nose right), lbf ft, signed -->
    <moment name="rotor_yaw" frame="BODY">
      <direction> <x>0.0</x> <y>0.0</y> <z>1.0</z> </direction>
    </moment>
  </external_reactions>

  <aerodynamics>
    <!-- linear body drag F = -c v_air (air-relative body velocity, wind included by JSBSim) and
         rotational damping M = -c_rot omega; coefficients in lbf/(ft/s) and lbf ft/(rad/s), set from
         the airframe by the backend at load (defaults: 0.30 / 0.40 N s/m, 0.002 N m s/rad) -->
    <property value="0.0205568">aero/quad/drag-xy-lbf_per_fps</property>
    <property value="0.0274091">aero/quad/drag-z-lbf_per_fps</property>
    <property value="0.00147512">aero/quad/drag-rot-lbft_per_radps</property>
    <axis name="X">
      <function name="aero/force/x-lbf">
        <product> <value>-1.0</value> <property>aero/quad/drag-xy-lbf_per_fps</property>
          <property>velocities/u-aero-fps</property> </product>
      </function>
    </axis>
    <axis name="Y">
      <function name="aero/force/y-lbf">
        <product> <value>-1.0</value> <property>aero/quad/drag-xy-lbf_per_fps</property>
          <property>velocities/v-aero-fps</property> </product>
      </function>
    </axis>
    <axis name="Z">
      <function name="aero/force/z-lbf">
        <product> <value>-1.0</value> <property>aero/quad/drag-z-lbf_per_fps</property>
          <property>velocities/w-aero-fps</property> </product>
      </function>
    </axis>
    <axis name="ROLL">
      <function name="aero/moment/roll-lbft">
        <product> <value>-1.0</value> <property>aero/quad/drag-rot-lbft_per_radps</property>
          <property>velocities/p-rad_sec</property> </product>
      </function>
    </axis>
    <axis name="PITCH">
      <function name="aero/moment/pitch-lbft">
        <product> <value>-1.0</value> <property>aero/quad/drag-rot-lbft_per_radps</property>
          <property>velocities/q-rad_sec</property> </product>
      </function>
    </axis>
    <axis name="YAW">
      <function name="aero/moment/yaw-lbft">
        <product> <value>-1.0</value> <property>aero/quad/drag-rot-lbft_per_radps</property>
          <property>velocities/r-rad_sec</property> </product>
      </function>
    </axis>
  </aerodynamics>
</fdm_config>
