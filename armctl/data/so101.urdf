<?xml version="1.0"?>
<!--
  SO-101 follower arm: the kinematic description armctl uses (joints and frames only; no meshes,
  no inertias). Written by the armctl project from the joint origins, axes and limits of
  TheRobotStudio/SO-ARM100, Simulation/SO101/so101_new_calib.urdf at commit
  0c8e2892f2196d97376ee2a4c0844d4b08e137b1 (the file itself is not copied here).

  Two deliberate differences, both measured by tests/kinematics/test_so101_description.py:
  - the official file writes quarter and half turns to 5-6 digits (rpy 1.5708, 3.14159) and
    carries rounding residue (2.46331e-16 m, -9.38083e-08 rad); here they are exact (pi/2, pi, 0),
    which moves the jaw tip by a few micrometres and makes the closed-form IK exact;
  - a root frame "mount" is added: on the shoulder_pan axis, in the plane z = 0 of the official
    "base" link (the underside of the base, the table it is clamped to), x forward (where the arm
    reaches at pan 0; the official base's -y), y to the left, z up. armctl's targets, floor and
    keep-outs are in this frame.
  Joint angles are the official URDF's (LeRobot's calibration gives the same angles). Its zero
  pose: base facing forward, the upper arm nearly upright (leaning forward 14 deg on the line
  between its axes), the forearm horizontal pointing forward, the wrist straight (the gripper in
  line with the forearm), the wrist roll with the fixed jaw underneath, the gripper closed.
  gripperframe is the fixed jaw's tip: 159.2 mm along the wrist from the wrist_flex axis, 7.9 mm
  off the roll axis.
-->
<robot name="armctl_so101">
  <link name="mount"/>
  <link name="base"/>
  <link name="shoulder"/>
  <link name="upper_arm"/>
  <link name="lower_arm"/>
  <link name="wrist"/>
  <link name="gripper"/>
  <link name="gripperframe"/>
  <link name="moving_jaw"/>
  <joint name="mount_base" type="fixed">
    <origin xyz="-0.0230745 -0.0207909 0" rpy="0 0 1.5707963267948966"/>
    <parent link="mount"/><child link="base"/>
  </joint>
  <joint name="shoulder_pan" type="revolute">
    <origin xyz="0.0207909 -0.0230745 0.0948817" rpy="-3.141592653589793 0 1.5707963267948966"/>
    <parent link="base"/><child link="shoulder"/>
    <axis xyz="0 0 1"/><limit effort="10" velocity="10" lower="-1.91986" upper="1.91986"/>
  </joint>
  <joint name="shoulder_lift" type="revolute">
    <origin xyz="-0.0303992 -0.0182778 -0.0542" rpy="-1.5707963267948966 -1.5707963267948966 0"/>
    <parent link="shoulder"/><child link="upper_arm"/>
    <axis xyz="0 0 1"/><limit effort="10" velocity="10" lower="-1.74533" upper="1.74533"/>
  </joint>
  <joint name="elbow_flex" type="revolute">
    <origin xyz="-0.11257 -0.028 0" rpy="0 0 1.5707963267948966"/>
    <parent link="upper_arm"/><child link="lower_arm"/>
    <axis xyz="0 0 1"/><limit effort="10" velocity="10" lower="-1.69" upper="1.69"/>
  </joint>
  <joint name="wrist_flex" type="revolute">
    <origin xyz="-0.1349 0.0052 0" rpy="0 0 -1.5707963267948966"/>
    <parent link="lower_arm"/><child link="wrist"/>
    <axis xyz="0 0 1"/><limit effort="10" velocity="10" lower="-1.65806" upper="1.65806"/>
  </joint>
  <joint name="wrist_roll" type="revolute">
    <origin xyz="0 -0.0611 0.0181" rpy="1.5707963267948966 0 3.141592653589793"/>
    <parent link="wrist"/><child link="gripper"/>
    <axis xyz="0 0 1"/><limit effort="10" velocity="10" lower="-2.74385" upper="2.84121"/>
  </joint>
  <joint name="gripperframe_frame" type="fixed">
    <origin xyz="-0.0079 -0.000218121 -0.0981274" rpy="1.5707963267948966 0 1.5707963267948966"/>
    <parent link="gripper"/><child link="gripperframe"/>
  </joint>
  <joint name="gripper" type="revolute">
    <origin xyz="0.0202 0.0188 -0.0234" rpy="1.5707963267948966 0 0"/>
    <parent link="gripper"/><child link="moving_jaw"/>
    <axis xyz="0 0 1"/><limit effort="10" velocity="10" lower="-0.174533" upper="1.74533"/>
  </joint>
</robot>
