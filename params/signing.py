"""MAVLink 2 signing keys on disk: one 32-byte secret per file, written as 64
hexadecimal digits and a newline (readable, copyable), owner-only (mode 0600); a raw 32-byte
file is read too. ``tiltgcs key new FILE`` writes one, ``tiltsitl run --signing-key FILE`` and
``tiltgcs --signing-key FILE`` read it. No other part of the project reads key files.
"""

from __future__ import annotations

import os
import secrets
import tempfile

from params.errors import BadInput

KEY_BYTES = 32                       #: MAVLink 2's secret key length


class KeyFileError(BadInput):
    """A key file that cannot be read as a 32-byte secret (the message names the file)."""


def read_key(path: str) -> bytes:
    """The secret of ``path``; KeyFileError naming the file and what is wrong."""
    try:
        with open(path, "rb") as fh:
            raw = fh.read(4097)
    except OSError as exc:
        raise KeyFileError(f"signing key {path}: {exc.strerror}") from None
    if len(raw) == KEY_BYTES and not _is_hex(raw):
        return raw
    text = raw.strip()
    if len(text) == 2 * KEY_BYTES and _is_hex(text):
        return bytes.fromhex(text.decode())
    raise KeyFileError(f"signing key {path}: expected 64 hexadecimal digits (32 bytes; `tiltgcs key new FILE` "
                       f"writes one), found {len(raw)} bytes that are not a key")


def _is_hex(b: bytes) -> bool:
    return all(c in b"0123456789abcdefABCDEF" for c in b)


def new_key() -> bytes:
    """A fresh secret from the operating system's random source (a secret, not a simulation
    draw: it must not be reproducible from a seed)."""
    return secrets.token_bytes(KEY_BYTES)


def write_key(path: str, key: bytes, overwrite: bool = False) -> None:
    """Write ``key`` to ``path`` atomically, mode 0600; FileExistsError unless ``overwrite``."""
    if len(key) != KEY_BYTES:
        raise KeyFileError(f"signing key {path}: a key is {KEY_BYTES} bytes, got {len(key)}")
    if not overwrite and os.path.exists(path):
        raise FileExistsError(f"signing key {path} exists: not overwritten (remove it first)")
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".key-", suffix=".part")
    try:
        os.fchmod(fd, 0o600)
        with os.fdopen(fd, "w") as fh:
            fh.write(key.hex() + "\n")
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
