"""Datagram transports behind one interface: `udp`, `memory` (tests) and `impaired`
(any transport seen through the network emulator), chosen by name with `create_transport`.
"""

from __future__ import annotations

from wavepeer.transport.base import (
    Address,
    DatagramHandler,
    DatagramTransport,
    TransportStats,
    format_address,
    parse_address,
)
from wavepeer.transport.registry import available_transports, create_transport

__all__ = [
    "Address",
    "DatagramHandler",
    "DatagramTransport",
    "TransportStats",
    "available_transports",
    "create_transport",
    "format_address",
    "parse_address",
]
