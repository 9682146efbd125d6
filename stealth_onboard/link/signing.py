"""MAVLink 2 signing configuration (pure; applied to a link by ``connection.Connection``)."""

from __future__ import annotations

import hashlib
import string
from dataclasses import dataclass
from pathlib import Path

from stealth_onboard.link.errors import KeyFileError

KEY_LEN = 32


def load_key_file(path: str | Path) -> bytes:
    """Read a 32-byte signing key from ``path``.

    The file holds either exactly 32 raw bytes or 64 hex characters (surrounding whitespace
    allowed). Anything else raises :class:`KeyFileError` naming the file.
    """
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise KeyFileError(f"signing key file {p}: cannot read ({exc.strerror})") from exc
    if len(data) == KEY_LEN:
        return data
    text = data.strip()
    if len(text) == 2 * KEY_LEN and all(chr(c) in string.hexdigits for c in text):
        return bytes.fromhex(text.decode("ascii"))
    raise KeyFileError(
        f"signing key file {p}: expected 32 raw bytes or 64 hex characters, "
        f"got {len(data)} bytes"
    )


def key_from_passphrase(passphrase: str) -> bytes:
    """The key MAVProxy's ``signing setup PASS`` / ``signing key PASS`` uses: sha256(PASS)."""
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


@dataclass(frozen=True, kw_only=True)
class SigningConfig:
    """MAVLink 2 signing for one connection.

    With a key set, incoming unsigned, wrongly signed and MAVLink 1 frames are rejected and
    counted in ``Connection.stats``; outgoing frames are signed when ``sign_outgoing``.
    ``link_id`` (0..255) identifies this link in the signature block.
    """

    key: bytes
    link_id: int = 0
    sign_outgoing: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.key, bytes | bytearray) or len(self.key) != KEY_LEN:
            raise ValueError(f"signing key must be {KEY_LEN} bytes")
        if not 0 <= self.link_id <= 255:
            raise ValueError(f"link_id must be 0..255, got {self.link_id}")

    @classmethod
    def from_key_file(
        cls, path: str | Path, *, link_id: int = 0, sign_outgoing: bool = True
    ) -> SigningConfig:
        """Build a config from a key file (see :func:`load_key_file`)."""
        return cls(key=load_key_file(path), link_id=link_id, sign_outgoing=sign_outgoing)

    def __repr__(self) -> str:  # never print the key
        return f"SigningConfig(key=<{KEY_LEN} bytes>, link_id={self.link_id}, " \
            f"sign_outgoing={self.sign_outgoing})"
