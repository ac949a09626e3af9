"""The wheel carries the native layer compiled (pyproject.toml has the rest of the metadata): no
user needs a C compiler to build, run or export the FMUs (docs/interop.md, "No compiler on the
user's machine").

When the wheel is built, ``build_py`` compiles, for this platform and this Python:
- the FMUs' native layer (the loader, the FMI-to-Python layer, the model process of out of
  process) into components/fmukit/native/prebuilt/linux64/, with a record of the sources and the Python
  it was built from (components/fmukit/workarounds.py uses it only when both match);
- the master's C stepping loop into orchestrator/master/prebuilt/, named by its source's hash.
The wheel is then tagged for this Python and platform (cp311-cp311-linux_x86_64). Where no
compiler is found at build time the wheel is built without them, and says so; an editable install
compiles them at first use, as a checkout does.
"""
from __future__ import annotations

import importlib.util
import sys
import sysconfig
from pathlib import Path

from setuptools import Distribution, setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent


def _module(path: Path):
    """One file of the project, loaded alone: the package's imports are not needed to build it."""
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class BuildWithNativeLayer(build_py):
    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):
            return  # a checkout compiles at first use
        if sysconfig.get_platform() != "linux-x86_64":
            print("setup.py: no native layer for this platform is built (linux-x86_64 only)", file=sys.stderr)
            return
        native = _module(HERE / "components" / "fmukit" / "workarounds.py")
        stepper = _module(HERE / "orchestrator" / "master" / "stepper_build.py")
        found = native._compiler_and_headers()
        if found is None:
            print("setup.py: no C compiler with the FMI and Python headers: the wheel carries no native layer "
                  "(its users then need a compiler)", file=sys.stderr)
            return
        built = Path(self.build_lib)
        out = built / "components" / "fmukit" / "native" / "prebuilt" / native.NATIVE_PLATFORM
        out.mkdir(parents=True, exist_ok=True)
        native.compile_native_layer(HERE / "components" / "fmukit" / "native", out, *found)
        (out / native.PREBUILT_RECORD).write_text(
            f"{native.native_sources_digest(HERE / 'components' / 'fmukit' / 'native')}\n"
            f"# the sources' hash and Python {sys.version_info.major}.{sys.version_info.minor}: "
            f"components/fmukit/workarounds.py native_sources_digest\n")
        target = built / "orchestrator" / "master" / "prebuilt" / stepper.library_name()
        target.parent.mkdir(parents=True, exist_ok=True)
        if not stepper.compile_to(target):
            print("setup.py: the C stepper did not compile: the wheel carries none", file=sys.stderr)


class BinaryDistribution(Distribution):
    def has_ext_modules(self):
        return True  # binaries for this Python and platform inside: a platform wheel, installed as such


setup(cmdclass={"build_py": BuildWithNativeLayer}, distclass=BinaryDistribution)
