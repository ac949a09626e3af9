"""Build the FMUs once per test session (only those out of date) before any test loads them."""
from __future__ import annotations

import pytest

import build_fmus
from fmu_harness import FMU_DIR, FmuUnderTest, fmu_path


@pytest.fixture(scope="session", autouse=True)
def built_fmus():
    build_fmus.build(FMU_DIR, quiet=True)
    return FMU_DIR


@pytest.fixture
def fmu():
    """``fmu(name, **parameters)``: an initialized instance of fmus/<name>.fmu, closed after the test."""
    made = []

    def make(name: str, **parameters) -> FmuUnderTest:
        instance = FmuUnderTest(fmu_path(name), **parameters).initialize()
        made.append(instance)
        return instance

    yield make
    for instance in made:
        instance.close()
