"""Warm starts: one registry (:mod:`ocp.warmstart.registry`) and one module per family.

Families: ``loops`` (:mod:`ocp.warmstart.loops`), ``gait`` (:mod:`ocp.warmstart.repeated_gait`), ``file``
(:mod:`ocp.warmstart.file`), and those of installed plugins (the ``reorient.warmstarts`` entry
points: the thesis's methods ``sinusoid``, ``gradient``, ``adaptive``). ``auto`` is a policy over
them (:func:`auto_family`).
"""

from ocp.warmstart.registry import (Family, Request, auto_family, family, family_names, make_guesses,
                                    multistart_family, register, ways_round)

__all__ = ["Family", "Request", "auto_family", "family", "family_names", "make_guesses", "multistart_family",
           "register", "ways_round"]
