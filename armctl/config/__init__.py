"""Arm descriptions: TOML configs loaded, validated and saved.

``loader`` reads a config file into an :class:`~armctl.config.loader.ArmConfig` and writes
calibrations back atomically.
"""
