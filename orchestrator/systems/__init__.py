"""System files: the data model (``model``), reading them (``load``, ``ssp`` for SSP 1.0), and the
checks against the FMUs' model descriptions (``validate``)."""
from .load import load, parse_assignment
from .model import Component, Connection, Endpoint, Event, System
from .validate import check

__all__ = ["load", "check", "parse_assignment", "System", "Component", "Connection", "Endpoint", "Event"]
