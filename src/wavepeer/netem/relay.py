"""The relay behind `wavepeer netem`: UDP in on a listen socket, through the emulator model,
out of the same socket to a target, on time.

Each route is one direction, LISTEN -> TARGET (peers address each other through the relay;
a reply needs its own route). One engine thread owns every socket: it waits in `select`
until shortly before the next due time, then spins while polling the sockets, and sends
with a plain `socket.sendto`. Doing receive and send in the same thread means no GIL hand-off
between them and arrival times taken the moment `recvfrom` returns. See docs/RELAY.md for
the measurements behind this choice.

`Relay` is the asyncio face (start/stop/stats) used by the CLI, the tests and `wavepeer run`.
"""

from __future__ import annotations

import asyncio
import contextlib
import heapq
import itertools
import os
import select
import socket
import threading
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from types import TracebackType
from typing import Any, Self

from wavepeer.errors import ConfigError, TransportError
from wavepeer.logs import get_logger
from wavepeer.netem.model import NetemModel, derive_seed, flip_bit
from wavepeer.netem.spec import NetemSpec
from wavepeer.netem.timing import DEFAULT_SPIN_NS, DelayRecorder, configure_realtime_thread
from wavepeer.transport.base import Address, format_address, parse_address

_log = get_logger("wavepeer.netem.relay")

DEFAULT_ROUTES: tuple[tuple[str, str], ...] = (
    ("127.0.0.1:9101", "127.0.0.1:9002"),
    ("127.0.0.1:9102", "127.0.0.1:9001"),
)
"""The bare `wavepeer netem` routes: the two directions of the default `wavepeer serve` pair
(peer 1 on 9001 sends to 9101 to reach peer 2 on 9002; peer 2 sends to 9102 to reach 9001)."""

MAX_DATAGRAM = 65535
_RECV_BATCH = 64


@dataclass(frozen=True, slots=True)
class RouteConfig:
    """One direction: datagrams arriving at `listen` go, impaired by `spec`, to `target`."""

    listen: Address
    target: Address
    spec: NetemSpec
    name: str = ""

    @property
    def label(self) -> str:
        """`name`, or "LISTEN->TARGET"."""
        return self.name or f"{format_address(self.listen)}->{format_address(self.target)}"


@dataclass(slots=True)
class _Route:
    cfg: RouteConfig
    sock: socket.socket
    model: NetemModel
    listen: Address
    received: int = 0
    bytes_received: int = 0
    forwarded: int = 0
    bytes_forwarded: int = 0
    send_errors: int = 0
    receive_errors: int = 0
    overflow: int = 0
    discarded: int = 0
    pending: int = 0
    errors: DelayRecorder = field(default_factory=DelayRecorder)


def _model_stats(model: NetemModel) -> dict[str, Any]:
    return asdict(model.stats)


class Relay:
    """An in-process network emulator relay over real UDP sockets.

    `capacity` and `max_pending_bytes` bound what may wait for its due time (a flood is
    dropped and counted as `overflow`, never queued without bound). `spin_ns` is how long
    before a due time the engine stops sleeping and spins; `realtime` asks for SCHED_FIFO
    and 1 ns timer slack for the engine thread (falls back quietly when not permitted).
    Route i gets the model seed `derive_seed(seed, "route", i)`: reproducible route by route.
    """

    def __init__(
        self,
        routes: Sequence[RouteConfig],
        *,
        seed: int = 0,
        spin_ns: int = DEFAULT_SPIN_NS,
        capacity: int = 65536,
        max_pending_bytes: int = 64 << 20,
        realtime: bool = True,
    ) -> None:
        if not routes:
            raise ConfigError("a relay needs at least one route")
        listens = [r.listen for r in routes]
        dup = {a for a in listens if listens.count(a) > 1 and a[1] != 0}
        if dup:
            raise ConfigError(f"listen address used by two routes: {sorted(dup)}")
        if spin_ns < 0 or capacity < 1 or max_pending_bytes < 1:
            raise ConfigError("spin_ns must be >= 0, capacity and max_pending_bytes >= 1")
        self.configs = list(routes)
        self.seed = seed
        self.spin_ns = spin_ns
        self.capacity = capacity
        self.max_pending_bytes = max_pending_bytes
        self.realtime = realtime
        self._routes: list[_Route] = []
        self._thread: threading.Thread | None = None
        self._stopping = False
        self._wake_r: socket.socket | None = None
        self._wake_w: socket.socket | None = None
        self._t_start = 0.0
        self._t_stop: float | None = None
        self._cpu_start = 0.0
        self._cpu_stop: float | None = None
        self._heap: list[tuple[int, int, bytes, _Route]] = []
        self._pending_bytes = 0
        self._seq = itertools.count()
        self.thread_info: dict[str, Any] = {}
        self.engine_error: BaseException | None = None

    # -- lifecycle ------------------------------------------------------------------------
    async def start(self) -> None:
        """Bind every listen socket (TransportError if one is taken) and start the engine."""
        if self._thread is not None:
            return
        routes: list[_Route] = []
        try:
            for i, cfg in enumerate(self.configs):
                sock = _bind_udp(cfg.listen)
                name = sock.getsockname()
                routes.append(
                    _Route(
                        cfg,
                        sock,
                        NetemModel(cfg.spec, derive_seed(self.seed, "route", i)),
                        (str(name[0]), int(name[1])),
                    )
                )
        except BaseException:
            for r in routes:
                r.sock.close()
            raise
        self._routes = routes
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._stopping = False
        self._t_start = time.monotonic()
        self._cpu_start = time.process_time()
        self._t_stop = self._cpu_stop = None
        self._thread = threading.Thread(target=self._engine, name="wavepeer-relay", daemon=True)
        self._thread.start()
        _log.debug("relay started", routes=[r.cfg.label for r in routes])

    async def stop(self) -> None:
        """Stop the engine, close the sockets; datagrams still pending are counted `discarded`."""
        thread = self._thread
        if thread is None:
            return
        self._stopping = True
        if self._wake_w is not None:
            with contextlib.suppress(OSError):
                self._wake_w.send(b"x")
        await asyncio.get_running_loop().run_in_executor(None, thread.join, 5.0)
        self._thread = None
        self._t_stop = time.monotonic()
        self._cpu_stop = time.process_time()
        for _, _, _, route in self._heap:
            route.discarded += 1
            route.pending -= 1
        self._heap.clear()
        self._pending_bytes = 0
        for r in self._routes:
            r.sock.close()
        for s in (self._wake_r, self._wake_w):
            if s is not None:
                s.close()
        self._wake_r = self._wake_w = None
        _log.debug("relay stopped")

    async def __aenter__(self) -> Self:
        await self.start()
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        await self.stop()

    @property
    def running(self) -> bool:
        """True while the engine thread runs."""
        return self._thread is not None and self._thread.is_alive()

    @property
    def listen_addresses(self) -> list[Address]:
        """Bound listen addresses, route by route (resolves port 0)."""
        return [r.listen for r in self._routes]

    # -- the engine thread -----------------------------------------------------------------
    def _engine(self) -> None:
        try:
            if self.realtime:
                self.thread_info = configure_realtime_thread()
            self._engine_loop()
        except BaseException as e:  # pragma: no cover - a bug; keep it visible in stats
            self.engine_error = e
            _log.exception("relay engine failed")

    def _engine_loop(self) -> None:
        assert self._wake_r is not None
        wake = self._wake_r
        socks: list[socket.socket] = [r.sock for r in self._routes]
        by_fd = {r.sock.fileno(): r for r in self._routes}
        fds = [*socks, wake]
        heap = self._heap
        spin = self.spin_ns
        mono = time.monotonic_ns
        sel = select.select
        while not self._stopping:
            if heap:
                rem = heap[0][0] - mono()
                if rem <= spin:
                    # Spin to the head's due time, still taking arrivals as they come.
                    while True:
                        ready = sel(socks, (), (), 0)[0]
                        if ready:
                            self._receive(ready, by_fd)
                        if mono() >= heap[0][0]:
                            break
                    self._send_due()
                    continue
                timeout: float | None = (rem - spin) / 1e9
            else:
                timeout = None
            try:
                ready = sel(fds, (), (), timeout)[0]
            except InterruptedError:  # pragma: no cover - PEP 475 retries; belt and braces
                continue
            if not ready:
                continue
            if wake in ready:
                with contextlib.suppress(OSError):
                    wake.recv(64)
                ready = [s for s in ready if s is not wake]
            if ready:
                self._receive(ready, by_fd)

    def _receive(self, ready: list[socket.socket], by_fd: dict[int, _Route]) -> None:
        mono = time.monotonic_ns
        for sock in ready:
            route = by_fd[sock.fileno()]
            for _ in range(_RECV_BATCH):
                try:
                    data = sock.recv(MAX_DATAGRAM)
                except BlockingIOError:
                    break
                except OSError:
                    route.receive_errors += 1
                    break
                now = mono()
                route.received += 1
                route.bytes_received += len(data)
                d = route.model.decide(now, len(data))
                for due, bit in zip(d.deliver_at_ns, d.corrupt_bits, strict=True):
                    payload = data if bit is None else flip_bit(data, bit)
                    self._schedule(route, due, payload)

    def _schedule(self, route: _Route, due: int, payload: bytes) -> None:
        heap = self._heap
        if (not heap or heap[0][0] > due) and due <= time.monotonic_ns():
            self._send(route, payload, due)
            return
        if (
            len(heap) >= self.capacity
            or self._pending_bytes + len(payload) > self.max_pending_bytes
        ):
            route.overflow += 1
            return
        heapq.heappush(heap, (due, next(self._seq), payload, route))
        self._pending_bytes += len(payload)
        route.pending += 1

    def _send_due(self) -> None:
        heap = self._heap
        mono = time.monotonic_ns
        while heap and heap[0][0] <= mono():
            due, _, payload, route = heapq.heappop(heap)
            self._pending_bytes -= len(payload)
            route.pending -= 1
            self._send(route, payload, due)

    def _send(self, route: _Route, payload: bytes, due: int) -> None:
        try:
            route.sock.sendto(payload, route.cfg.target)
        except OSError:
            # Full socket buffer or an ICMP error reported late: the datagram is lost.
            route.send_errors += 1
            return
        route.errors.add(time.monotonic_ns() - due)
        route.forwarded += 1
        route.bytes_forwarded += len(payload)

    # -- stats ---------------------------------------------------------------------------
    def stats(self) -> dict[str, Any]:
        """Totals, per-route counters and the delay error (|achieved - requested|, in us).

        `delay_error_us` percentiles are of the absolute error; `mean_signed`, `min_signed`
        and `max_signed` keep the sign (positive = sent late). The error is measured from the
        model's requested time to the moment `sendto` returned.
        """
        routes_out: list[dict[str, Any]] = []
        total_err = DelayRecorder(1)
        keys = (
            "received",
            "forwarded",
            "dropped",
            "duplicated",
            "reordered",
            "corrupted",
            "overflow",
            "send_errors",
            "receive_errors",
            "discarded",
        )
        totals = dict.fromkeys(keys, 0)
        for r in self._routes:
            ms = _model_stats(r.model)
            dropped_model = int(ms.get("dropped_loss", 0)) + int(ms.get("dropped_queue", 0))
            entry: dict[str, Any] = {
                "name": r.cfg.name or f"{format_address(r.listen)}->{format_address(r.cfg.target)}",
                "listen": format_address(r.listen),
                "target": format_address(r.cfg.target),
                "spec": str(r.cfg.spec),
                "received": r.received,
                "bytes_received": r.bytes_received,
                "forwarded": r.forwarded,
                "bytes_forwarded": r.bytes_forwarded,
                "dropped": dropped_model + r.overflow + r.send_errors,
                "dropped_loss": int(ms.get("dropped_loss", 0)),
                "dropped_queue": int(ms.get("dropped_queue", 0)),
                "duplicated": int(ms.get("duplicated", 0)),
                "reordered": int(ms.get("reordered", 0)),
                "corrupted": int(ms.get("corrupted", 0)),
                "overflow": r.overflow,
                "send_errors": r.send_errors,
                "receive_errors": r.receive_errors,
                "discarded": r.discarded,
                "pending": r.pending,
                "delay_error_us": r.errors.summary_us(),
                "model": ms,
            }
            for k in keys:
                totals[k] += int(entry[k])
            routes_out.append(entry)
            total_err = total_err.merge(r.errors) if total_err.count else _copy_recorder(r.errors)
        t_end = self._t_stop if self._t_stop is not None else time.monotonic()
        cpu_end = self._cpu_stop if self._cpu_stop is not None else time.process_time()
        wall = max(t_end - self._t_start, 1e-9) if self._t_start else 0.0
        cpu = cpu_end - self._cpu_start if self._t_start else 0.0
        return {
            **totals,
            "delay_error_us": total_err.summary_us(),
            "delay_error_kind": "abs(sent - requested); *_signed keep the sign",
            "routes": routes_out,
            "duration_s": round(wall, 3),
            "cpu_seconds": round(cpu, 3),
            "cpu_percent": round(100.0 * cpu / wall, 1) if wall else 0.0,
            "spin_us": self.spin_ns / 1e3,
            "thread": dict(self.thread_info),
            "engine_error": repr(self.engine_error) if self.engine_error else None,
            "pid": os.getpid(),
        }


def _copy_recorder(r: DelayRecorder) -> DelayRecorder:
    empty = DelayRecorder(1)
    return r.merge(empty)


def _bind_udp(addr: Address) -> socket.socket:
    host, port = addr
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
    except OSError as e:
        raise TransportError(f"cannot resolve listen address {host!r}: {e}") from e
    family, _, _, _, sockaddr = infos[0]
    sock = socket.socket(family, socket.SOCK_DGRAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        sock.bind(sockaddr)
    except OSError as e:
        sock.close()
        raise TransportError(f"cannot listen on {format_address(addr)}: {e}") from e
    sock.setblocking(False)
    return sock


def route_from_text(text: str, default_spec: NetemSpec, parse_spec: Any = None) -> RouteConfig:
    """Parse "LISTEN=TARGET" or "LISTEN=TARGET@NETEM-SPEC" (tc grammar after the @)."""
    head, at, spec_text = text.partition("@")
    listen_s, eq, target_s = head.partition("=")
    if not eq:
        raise ConfigError(f"route {text!r}: expected LISTEN=TARGET[@SPEC]")
    try:
        listen = parse_address(listen_s, what="listen address")
        target = parse_address(target_s, what="target address")
    except TransportError as e:
        raise ConfigError(f"route {text!r}: {e}") from e
    spec = default_spec
    if at:
        if parse_spec is None:
            from wavepeer.netem.spec import parse_netem

            parse_spec = parse_netem
        spec = parse_spec(spec_text.strip())
    return RouteConfig(listen, target, spec)
