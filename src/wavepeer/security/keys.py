"""Pre-shared session keys: generation and key files (one line of hex text).

The key is all that separates a peer from a stranger who wants to push on someone's hand,
so a key file that other local users can read is refused, not merely warned about: a
warning scrolls past in logs that are quiet by default, and OpenSSH refuses private keys
with loose modes for the same reason. `allow_insecure=True` exists for platforms without
POSIX modes and for secrets mounted read-only by an orchestrator at 0644.
"""

from __future__ import annotations

import hashlib
import os
import secrets
import stat
from pathlib import Path
from typing import Final

from wavepeer.errors import ConfigError, KeyFileError

__all__ = [
    "DEFAULT_KEY_BYTES",
    "KEY_MAX_BYTES",
    "KEY_MIN_BYTES",
    "check_key",
    "format_key",
    "generate_key",
    "key_fingerprint",
    "load_key_file",
    "parse_key",
    "write_key_file",
]

KEY_MIN_BYTES: Final = 16  # 128 bits: below this a key can be searched
KEY_MAX_BYTES: Final = 64  # BLAKE2b's key limit
DEFAULT_KEY_BYTES: Final = 32
_MAX_FILE_BYTES: Final = 1024  # a key file is one line of at most 128 hex digits
_LOOSE_MODE_BITS: Final = 0o077  # any access for group or other


def generate_key(nbytes: int = DEFAULT_KEY_BYTES) -> bytes:
    """A fresh random key from the OS CSPRNG (`secrets`)."""
    if not isinstance(nbytes, int) or not KEY_MIN_BYTES <= nbytes <= KEY_MAX_BYTES:
        raise ConfigError(f"key size must be {KEY_MIN_BYTES}..{KEY_MAX_BYTES} bytes, got {nbytes!r}")
    return secrets.token_bytes(nbytes)


def check_key(key: bytes, where: str = "<key>") -> bytes:
    """Return `key` if it is bytes of an acceptable length, else raise KeyFileError."""
    if not isinstance(key, bytes):
        raise KeyFileError(where, f"a key must be bytes, got {type(key).__name__}")
    if not KEY_MIN_BYTES <= len(key) <= KEY_MAX_BYTES:
        raise KeyFileError(
            where, f"key is {len(key)} bytes; it must be {KEY_MIN_BYTES}..{KEY_MAX_BYTES} bytes"
        )
    return key


def format_key(key: bytes) -> str:
    """The key file text: lowercase hex and a newline."""
    return check_key(key).hex() + "\n"


def parse_key(text: str, where: str = "<key>") -> bytes:
    """Key file text -> key bytes: one line of hex digits (surrounding whitespace ignored)."""
    body = text.strip()
    if not body:
        raise KeyFileError(where, "key file is empty")
    if "\n" in body or "\r" in body:
        raise KeyFileError(where, "key file must hold one line of hex digits")
    if len(body) % 2:
        raise KeyFileError(where, f"odd number of hex digits ({len(body)})")
    try:
        key = bytes.fromhex(body)
    except ValueError:
        raise KeyFileError(where, "key file is not hex text (expected 0-9, a-f)") from None
    return check_key(key, where)


def key_fingerprint(key: bytes) -> str:
    """A short public name of a key (8 bytes of BLAKE2b), safe to log: two peers can compare
    fingerprints to find a key mismatch without ever printing the key."""
    return hashlib.blake2b(key, digest_size=8, person=b"wavepeer-keyid").hexdigest()


def load_key_file(path: str | os.PathLike[str], *, allow_insecure: bool = False) -> bytes:
    """Read a key file written by `write_key_file` / `wavepeer keygen`.

    Raises KeyFileError naming the file: missing, not a regular file, unreadable, too
    large, not one line of hex, a key outside 16..64 bytes, or (on POSIX, unless
    `allow_insecure`) a mode that gives group or other any access.
    """
    p = Path(path)
    where = str(p)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise KeyFileError(where, "key file does not exist (create one with `wavepeer keygen`)") from None
    except OSError as exc:
        raise KeyFileError(where, f"cannot stat key file: {exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        raise KeyFileError(where, "not a regular file")
    if os.name == "posix" and not allow_insecure and st.st_mode & _LOOSE_MODE_BITS:
        raise KeyFileError(
            where,
            f"key file mode {stat.S_IMODE(st.st_mode):04o} lets other users read or replace it; "
            f"run `chmod 600 {where}`",
        )
    try:
        with open(p, "rb") as f:
            raw = f.read(_MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise KeyFileError(where, f"cannot read key file: {exc.strerror or exc}") from None
    if len(raw) > _MAX_FILE_BYTES:
        raise KeyFileError(where, f"key file is larger than {_MAX_FILE_BYTES} bytes")
    try:
        text = raw.decode("ascii")
    except UnicodeDecodeError:
        raise KeyFileError(where, "key file is not hex text (non-ASCII bytes)") from None
    return parse_key(text, where)


def write_key_file(
    path: str | os.PathLike[str], key: bytes | None = None, *, force: bool = False
) -> bytes:
    """Write `key` (default: a new one) to `path` with mode 0600 and return it.

    Refuses to replace an existing file unless `force`. The file is created with mode 0600
    from the start (never briefly readable); with `force`, a temporary file in the same
    directory is renamed over the old one, so the old file's mode cannot leak.
    """
    key = generate_key() if key is None else check_key(key, str(path))
    p = Path(path)
    where = str(p)
    data = format_key(key).encode("ascii")
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
    target = p
    if force:
        target = p.with_name(f".{p.name}.{secrets.token_hex(4)}.tmp")
    try:
        fd = os.open(target, flags, 0o600)
    except FileExistsError:
        raise KeyFileError(where, "file exists; pass --force to replace it") from None
    except OSError as exc:
        raise KeyFileError(where, f"cannot create key file: {exc.strerror or exc}") from None
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        if os.name == "posix":
            os.chmod(target, 0o600)  # a umask cannot widen it, but be explicit
        if force:
            os.replace(target, p)
    except OSError as exc:
        if force:
            target.unlink(missing_ok=True)
        raise KeyFileError(where, f"cannot write key file: {exc.strerror or exc}") from None
    return key
