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


def record_of(library: Path) -> Path:
    """The sha256 of a library compiled into a cache, written beside it once it is whole."""
    return library.with_name(library.name + ".sha256")


def sha256_of(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def verified(library: Path) -> bool | None:
    """A cached library is used only when its bytes are those recorded when it was compiled (a
    truncated file would end the process with SIGBUS when loaded, another one at the first step).
    None: no record (compiled before records were kept), to be compiled again without a word."""
    try:
        recorded = record_of(library).read_text().strip()
    except OSError:
        return None
    try:
        return recorded == sha256_of(library)
    except OSError:
        return False


def compile_to(target: Path) -> bool:
    """Compile stepper.c into ``target``, atomically, with its record beside it; False without a
    compiler or if it fails (a folder that cannot be written included)."""
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        return False
    partial = target.with_name(f".{target.name}.{os.getpid()}.partial")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        subprocess.run([compiler, "-shared", "-fPIC", "-O2", "-fvisibility=hidden", str(SOURCE), "-o", str(partial)],
                       check=True, capture_output=True, timeout=120)
        record = record_of(target).with_name(f".{record_of(target).name}.{os.getpid()}.partial")
        record.write_text(sha256_of(partial) + "\n")
        os.replace(partial, target)  # atomic: another process sees the whole library or none
        os.replace(record, record_of(target))
        return True
    except (OSError, subprocess.SubprocessError):
        partial.unlink(missing_ok=True)
        return False
