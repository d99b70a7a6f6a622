"""The solver layer: IPOPT runs, the solve pipeline (starts, coarse mesh, refinement,
controller-exact alignment, verification), re-solves with grown working sets, multi-start, lower
bounds, and the task executor (one process, local processes or a Dask cluster).

Submodules are imported where they are used (this package imports none of them), so that a lower
module can use :mod:`ocp.solver.ipopt` without loading the whole pipeline.
"""
