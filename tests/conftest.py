"""Build the FMUs once per test session (only those out of date) before any test loads them."""
from __future__ import annotations

import pytest

import build_fmus
from fmu_harness import FMU_DIR


@pytest.fixture(scope="session", autouse=True)
def built_fmus():
    build_fmus.build(FMU_DIR, quiet=True)
    return FMU_DIR
