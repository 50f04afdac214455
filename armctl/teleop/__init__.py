"""The teleop room: a leader arm driving a follower.

``loop`` (the control loop and its runner), ``mapping`` (leader to follower joint mapping and
the ``[teleop]`` settings), ``status`` (the live line and summary), ``hand`` (hand-guided
sessions), ``spring`` (the gripper's spring feel).

It sits on the arm room (Arm, follow) and may import what that room may; never ``cli`` or
``view``.
"""
