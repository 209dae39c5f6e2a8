"""Typed outcomes of a run: what happened (events) and why it ended (termination).

Sweeps, the Rerun log and exit codes read these fields, never the event text, so
rewording a message changes nothing but the message. A module of its own below sim,
controllers and tasks: all three report events, and the loop (sim) runs the other two.
"""

from __future__ import annotations

import dataclasses
import enum


class Termination(enum.StrEnum):
    """Why a closed-loop run ended."""

    COMPLETED = "completed"  # ran for its whole duration
    SPUN_OUT = "spun_out"  # |beta| passed the spin-out limit while moving (a result, not a fault)
    PLANT_STOPPED = "plant_stopped"  # the plant could not go on (non-finite or invalid state)
    # the controller could not act (a state outside its model)
    CONTROLLER_ABORTED = "controller_aborted"
    INTERRUPTED = "interrupted"  # Ctrl-C
    # the driver ended the run (drive: window closed, end key, recording full)
    ENDED_BY_DRIVER = "ended_by_driver"


class EventKind(enum.StrEnum):
    ACTIVATED = "activated"
    DEACTIVATED = "deactivated"
    QP_FAILED = "qp_failed"
    CONTROLLER_ABORTED = "controller_aborted"
    PLANT_STOPPED = "plant_stopped"
    SPUN_OUT = "spun_out"
    INTERRUPTED = "interrupted"
    ENDED_BY_DRIVER = "ended_by_driver"


class Level(enum.StrEnum):
    INFO = "info"
    WARN = "warn"
    ERROR = "error"


@dataclasses.dataclass(frozen=True)
class Event:
    time_s: float
    kind: EventKind
    level: Level
    text: str

    def to_json(self) -> dict:
        return {"time_s": round(self.time_s, 3), "kind": self.kind.value,
                "level": self.level.value, "text": self.text}
