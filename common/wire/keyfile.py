"""Pre-shared keys: 32 random bytes, stored as 64 hex digits in a file only its owner may read.

``tdpa keygen FILE`` writes one; ``--key-file FILE`` (or ``TDPA_KEY_FILE``) gives it to a node.
"""

from __future__ import annotations

import os
import secrets
import stat
from pathlib import Path

from common.errors import ConfigError, LocalError

KEY_BYTES = 32
KEY_FILE_ENV = "TDPA_KEY_FILE"


def generate_key() -> bytes:
    """A fresh key from the OS's CSPRNG, shape: 32 bytes."""
    return secrets.token_bytes(KEY_BYTES)


def write_key(path: Path, key: bytes, *, overwrite: bool = False) -> Path:
    """Write ``key`` as hex to ``path`` with mode 0600 (created that way, never world-readable)."""
    if len(key) != KEY_BYTES:
        raise LocalError(f"a key has {KEY_BYTES} bytes, got {len(key)}")
    flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC | (0 if overwrite else os.O_EXCL)
    try:
        fd = os.open(path, flags, 0o600)
    except FileExistsError:
        raise ConfigError(f"key file {path} exists; pass --force to replace it") from None
    except OSError as exc:
        raise ConfigError(f"cannot write key file {path}: {exc.strerror}") from None
    with os.fdopen(fd, "w") as f:
        f.write(key.hex() + "\n")
    return path


def read_key(path: Path) -> bytes:
    """The key in ``path``; a file that others may read or write is refused, as ssh refuses one."""
    try:
        mode = os.stat(path).st_mode
        text = Path(path).read_text(encoding="ascii", errors="replace").strip()
    except OSError as exc:
        raise ConfigError(f"cannot read key file {path}: {exc.strerror}") from None
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise ConfigError(f"key file {path} is accessible by others (mode {stat.S_IMODE(mode):o}); "
                          f"run: chmod 600 {path}")
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b""
    if len(key) != KEY_BYTES:
        raise ConfigError(f"key file {path} must hold {2 * KEY_BYTES} hex digits (make one with: tdpa keygen FILE)")
    return key


def security_from_options(key_file: Path | None, *, insecure: bool, encrypt: bool):
    """The :class:`~common.wire.envelope.Security` of a node's command line: ``--key-file`` (or
    ``TDPA_KEY_FILE``), ``--insecure``, ``--encrypt``."""
    from common.wire.envelope import Security

    if insecure:
        if encrypt:
            raise ConfigError("--insecure and --encrypt exclude each other")
        return Security("insecure")
    if key_file is None:
        raise ConfigError(f"packets are authenticated: give --key-file FILE or set {KEY_FILE_ENV} "
                          "(make one with: tdpa keygen FILE), or pass --insecure")
    return Security("encrypt" if encrypt else "mac", read_key(key_file))
