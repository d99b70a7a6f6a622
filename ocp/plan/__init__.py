"""The plan layer: the one result type shared by every method, and the plan files
(``trajectory.csv``, ``summary.json``, ``robot.toml``) every method writes and every reader reads.
"""
