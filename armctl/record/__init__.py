"""The record room: takes (CSV recordings of joint samples) and LeRobot datasets.

``take`` (the CSV format, reading and validating takes), ``recorder`` (writing them, whole,
checked before any torque goes off), ``replay`` (playing them back within the limits),
``lerobot`` (export to LeRobot's dataset layout). It sits on the arm room; never ``cli`` or
``view``.
"""
