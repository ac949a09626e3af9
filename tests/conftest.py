"""Build the FMUs once per test session (only those out of date) before any test loads them."""
from __future__ import annotations

import pytest

import build_fmus
from fmu_harness import FMU_DIR, ROOT, FmuUnderTest, fmu_path, run_checked


# What each test covers is in its file's docstring; two markers sort them by cost and by tool
# (pyproject.toml registers them). slow: a file that builds a wheel, venvs of other Pythons,
# self-contained FMUs, Dask clusters or the study's campaigns, or paces a run on the wall clock.
# thirdparty: checked by a tool nobody here wrote (libcosim, OMSimulator, fmu-manipulation-toolbox,
# the Foxglove client under node). The quick subset: python -m pytest -m "not slow" (README).
SLOW_FILES = {"test_wheel.py", "test_out_of_process.py", "test_self_contained.py", "test_remote_workers.py",
              "test_reproduce.py", "test_robustness.py", "test_campaigns.py", "test_campaign_laws.py", "test_live.py",
              "test_paper_claims.py",
              "test_reliability.py", "test_bound.py", "test_interop.py", "test_c_host.py"}
THIRD_PARTY_FILES = {"test_interop.py", "test_omsimulator.py"}
THIRD_PARTY_TESTS = ("test_a_live_client_receives",)  # @foxglove/ws-protocol under node


def pytest_collection_modifyitems(config, items):
    for item in items:
        name = item.path.name
        if name in SLOW_FILES:
            item.add_marker(pytest.mark.slow)
        if name in THIRD_PARTY_FILES or item.name.startswith(THIRD_PARTY_TESTS):
            item.add_marker(pytest.mark.thirdparty)


@pytest.fixture(scope="session", autouse=True)
def built_fmus():
    build_fmus.build(FMU_DIR, quiet=True)
    return FMU_DIR


@pytest.fixture(scope="session")
def host(tmp_path_factory):
    """tests/native/fmi_host.c compiled once: a minimal FMI 2.0 co-simulation host in C, no Python."""
    import shutil
    import subprocess
    from pathlib import Path
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        pytest.skip("no C compiler on this machine: the C host cannot be built")
    import fmpy
    out = tmp_path_factory.mktemp("host") / "fmi_host"
    subprocess.run([compiler, "-O1", "-g", "-Wall", f"-I{Path(fmpy.__file__).parent / 'c-code'}",
                    str(ROOT / "tests" / "native" / "fmi_host.c"), "-o", str(out), "-ldl"], check=True)
    return out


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


@pytest.fixture(scope="session")
def built_wheel(tmp_path_factory):
    """The wheel built from the checkout's files as pip builds it (an isolated build environment)."""
    import os
    import sys
    base = tmp_path_factory.mktemp("wheel")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    run_checked([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", base, ROOT], base, env)
    return next(base.glob("auv_heading_cosim-*.whl"))


def _venv_with(tmp_path_factory, requirement: str, name: str) -> dict:
    """A fresh venv with ``requirement`` installed from the package index or pip's cache."""
    import os
    import venv
    from pathlib import Path
    base = tmp_path_factory.mktemp(name)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    folder = base / "venv"
    venv.EnvBuilder(with_pip=True).create(folder)
    python = folder / "bin" / "python"
    run_checked([python, "-m", "pip", "install", "-q", "--disable-pip-version-check", requirement], base, env,
                timeout=1800)
    site = Path(run_checked([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                            base, env).stdout.strip())
    env = {**env, "PATH": f"{folder / 'bin'}:{env.get('PATH', '')}"}
    return {"python": python, "site": site, "env": env, "folder": folder}


@pytest.fixture(scope="session")
def wheel_venv(tmp_path_factory, built_wheel):
    """A fresh venv with this project installed from its wheel with the study's and the
    campaigns' extras, and nothing else of the checkout (about a minute)."""
    return _venv_with(tmp_path_factory, f"{built_wheel}[study]", "wheel-venv")


@pytest.fixture(scope="session")
def wheel_core_venv(tmp_path_factory, built_wheel):
    """The wheel with no extra: what running FMUs and single scenarios needs."""
    return _venv_with(tmp_path_factory, str(built_wheel), "wheel-core-venv")
