<?xml version="1.0"?>
<!-- A compass gait in the form of Drake's examples/compass_gait/CompassGait.urdf (written for these
     tests): a planar joint from the world to a hip point mass, the left leg welded to the hip, the
     right leg on a continuous hip pin, each leg's mass on a welded massless-frame link at mid-leg with
     zero inertia, and each foot a collision sphere of radius 0 at the leg's end. mh = 10 kg, m = 5 kg,
     a = b = 0.5 m. -->
<robot name="compass_gait">
  <link name="world"/>
  <link name="hip">
    <inertial>
      <mass value="10"/>
    </inertial>
    <visual><geometry><sphere radius="0.05"/></geometry></visual>
  </link>
  <joint name="floating_base" type="planar">
    <parent link="world"/>
    <child link="hip"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="left_leg">
    <visual><origin xyz="0 0 -0.5"/><geometry><cylinder length="1.0" radius="0.0075"/></geometry></visual>
    <collision><origin xyz="0 0 -1.0"/><geometry><sphere radius="0"/></geometry></collision>
  </link>
  <link name="left_leg_mass">
    <inertial><origin xyz="0 0 -0.5"/><mass value="5"/></inertial>
  </link>
  <joint name="left_leg_mass_weld" type="fixed">
    <parent link="left_leg"/>
    <child link="left_leg_mass"/>
  </joint>
  <link name="right_leg">
    <visual><origin xyz="0 0 -0.5"/><geometry><cylinder length="1.0" radius="0.0075"/></geometry></visual>
    <collision><origin xyz="0 0 -1.0"/><geometry><sphere radius="0"/></geometry></collision>
  </link>
  <link name="right_leg_mass">
    <inertial><origin xyz="0 0 -0.5"/><mass value="5"/></inertial>
  </link>
  <joint name="right_leg_mass_weld" type="fixed">
    <parent link="right_leg"/>
    <child link="right_leg_mass"/>
  </joint>
  <joint name="left_leg_weld" type="fixed">
    <parent link="hip"/>
    <child link="left_leg"/>
  </joint>
  <joint name="hip_pin" type="continuous">
    <parent link="hip"/>
    <child link="right_leg"/>
    <axis xyz="0 1 0"/>
  </joint>
</robot>
