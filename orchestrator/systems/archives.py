"""Unpacking .ssp and .fmu archives safely: bounded in size, entry count and compression ratio,
no path that leaves the target folder, no entry that collides with another; a refusal says which
limit and how to raise it. The limits are far above any real system or FMU:

    ORCHESTRATOR_MAX_UNPACKED_MB   total uncompressed size      (default 2048 MB)
    ORCHESTRATOR_MAX_ENTRIES       number of entries            (default 20000)
    ORCHESTRATOR_MAX_RATIO         uncompressed / compressed of any entry over 1 MB (default 200)
"""
from __future__ import annotations

import os
import zipfile
from pathlib import Path


class ArchiveRefused(ValueError):
    pass


def limits() -> tuple[int, int, float]:
    def number(name, default, kind):
        text = os.environ.get(name)
        try:
            return kind(text) if text else default
        except ValueError:
            raise ArchiveRefused(f"{name}={text!r}: valid is a number") from None
    return (number("ORCHESTRATOR_MAX_UNPACKED_MB", 2048, float) * 1024 * 1024,
            number("ORCHESTRATOR_MAX_ENTRIES", 20000, int), number("ORCHESTRATOR_MAX_RATIO", 200.0, float))


def check(archive: zipfile.ZipFile, name: str) -> list[zipfile.ZipInfo]:
    """The archive's entries, or ``ArchiveRefused`` if it breaks a limit or has an unsafe path."""
    max_bytes, max_entries, max_ratio = limits()
    infos = archive.infolist()
    if len(infos) > max_entries:
        raise ArchiveRefused(f"{name}: {len(infos)} entries, more than {max_entries} "
                             f"(ORCHESTRATOR_MAX_ENTRIES raises the limit)")
    total = 0
    seen_files, seen_dirs = set(), set()
    for info in infos:
        total += info.file_size
        if total > max_bytes:
            raise ArchiveRefused(f"{name}: unpacks to more than {max_bytes / 2**20:.0f} MB "
                                 f"(ORCHESTRATOR_MAX_UNPACKED_MB raises the limit)")
        if info.file_size > 2**20 and info.file_size > max_ratio * max(1, info.compress_size):
            raise ArchiveRefused(f"{name}: {info.filename} is compressed {info.file_size / max(1, info.compress_size):.0f}:1, "
                                 f"more than {max_ratio:g}:1 (ORCHESTRATOR_MAX_RATIO raises the limit)")
        parts = Path(info.filename.replace("\\", "/")).parts
        if not parts or info.filename.startswith("/") or ".." in parts or "\x00" in info.filename:
            raise ArchiveRefused(f"{name}: entry {info.filename!r} points outside the archive's folder")
        path = "/".join(parts)
        if (info.external_attr >> 16) & 0o170000 == 0o120000:
            raise ArchiveRefused(f"{name}: entry {info.filename!r} is a symbolic link, which is not unpacked")
        parents = {"/".join(parts[:k]) for k in range(1, len(parts))}
        if parents & seen_files or (not info.is_dir() and path in seen_dirs):
            raise ArchiveRefused(f"{name}: entry {info.filename!r} collides with another entry")
        (seen_dirs if info.is_dir() else seen_files).add(path)
        seen_dirs |= parents
    return infos


def unpack(archive_path: Path, target: Path) -> Path:
    """Unpack ``archive_path`` into ``target`` within the limits; ``ArchiveRefused`` otherwise."""
    try:
        with zipfile.ZipFile(archive_path) as z:
            check(z, str(archive_path))
            z.extractall(target)
    except zipfile.BadZipFile as err:
        raise ArchiveRefused(f"{archive_path}: not a zip archive ({err})") from None
    except OSError as err:
        raise ArchiveRefused(f"{archive_path}: cannot be unpacked into {target}: {err}") from None
    return target
