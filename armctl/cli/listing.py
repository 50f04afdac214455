"""The commands ``armctl --help`` lists, with the module that registers each and the first
paragraph of its help: what ``armctl.cli.lazy`` lists without importing a command module.

Generated from the registered commands by ``python tests/cli/test_lazy_commands.py``; the test
there fails while this differs from them (a command added, renamed or its help changed).
"""

from __future__ import annotations

from armctl.cli.lazy import Listed

COMMANDS: list[Listed] = [
    Listed('move-to-xy', 'armctl.cli.commands_arm',
           "Move the tip to X Y (mm) along a straight line, within every joint's limits."),
    Listed('jog', 'armctl.cli.commands_arm',
           'Turn one JOINT by DELTA degrees; with no DELTA, step joints interactively by key; '
           'with --cartesian, step the tip by key.'),
    Listed('home', 'armctl.cli.commands_arm',
           'Move every joint to the rest pose (motion.rest_pose_deg, else 0 deg) in joint space.'),
    Listed('gripper', 'armctl.cli.commands_arm',
           'Open the gripper, set its opening in percent, or close it on an object: `close` '
           'stops at contact and holds with a bounded force (--force), never at stall.'),
    Listed('pose', 'armctl.cli.commands_arm',
           "Where the arm is: each joint's angle (deg) read from the servos, and the tip (mm)."),
    Listed('move-joints', 'armctl.cli.commands_arm',
           'Move joints to absolute angles (deg) together, in joint space, within their limits.'),
    Listed('scan', 'armctl.cli.commands_bus',
           'List the servos that answer: id, model, and (with --all-baudrates) the speed they '
           'use.'),
    Listed('status', 'armctl.cli.commands_bus',
           'One line per servo: position (ticks), voltage, temperature, load, torque, error '
           'flags.'),
    Listed('torque', 'armctl.cli.commands_bus',
           'Switch torque on or off for some or all joints (off: support the arm first!).'),
    Listed('sim-bus', 'armctl.cli.commands_bus',
           "Emulate the config's servos (the demo arm's without --config) on a pseudo-terminal."),
    Listed('calibrate', 'armctl.cli.commands_calibrate',
           "Find each joint's zero, direction and range by moving the arm by hand, and save "
           'them.'),
    Listed('cameras', 'armctl.cli.commands_dataset',
           'List the V4L2 cameras and the modes they offer (for --camera NAME=DEVICE:WxH@FPS).'),
    Listed('doctor', 'armctl.cli.commands_doctor',
           'Check what usually goes wrong: port, permissions, other programs, latency, servos.'),
    Listed('find-port', 'armctl.cli.commands_doctor',
           'List the serial devices (by-id names, USB vendor and product, adapter chip, who '
           "holds them); with --unplug, find the arm's by unplugging it."),
    Listed('init', 'armctl.cli.commands_init',
           'Write a config for your arm from a packaged template into ~/.config/armctl/.'),
    Listed('ik', 'armctl.cli.commands_kinematics',
           'Joint angles (deg) and servo ticks that put the tip at X Y [--z Z] mm: the goal '
           "move-to-xy would take from the arm's present pose (read read-only with --port; else "
           'the pose a dry run assumes). Nothing moves.'),
    Listed('fk', 'armctl.cli.commands_kinematics',
           'Where the tip is (mm) for the given joint ANGLES (deg). Nothing moves.'),
    Listed('serve', 'armctl.cli.commands_remote',
           'Serve the arm on the network (Zenoh): its state, and its commands through the same '
           'checks as here. Ctrl-C stops serving; the arm holds, then its exit policy applies.'),
    Listed('list', 'armctl.cli.commands_remote',
           'The arms served on the network (reachable from here), with their state.'),
    Listed('stop', 'armctl.cli.commands_remote',
           'Stop a served arm (with --remote NAME): its move or stream ends, holding.'),
    Listed('replay', 'armctl.cli.commands_replay',
           'Play a recording back: a planned approach to its first pose, then the recording, re-'
           "timed within every joint's limits and checked whole before the first byte."),
    Listed('export-lerobot', 'armctl.cli.commands_replay',
           "Write takes as a LeRobot v3.0 dataset, in LeRobot's units from the arm's calibration"
           ' (--config), for training a LeRobot policy. Needs pyarrow: pip install '
           "'armctl[lerobot]'."),
    Listed('set-id', 'armctl.cli.commands_servo',
           'Give the servo at id OLD the id NEW (EEPROM; torque is switched off first).'),
    Listed('set-baud', 'armctl.cli.commands_servo',
           "Set the servo's bus speed to BPS (EEPROM; verified at the new speed)."),
    Listed('setup-ids', 'armctl.cli.commands_servo',
           "Guided: connect each joint's servo alone, and it gets the config's id and baud rate."),
    Listed('teleop', 'armctl.cli.commands_teleop',
           'The follower arm mirrors the leader arm (moved by hand), joint by joint, within the '
           "follower's limits; held at a range edge where the leader goes beyond it."),
    Listed('record', 'armctl.cli.commands_teleop',
           "Record a session to FILE: during teleop (--leader/--follower: the follower's present"
           " angles and the leader's), or hand-guided (--config: that arm's torque off, moved by"
           ' hand). To a DATASET_DIR: episodes of a LeRobot v3.0 dataset, with cameras '
           '(docs/datasets.md).'),
    Listed('view', 'armctl.cli.commands_view',
           'Serve a live 3-D view of the arm in the browser: see it, plan by dragging, Move, '
           'Stop.'),
]
