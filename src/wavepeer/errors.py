"""Exception hierarchy: one class per kind of fault, split by who is at fault.

`ConfigError` and its children mean the caller asked for something impossible;
`ProtocolError` children mean bytes from the network were bad (the runtime counts and
drops those, it never lets them escape).
"""

from __future__ import annotations


class WavepeerError(Exception):
    """Base of every error raised on purpose by wavepeer."""


class ConfigError(WavepeerError, ValueError):
    """A parameter, option or configuration file is invalid."""


class StabilityError(ConfigError):
    """A configuration lies beyond the measured stability bound of the integrator."""


class NetemSpecError(ConfigError):
    """A network-emulator specification string or option cannot be parsed."""


class ProtocolError(WavepeerError):
    """Base of wire-protocol errors."""


class EncodeError(ProtocolError, ValueError):
    """A packet cannot be represented in the wire format (the local caller's fault)."""


class DecodeError(ProtocolError):
    """Bytes from the network are not a valid packet (the remote sender's fault).

    `reason` names the cause (a `wavepeer.wire.DecodeReason` value) so that drops can
    be counted by reason.
    """

    def __init__(self, reason: object, detail: str = "") -> None:
        self.reason = reason
        self.detail = detail
        name = getattr(reason, "value", reason)
        super().__init__(f"{name}: {detail}" if detail else str(name))


class TransportError(WavepeerError):
    """A datagram transport cannot be created or used."""


class SessionError(WavepeerError):
    """A live session could not be established or was refused."""


class RecordingError(WavepeerError):
    """A recording file is missing, malformed or of an unknown schema."""


class NetemOptionError(NetemSpecError):
    """One option of the short netem form (delay=, loss=, ...) is invalid.

    `option` is the keyword name (e.g. "jitter") so that a CLI can point at the flag
    (`click.BadParameter(err.message, param_hint="--jitter")`).
    """

    def __init__(self, option: str, message: str) -> None:
        self.option = option
        self.message = message
        super().__init__(f"{option}: {message}")


class KeyFileError(ConfigError):
    """A pre-shared key file is missing, malformed, of the wrong length or too widely readable.

    `path` names the file so that a CLI can point at it.
    """

    def __init__(self, path: str, message: str) -> None:
        self.path = path
        self.message = message
        super().__init__(f"{path}: {message}")
