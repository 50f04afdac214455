"""The record room: takes (CSV recordings of joint samples) and LeRobot datasets.

``take`` (record, validate and load CSV takes), ``lerobot`` (export to LeRobot's dataset
layout). It sits on the arm room; never ``cli`` or ``view``.
"""
