"""FMI 2.0 status codes: the one place their numbers have names."""
from __future__ import annotations

from enum import IntEnum


class Status(IntEnum):
    OK = 0
    WARNING = 1
    DISCARD = 2
    ERROR = 3
    FATAL = 4
    PENDING = 5

    @classmethod
    def name_of(cls, code: int) -> str:
        try:
            return cls(code).name.lower()
        except ValueError:
            return str(code)


def failed(code: int) -> bool:
    """Worse than a warning: the call did not do its job (discard, error, fatal, pending)."""
    return code > Status.WARNING
