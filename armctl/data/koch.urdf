<?xml version="1.0"?>
<!--
  Koch v1.1 follower arm: the kinematic description armctl uses (joints and frames only; no
  meshes, no inertias). Written by the armctl project from the joint origins, axes and limits of
  haosulab/ManiSkill, mani_skill/assets/robots/koch/follower_arm_v1.1_simplified.urdf at commit
  1da3eebfa8c0192c2ac659841ec8096c7cdf5eee (the file itself is not copied here). That file is the
  one ManiSkill's "koch-v1.1" robot loads; its README: "This is the 6DOF Koch v1.1 arm. The
  original assets are from jess-moss/koch-v1-1 ... Fixed joint limits and axes to reflect real
  world behavior". Its joint origins are the v1.1 CAD's (the same numbers as the unmodified
  export beside it, follower_arm_v1.1.urdf); its frames, axes and limits put the zero pose at the
  arm stretched out straight and horizontal, the convention of LeRobot's Koch datasets.
  jess-moss/koch-v1-1 itself publishes CAD (STEP, STL, SolidWorks) and no URDF.

  Differences, on purpose (measured by tests/kinematics/test_koch_description.py):
  - the joint names are LeRobot's (koch_follower: shoulder_pan, shoulder_lift, elbow_flex,
    wrist_flex, wrist_roll, gripper; the source's joint_1 .. joint_6), and the moving jaw's
    link is "moving_jaw" (the source's "gripper", which would share the gripper joint's name);
  - the source writes quarter turns as 1.5707963; here they are exact (pi/2), which moves the jaw
    tip by well under a micrometre and makes the closed-form IK exact;
  - a root frame "mount" is added: on the shoulder_pan axis, in the plane z = 0 of the source's
    base_link (the underside of the base: the table it is clamped to), x forward (where the arm
    reaches at pan 0: the source's -y), y to the left, z up. Targets, the floor and the
    keep-outs are in this frame.
  Joint angles are the source's. Its zero pose: base facing forward; the upper arm, the forearm
  and the wrist in one straight line pointing forward, level (the line between the shoulder_lift
  and elbow_flex axes 8 deg below the horizontal; shoulder_lift and elbow_flex are then on their
  stops: the source's limits are 0 .. 2.2 and 0 .. 3.05 rad); the wrist roll with the fixed jaw
  underneath; the gripper closed.
  gripper_tcp is the source's tool point on the fixed jaw's link (link_6): 65 mm beyond the
  wrist_roll joint's frame along the roll axis and 8 mm off it, where the fixed jaw's tip meets
  the moving jaw's (the source's gripper_tcp2) with the gripper closed.
-->
<robot name="armctl_koch_v1_1">
  <link name="mount"/>
  <link name="base_link"/>
  <link name="link_1"/>
  <link name="link_2"/>
  <link name="link_3"/>
  <link name="link_4"/>
  <link name="link_5"/>
  <link name="link_6"/>
  <link name="gripper_tcp"/>
  <link name="moving_jaw"/>
  <joint name="mount_base" type="fixed">
    <origin xyz="-0.067858 -0.0005 0" rpy="0 0 1.5707963267948966"/>
    <parent link="mount"/><child link="base_link"/>
  </joint>
  <joint name="base_fixed" type="fixed">
    <origin xyz="0.0005 -0.056 0.021" rpy="0 0 0"/>
    <parent link="base_link"/><child link="link_1"/>
  </joint>
  <joint name="shoulder_pan" type="revolute">
    <origin xyz="0 -0.011858 0.020066" rpy="0 0 0"/>
    <parent link="link_1"/><child link="link_2"/>
    <axis xyz="0 0 -1"/><limit effort="10" velocity="10" lower="-3.14159" upper="3.14159"/>
  </joint>
  <joint name="shoulder_lift" type="revolute">
    <origin xyz="0.020713 0 0.015368" rpy="1.5707963267948966 0 0"/>
    <parent link="link_2"/><child link="link_3"/>
    <axis xyz="-1 0 0"/><limit effort="10" velocity="10" lower="0" upper="2.2"/>
  </joint>
  <joint name="elbow_flex" type="revolute">
    <origin xyz="-0.038026 -0.014951 0.108424" rpy="-1.5707963267948966 0 0"/>
    <parent link="link_3"/><child link="link_4"/>
    <axis xyz="1 0 0"/><limit effort="10" velocity="10" lower="0" upper="3.05"/>
  </joint>
  <joint name="wrist_flex" type="revolute">
    <origin xyz="-0.000251 -0.100502 0.002641" rpy="-1.5707963267948966 0 0"/>
    <parent link="link_4"/><child link="link_5"/>
    <axis xyz="1 0 0"/><limit effort="10" velocity="10" lower="-1.5" upper="2.14159"/>
  </joint>
  <joint name="wrist_roll" type="revolute">
    <origin xyz="0.019234 0.00037 -0.044779" rpy="0 0 -1.5707963267948966"/>
    <parent link="link_5"/><child link="link_6"/>
    <axis xyz="0 0 -1"/><limit effort="10" velocity="10" lower="-3.14159" upper="3.14159"/>
  </joint>
  <joint name="gripper_tcp_frame" type="fixed">
    <origin xyz="-0.008 0 -0.065" rpy="0 0 0"/>
    <parent link="link_6"/><child link="gripper_tcp"/>
  </joint>
  <joint name="gripper" type="revolute">
    <origin xyz="0.007429 -0.017441 -0.013336" rpy="0 0 0"/>
    <parent link="link_6"/><child link="moving_jaw"/>
    <axis xyz="0 -1 0"/><limit effort="10" velocity="10" lower="0" upper="1.6"/>
  </joint>
</robot>
