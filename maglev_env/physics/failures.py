"""Why a row's run or episode ends early: one code table for the compiled step, the integrators and ``info``.

The compiled kernels read the plain ``int`` constants (numba freezes module globals at compile time); Python
code reads :class:`Failure`; ``info["failure"]`` and the integrators' events carry the labels.
"""

from __future__ import annotations

from enum import IntEnum


class Failure(IntEnum):
    """A failure code (0: the run goes on)."""

    NONE = 0
    CONTACT = 1
    """A gap closed below the force map's smallest gap."""
    LEFT_FORCE_MAP = 2
    """A gap opened beyond the force map's range (the vehicle left the guideway's field)."""
    NON_FINITE = 3
    """The state stopped being finite."""
    ENVELOPE = 4
    """A scaled displacement left the task's envelope (environments only)."""

    @property
    def label(self) -> str:
        """The name ``info["failure"]`` and the integrators' events use."""
        return LABELS[self]


LABELS = {
    Failure.NONE: "none",
    Failure.CONTACT: "contact",
    Failure.LEFT_FORCE_MAP: "left_force_map",
    Failure.NON_FINITE: "non-finite state",
    Failure.ENVELOPE: "envelope",
}

CONTACT = int(Failure.CONTACT)
LEFT_FORCE_MAP = int(Failure.LEFT_FORCE_MAP)
NON_FINITE = int(Failure.NON_FINITE)
ENVELOPE = int(Failure.ENVELOPE)
