"""Whole-file operations the package's writers share: write a file or nothing, make a name durable, hash a file."""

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


def fsync_path(path: Path) -> None:
    """fsync one file or folder (a folder's fsync makes the names in it durable)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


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


def read_yaml(text: str, where: str):
    """YAML as the safe loader reads it, but refusing aliases (`*name`): a card is plain data, and an
    alias is how a few kilobytes expand to gigabytes (a "billion laughs"). ValueError naming
    `where` and the line of the first alias, or of any other YAML error."""
    import yaml

    class NoAliases(yaml.SafeLoader):
        def compose_node(self, parent, index):
            if self.check_event(yaml.AliasEvent):
                event = self.peek_event()
                raise ValueError(f"{where}: YAML alias *{event.anchor} at line {event.start_mark.line + 1}; cards may not use aliases")
            return super().compose_node(parent, index)

    try:
        return yaml.load(text, Loader=NoAliases)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as error:
        raise ValueError(f"{where}: not valid YAML ({' '.join(str(error).split())})") from None
    except RecursionError:
        raise ValueError(f"{where}: YAML nested too deeply to be a card") from None
