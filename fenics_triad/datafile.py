"""Reading the project's data files (scenes, parameter tables, meshes): size-limited,
regular files only, errors that name the key and the file. Nothing read is run."""

from __future__ import annotations

import os
import stat
import tomllib
from pathlib import Path

from .errors import InputError

__all__ = ["MAX_MESH_BYTES", "MAX_TEXT_BYTES", "describe", "parse_toml", "read_bytes",
           "read_text"]

#: Largest scene, parameter or mesh file read (bytes).
MAX_TEXT_BYTES = 1 << 20
MAX_MESH_BYTES = 1 << 30


def describe(value) -> str:
    """A TOML value for a message: its kind where it is a table, array, date or time,
    else its repr (cut at 40 characters)."""
    import datetime as dt

    for kind, name in ((dict, "a table"), (list, "an array"), (dt.datetime, "a date-time"),
                       (dt.date, "a date"), (dt.time, "a time")):
        if isinstance(value, kind):
            return name
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def read_text(path: str | Path, key: str, limit: int = MAX_TEXT_BYTES) -> str:
    """The UTF-8 text of a regular file below ``limit`` bytes, or InputError naming it."""
    data = read_bytes(path, key, limit)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise InputError(key, f"not UTF-8 text (byte {e.start})", str(path)) from None


def read_bytes(path: str | Path, key: str, limit: int) -> bytes:
    """The bytes of a regular file below ``limit`` bytes, or InputError naming it.

    A FIFO, device or directory is refused before it is opened (reading one could hang
    or never end)."""
    try:
        if "\0" in str(path):
            raise InputError(key, "a path with a NUL character", repr(str(path))[:60])
        st = os.stat(path)
        if not stat.S_ISREG(st.st_mode):
            raise InputError(key, "not a regular file", str(path))
        if st.st_size > limit:
            raise InputError(key, f"file larger than {limit} bytes", str(path))
        with open(path, "rb") as fh:
            data = fh.read(limit + 1)
    except OSError as e:
        raise InputError(key, f"cannot read file ({e.strerror})", str(path)) from None
    if len(data) > limit:
        raise InputError(key, f"file larger than {limit} bytes", str(path))
    return data


def parse_toml(path: Path, key: str) -> dict:
    """A TOML file's data, or InputError naming the file (see :func:`read_text`)."""
    text = read_text(path, key)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError(key, f"malformed TOML ({e})", str(path)) from None
