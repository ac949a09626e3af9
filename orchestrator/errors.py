"""Problems found in a system file: each names the file, where in it, and what would be valid."""
from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from pathlib import Path


def nearest(name: str, candidates) -> str:
    """' (did you mean 'x'?)' for a likely misspelling, else ''."""
    match = difflib.get_close_matches(name, list(candidates), n=3, cutoff=0.6)
    if not match:
        return ""
    return " (did you mean " + " or ".join(f"'{m}'" for m in match) + "?)"


def shown(path, limit: int = 200) -> str:
    """A path as messages show it: whole up to ``limit`` characters, else its start and end."""
    text = str(path)
    return text if len(text) <= limit else f"{text[:limit // 2 - 2]}...{text[-(limit // 2 - 2):]}"


@dataclass
class Problems:
    path: Path
    errors: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    def error(self, where: str, message: str) -> None:
        self.errors.append(f"{shown(self.path)}: {where}: {message}")

    def warning(self, where: str, message: str) -> None:
        self.warnings.append(f"{shown(self.path)}: {where}: {message}")

    def raise_if_any(self) -> None:
        if self.errors:
            raise InvalidSystem(self)


class InvalidSystem(Exception):
    """The system file cannot run; ``problems`` lists why."""

    def __init__(self, problems: Problems):
        super().__init__("\n".join(problems.errors))
        self.problems = problems

    def __reduce__(self):
        # whole across processes (a worker's refusal reaches the caller as it was raised)
        return (InvalidSystem, (self.problems,))


class RunFailed(Exception):
    """The simulation stopped on a fault; the log up to it is in the MCAP file."""
