"""Exceptions of the link layer (importable without pymavlink)."""


class LinkError(Exception):
    """Base of link-layer errors."""


class LinkTimeout(LinkError, TimeoutError):
    """No (matching) message arrived before the timeout."""


class DialectError(LinkError):
    """The private dialect could not be generated or loaded."""


class KeyFileError(LinkError, ValueError):
    """A signing key file is missing or malformed; the message names the file."""
