"""The plan layer: the one trajectory record (:mod:`ocp.plan.trajectory`), the one result type shared
by every method (:mod:`ocp.plan.result`), the plan files (``trajectory.csv``, ``summary.json``,
``robot.toml``) every method writes (:mod:`ocp.plan.io`) and the one reader of plan directories
(:mod:`ocp.plan.plan`: ``Plan.read``, ``Plan.problem()``). It imports the model and problem layers
only.
"""
