"""Executing plans: smoothing any trajectory into a verified one, shrinking-horizon re-plans, and
closed-loop execution on simulated plants.
"""
