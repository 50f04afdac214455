"""The plan room: the arm model and everything decided before a servo is touched.

``model`` (the arm: chain, joints, workspace), ``joints`` (ranges and tick mapping),
``planner`` (checked joint and Cartesian plans), ``motion`` (trajectories and their speed
bounds), ``workspace`` (floor, keep-outs and the link points they are checked on), ``spec``
(what the model reads of an arm description, as Protocols).

It may import ``kinematics``, ``bus.models`` (servo facts) and the root leaves; never the config
room (which builds on plan), the arm room or anything above it. Nothing here touches a bus.
"""
