"""``armctl ik`` and ``armctl fk``: compute only, nothing moves (filled in with the kinematics core)."""
