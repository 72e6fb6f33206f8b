"""Whole-file operations the package's writers share: write a file or nothing, hash a file."""

from __future__ import annotations

import hashlib
import os
import uuid
from pathlib import Path


def atomic_write_bytes(path: Path, data: bytes, durable: bool = True) -> None:
    """Write `data` to a temporary file beside `path` (fsync'd if `durable`), then rename it over `path`.

    Readers see the old file or the new one, never a part; `durable` also survives a power cut.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    try:
        with open(tmp, "wb") as handle:
            handle.write(data)
            handle.flush()
            if durable:
                os.fsync(handle.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def file_sha256(path: Path) -> str:
    """"sha256:<hex>" of a file's bytes, read in 1 MiB blocks."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return "sha256:" + digest.hexdigest()


CRASH_ENV = "DCBF_ZOO_CRASH_AT"


def crash_point(name: str) -> None:
    """A named moment of a commit. When `$DCBF_ZOO_CRASH_AT` names it, the process dies there at
    once (exit code 75), as a kill would: how the fault-injection tests stop a real writer."""
    if os.environ.get(CRASH_ENV) == name:
        os._exit(75)
