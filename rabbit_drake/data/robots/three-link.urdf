<?xml version="1.0"?>
<!-- The three-link walker of Westervelt, Grizzle, Chevallereau, Choi and Morris, "Feedback Control of
     Dynamic Bipedal Robot Locomotion" (2007), ch. 6: legs of r = 1 m with a point mass m = 5 kg at
     mid-leg, a point mass Mh = 15 kg at the hip, a torso with a point mass Mt = 10 kg at L = 0.5 m
     above the hip, point feet, and two torques between the torso and the legs.
     A tree rooted at the hip with no joint to the world (the Biped holds it in the x-z plane). At the
     zero configuration the torso points up (+z) and both legs down. The hip joints turn about
     (0, -1, 0), so each hip angle is the torso's absolute angle minus the leg's in the book's
     clockwise-positive convention, and its torque is the book's u (B = [[-1, 0], [0, -1], [1, 1]]).
     Point masses have zero inertia (a physically valid tensor). The feet are the collision spheres
     (radius 0) at the legs' ends. -->
<robot name="three-link">
  <link name="hip">
    <inertial>
      <mass value="15"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.06"/></geometry>
      <material name="hip_colour"><color rgba="0.6 0.6 0.6 1"/></material>
    </visual>
  </link>
  <link name="torso">
    <inertial>
      <origin xyz="0 0 0.5"/>
      <mass value="10"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.25"/>
      <geometry><cylinder length="0.5" radius="0.03"/></geometry>
      <material name="torso_colour"><color rgba="0.6 0.6 0.6 1"/></material>
    </visual>
  </link>
  <joint name="torso_weld" type="fixed">
    <parent link="hip"/>
    <child link="torso"/>
  </joint>
  <link name="left_leg">
    <inertial>
      <origin xyz="0 0 -0.5"/>
      <mass value="5"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.5"/>
      <geometry><cylinder length="1.0" radius="0.02"/></geometry>
      <material name="left_colour"><color rgba="0.8 0.25 0.2 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 -1.0"/>
      <geometry><sphere radius="0"/></geometry>
    </collision>
  </link>
  <link name="right_leg">
    <inertial>
      <origin xyz="0 0 -0.5"/>
      <mass value="5"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.5"/>
      <geometry><cylinder length="1.0" radius="0.02"/></geometry>
      <material name="right_colour"><color rgba="0.2 0.35 0.8 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 -1.0"/>
      <geometry><sphere radius="0"/></geometry>
    </collision>
  </link>
  <joint name="left_hip" type="continuous">
    <parent link="hip"/>
    <child link="left_leg"/>
    <axis xyz="0 -1 0"/>
  </joint>
  <joint name="right_hip" type="continuous">
    <parent link="hip"/>
    <child link="right_leg"/>
    <axis xyz="0 -1 0"/>
  </joint>
  <transmission name="left_hip_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="left_hip"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="left_hip_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="right_hip_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="right_hip"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="right_hip_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
</robot>
