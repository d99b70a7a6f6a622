"""The check layer: the independent simulator, verification by re-simulation, structural
reachability before solving, and resampling any trajectory onto an export grid.

Nothing here knows how a plan was made; the planner and every baseline are checked alike.
"""
