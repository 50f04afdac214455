"""Calibration: from a freshly assembled arm to a trustworthy config.

``flow`` runs the interactive steps on an open bus through an ``Operator`` (``console`` is the
terminal/pipe one); ``unwrap`` holds the wrap-around and homing-offset arithmetic; ``result``
turns a calibration into config keys without disturbing the rest of the file; ``check`` compares
servos with a config without writing anything; ``lerobot`` imports LeRobot calibration files.
Nothing here is imported by the CLI at start-up.
"""
