"""Transcriptions: how the dynamics on one mesh interval become algebraic equations.

A :class:`Transcription` is a strategy object handed to the NLP builder; pick one by name from
:data:`TRANSCRIPTIONS` (``make_transcription("radau", degree=3)``). Adding a scheme is one new
module with one class registered here.
"""

from __future__ import annotations

from ocp.errors import InputError
from ocp.transcription.base import Transcription
from ocp.transcription.collocation import DirectCollocation
from ocp.transcription.trapezoidal import Trapezoidal

__all__ = ["Transcription", "DirectCollocation", "Trapezoidal", "TRANSCRIPTIONS", "make_transcription"]

TRANSCRIPTIONS: dict[str, type[Transcription]] = {
    "radau": DirectCollocation,
    "legendre": DirectCollocation,
    "trapezoidal": Trapezoidal,
}


def make_transcription(name: str, degree: int = 3) -> Transcription:
    """The transcription registered as ``name`` (``radau``, ``legendre``, ``trapezoidal``)."""
    try:
        cls = TRANSCRIPTIONS[name]
    except KeyError:
        raise InputError(f"unknown transcription {name!r}; choose from {', '.join(TRANSCRIPTIONS)}",
                         field="transcription") from None
    if cls is DirectCollocation:
        return DirectCollocation(scheme=name, degree=degree)
    return cls()
