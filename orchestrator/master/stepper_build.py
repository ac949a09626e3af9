"""How stepper.c becomes a library: its name (the source's hash and the platform) and the one
compiler command, for the first use on a machine with a compiler (stepper.py) and for the wheel,
which carries it compiled (setup.py loads this file alone, with nothing of the package imported)."""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sysconfig
from pathlib import Path

SOURCE = Path(__file__).with_name("stepper.c")
PREBUILT = Path(__file__).with_name("prebuilt")  # the wheel's


def library_name() -> str:
    digest = hashlib.sha256(SOURCE.read_bytes()).hexdigest()[:16]
    return f"stepper-{digest}-{sysconfig.get_platform()}.so"


def compile_to(target: Path) -> bool:
    """Compile stepper.c into ``target``, atomically; False without a compiler or if it fails."""
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        return False
    target.parent.mkdir(parents=True, exist_ok=True)
    partial = target.with_name(f".{target.name}.{os.getpid()}.partial")
    try:
        subprocess.run([compiler, "-shared", "-fPIC", "-O2", "-fvisibility=hidden", str(SOURCE), "-o", str(partial)],
                       check=True, capture_output=True, timeout=120)
        os.replace(partial, target)  # atomic: another process sees the whole library or none
        return True
    except (OSError, subprocess.SubprocessError):
        partial.unlink(missing_ok=True)
        return False
