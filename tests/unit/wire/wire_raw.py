"""Independent raw-datagram builder for the wire tests (imported as a sibling module)."""

from __future__ import annotations

import struct
import zlib

# Written from docs/PROTOCOL.md, not from wavepeer.wire, so that tests check the module
# against the documented layout rather than against itself.
HEADER_FMT = "<2sBBHHQHHIQQQ"


def raw_datagram(
    kind: int,
    payload: bytes,
    *,
    flags: int = 0,
    version: int = 1,
    magic: bytes = b"WP",
    session: int = 1,
    sender: int = 0,
    receiver: int = 1,
    hold_ns: int = 0,
    seq: int = 0,
    timestamp_ns: int = 0,
    echo_seq: int = 0,
    length: int | None = None,
    mac: bytes = b"",
    crc: int | None = None,
) -> bytes:
    """Header + payload + mac + CRC32, with any field forced to any value."""
    total = 48 + len(payload) + len(mac) + 4
    head = struct.pack(
        HEADER_FMT,
        magic,
        version,
        kind,
        flags,
        total if length is None else length,
        session,
        sender,
        receiver,
        hold_ns,
        seq,
        timestamp_ns,
        echo_seq,
    )
    body = head + payload + mac
    return body + struct.pack("<I", zlib.crc32(body) if crc is None else crc)


def wave_payload(
    channels: list[tuple[int, list[float]]], *, dof: int, step: int = 0, n: int | None = None
) -> bytes:
    """WAVE payload: step, dof, n_channels, then per channel id + 3*dof float64."""
    out = struct.pack("<QBB", step, dof, len(channels) if n is None else n)
    for cid, values in channels:
        out += struct.pack("<B", cid) + struct.pack(f"<{len(values)}d", *values)
    return out


def hello_payload(
    *,
    versions: int = 0b10,
    n_peers: int = 2,
    dof: int = 1,
    scheme: int = 2,
    link: int = 1,
    recon: int = 1,
    scenario: int = 1,
    f_ctrl: int = 1000,
    f_pkt: int = 128,
    params_hash: bytes = bytes(32),
    start: int = 0,
    ack: tuple[int, int] | None = None,
) -> bytes:
    out = struct.pack(
        "<HHBBBBBII32sQ",
        versions,
        n_peers,
        dof,
        scheme,
        link,
        recon,
        scenario,
        f_ctrl,
        f_pkt,
        params_hash,
        start,
    )
    if ack is not None:
        out += struct.pack("<QQ", *ack)
    return out


KEY = bytes(range(32))  # the key of the documented MAC test vector
