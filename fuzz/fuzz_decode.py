"""Coverage-guided fuzz target for `wavepeer.wire.decode` (atheris, the `fuzz` extra).

Run: `python fuzz/fuzz_decode.py -max_total_time=60` (atheris/libFuzzer options).
Without atheris: `python fuzz/fuzz_decode.py [N]` runs the same checks on N seeded random
inputs, so the target stays runnable everywhere.

Properties checked on every input: decode raises nothing but DecodeError, and any datagram it
accepts re-encodes to the identical bytes. Half of the inputs are a valid packet mutated and
then given a correct length and CRC, so the fuzzer reaches the payload checks past the CRC.
"""

from __future__ import annotations

import hashlib
import random
import struct
import sys
import zlib

from wavepeer.core.samples import ChannelSample
from wavepeer.errors import DecodeError
from wavepeer.wire import WavePacket, decode, encode

KEY = bytes(range(32))
SEEDS = [
    encode(
        WavePacket(
            1,
            0,
            1,
            5,
            123,
            40,
            dof,
            tuple(ChannelSample(c, (0.5,) * dof, (0.25,) * dof, (0.125,) * dof) for c in range(n)),
            4,
            1000,
        ),
        key,
    )
    for dof in (1, 3)
    for n in (1, 3)
    for key in (None, KEY)
]


def _fix_framing(data: bytes, key: bytes | None) -> bytes:
    """Set the length field, MAC (when flagged and keyed) and CRC so decode gets past them."""
    if len(data) < 52:
        return data
    body = data[:6] + struct.pack("<H", len(data)) + data[8:-4]
    if key is not None and body[4] & 1 and len(body) >= 64:
        tag = hashlib.blake2b(body[:-16], key=key, digest_size=16).digest()
        body = body[:-16] + tag
    return body + struct.pack("<I", zlib.crc32(body))


def _mutate(seed: bytes, edits: bytes) -> bytes:
    """Apply up to 8 edits of 3 bytes each (u16 position, xor mask) to a copy of seed."""
    out = bytearray(seed)
    for i in range(0, min(len(edits) - 2, 24), 3):
        pos = int.from_bytes(edits[i : i + 2], "little") % len(out)
        out[pos] ^= edits[i + 2] or 1
    return bytes(out)


def check(data: bytes) -> None:
    """One fuzz input. Byte 0 selects the mode: bit 0 mutate a seed (else raw bytes),
    bits 1-3 which seed, bit 7 decode with the key; the rest is the datagram or the edits."""
    if not data:
        return
    mode, rest = data[0], data[1:]
    key = KEY if mode & 0x80 else None
    if mode & 1:
        seed = SEEDS[(mode >> 1) % len(SEEDS)]
        rest = _fix_framing(_mutate(seed, rest), key)
    try:
        pkt = decode(rest, key)
    except DecodeError:
        return
    again = encode(pkt, key)
    if again != rest:
        raise AssertionError(f"accepted {rest.hex()} but re-encodes to {again.hex()}")


def main(argv: list[str]) -> None:
    try:
        import atheris
    except ImportError:
        n = int(argv[1]) if len(argv) > 1 and argv[1].isdigit() else 100_000
        rng = random.Random(0)
        for _ in range(n):
            mode = rng.getrandbits(8)
            size = rng.randrange(1, 10) * 3 if mode & 1 else rng.randrange(0, 400)
            check(bytes([mode]) + rng.randbytes(size))
        return
    atheris.Setup(argv, lambda data: check(bytes(data)))
    atheris.Fuzz()


if __name__ == "__main__":
    main(sys.argv)
