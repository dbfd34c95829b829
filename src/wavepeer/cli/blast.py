"""`wavepeer blast`: send a seeded mix of hostile datagrams at a live peer on loopback.

For testing a peer's defences, never anyone else's: the target (and any spoofed source)
must be a loopback address, the rate and the duration are bounded. Datagrams leave from a
pool of UDP sockets whose ports are renewed continuously (a flood of source ports). As
root, `--spoof HOST:PORT` also sends the classes that need it from a member's own address
(raw socket, forged UDP source) at `--spoof-rate`, and `--capture` first records genuine
datagrams to the target (AF_PACKET on `lo`) so that they can be replayed unchanged.
"""

from __future__ import annotations

import ipaddress
import json
import socket
import struct
import time
from pathlib import Path
from typing import Any

import click

from wavepeer.errors import ConfigError, KeyFileError, TransportError

MAX_RATE = 200_000
MAX_DURATION_S = 3600.0
_ETH_P_ALL = 0x0003
_ETH_P_IP = 0x0800
_PACKET_OUTGOING = 4


def loopback_address(text: str, option: str) -> tuple[str, int]:
    """Parse HOST:PORT and insist on a loopback host (an IP literal or "localhost")."""
    from wavepeer.transport.base import parse_address

    try:
        host, port = parse_address(text, what=option)
    except TransportError as err:
        raise click.BadParameter(str(err), param_hint=option) from None
    if host == "localhost":
        host = "127.0.0.1"
    try:
        ip = ipaddress.ip_address(host)
    except ValueError:
        raise click.BadParameter(f"{host!r} is not an IP address (use 127.0.0.1)",
                                 param_hint=option) from None
    if not ip.is_loopback or ip.version != 4:
        raise click.BadParameter(f"{host} is not an IPv4 loopback address: wavepeer blast only "
                                 "attacks peers on this host (127.0.0.0/8)", param_hint=option)
    if port == 0:
        raise click.BadParameter("port 0 is not a target", param_hint=option)
    return host, port


def _raw_udp(src: tuple[str, int], dst: tuple[str, int], payload: bytes) -> bytes:
    """IPv4 + UDP headers (the kernel fills the IP checksum, id and total length)."""
    udp_len = 8 + len(payload)
    ip = struct.pack("!BBHHHBBH4s4s", 0x45, 0, 20 + udp_len, 0, 0, 64, socket.IPPROTO_UDP, 0,
                     socket.inet_aton(src[0]), socket.inet_aton(dst[0]))
    return ip + struct.pack("!HHHH", src[1], dst[1], udp_len, 0) + payload


def capture(target: tuple[str, int], source: tuple[str, int] | None, seconds: float,
            limit: int = 512) -> list[bytes]:
    """Genuine wavepeer datagrams sent to `target` (from `source` if given), sniffed on lo."""
    try:
        s = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(_ETH_P_ALL))
    except (OSError, AttributeError) as err:
        raise click.ClickException(f"--capture needs root (CAP_NET_RAW) on Linux: {err}") from None
    out: list[bytes] = []
    seen: set[bytes] = set()
    dst_ip = socket.inet_aton(target[0])
    try:
        s.bind(("lo", 0))
        s.settimeout(0.05)
        end = time.monotonic() + seconds
        while time.monotonic() < end and len(out) < limit:
            try:
                frame, addr = s.recvfrom(65535)
            except TimeoutError:
                continue
            if addr[2] == _PACKET_OUTGOING or len(frame) < 14 + 20 + 8:
                continue
            if struct.unpack_from("!H", frame, 12)[0] != _ETH_P_IP:
                continue
            ip = frame[14:]
            ihl = (ip[0] & 0x0F) * 4
            if ip[9] != socket.IPPROTO_UDP or ip[16:20] != dst_ip:
                continue
            sport, dport = struct.unpack_from("!HH", ip, ihl)
            if dport != target[1]:
                continue
            if source is not None and (socket.inet_ntoa(ip[12:16]), sport) != source:
                continue
            payload = ip[ihl + 8:]
            if payload[:2] == b"WP" and payload not in seen:
                seen.add(payload)
                out.append(payload)
    finally:
        s.close()
    return out


class _Ports:
    """A pool of UDP sockets on ephemeral ports; one is replaced every `renew_every` sends."""

    def __init__(self, n: int, renew_every: int) -> None:
        self._socks = [self._new() for _ in range(n)]
        self._i = 0
        self._renew = max(1, renew_every)
        self._count = 0
        self.ports_used = n
        self.errors = 0

    @staticmethod
    def _new() -> socket.socket:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setblocking(False)
        s.bind(("127.0.0.1", 0))
        return s

    def send(self, data: bytes, addr: tuple[str, int]) -> None:
        i = self._i
        self._i = (i + 1) % len(self._socks)
        try:
            self._socks[i].sendto(data, addr)
        except OSError:  # ECONNREFUSED from an earlier ICMP, buffer full: count and go on
            self.errors += 1
        self._count += 1
        if self._count % self._renew == 0:
            self._socks[i].close()
            self._socks[i] = self._new()
            self.ports_used += 1

    def close(self) -> None:
        for s in self._socks:
            s.close()


def run_blast(target: tuple[str, int], *, rate: float, duration_s: float, blaster: Any,
              spoof: tuple[str, int] | None = None, spoof_blaster: Any = None,
              spoof_rate: float = 0.0, ports: int = 64) -> dict[str, Any]:
    """Send `blaster`'s datagrams at `rate` per second for `duration_s` (bounded loop)."""
    pool = _Ports(ports, renew_every=max(1, ports // 4))
    raw: socket.socket | None = None
    if spoof is not None and spoof_blaster is not None and spoof_rate > 0:
        try:
            raw = socket.socket(socket.AF_INET, socket.SOCK_RAW, socket.IPPROTO_RAW)
        except OSError as err:
            pool.close()
            raise click.ClickException(f"--spoof needs root (CAP_NET_RAW): {err}") from None
    sent = spoofed = raw_errors = 0
    t0 = time.monotonic()
    end = t0 + duration_s
    try:
        while True:
            now = time.monotonic()
            if now >= end:
                break
            el = now - t0
            due = min(int(el * rate) - sent, 512)
            for _ in range(due):
                pool.send(blaster.next().data, target)
            sent += max(0, due)
            if raw is not None and spoof is not None:
                due_s = min(int(el * spoof_rate) - spoofed, 64)
                for _ in range(due_s):
                    try:
                        raw.sendto(_raw_udp(spoof, target, spoof_blaster.next().data), (target[0], 0))
                    except OSError:
                        raw_errors += 1
                spoofed += max(0, due_s)
            time.sleep(0.0005)
    finally:
        pool.close()
        if raw is not None:
            raw.close()
    wall = time.monotonic() - t0
    out: dict[str, Any] = {
        "target": f"{target[0]}:{target[1]}", "duration_s": round(wall, 3), "sent": sent,
        "rate_hz": round(sent / wall, 1) if wall > 0 else 0.0, "send_errors": pool.errors,
        "source_ports": pool.ports_used, "by_kind": dict(sorted(blaster.counts.items())),
    }
    if spoof is not None:
        out["spoofed"] = {"source": f"{spoof[0]}:{spoof[1]}", "sent": spoofed,
                          "send_errors": raw_errors,
                          "by_kind": dict(sorted(spoof_blaster.counts.items())) if spoof_blaster else {}}
    return out


def _int_list(text: str, option: str) -> tuple[int, ...]:
    try:
        return tuple(int(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise click.BadParameter(f"{text!r}: expected comma-separated integers",
                                 param_hint=option) from None


@click.command(name="blast")
@click.option("--target", required=True, metavar="HOST:PORT", help="the peer to attack (loopback only)")
@click.option("--rate", type=click.FloatRange(1, MAX_RATE), default=5000.0, show_default=True,
              help="hostile datagrams per second from the port pool")
@click.option("--duration", type=click.FloatRange(0.01, MAX_DURATION_S), default=3.0,
              show_default=True, help="seconds")
@click.option("--session", type=click.IntRange(0, 2**64 - 1), default=1, show_default=True,
              help="the session id the attacker guesses")
@click.option("--peer", type=click.IntRange(1, 65535), default=1, show_default=True,
              help="the attacked peer's id")
@click.option("--members", default="2", show_default=True, help="other members' ids (comma list)")
@click.option("--dof", type=click.IntRange(1, 3), default=1, show_default=True)
@click.option("--channels", default="0,1,2", show_default=True, help="channel ids of a wave packet")
@click.option("--kinds", default=None, help="comma list of hostile kinds [default: all available]")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--ports", type=click.IntRange(1, 1024), default=64, show_default=True,
              help="source sockets in the pool (renewed continuously)")
@click.option("--spoof", default=None, metavar="HOST:PORT",
              help="a member's address: send the spoofable kinds from it (root; loopback only)")
@click.option("--spoof-rate", type=click.FloatRange(0, 10_000), default=200.0, show_default=True,
              help="datagrams per second from the spoofed address")
@click.option("--capture", "capture_s", type=click.FloatRange(0, 60), default=0.0,
              help="first sniff genuine datagrams to the target for this many seconds (root), "
                   "to replay them")
@click.option("--key-file", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="insider mode: also send NaN waves under the real key")
@click.option("--no-key", is_flag=True, help="the session runs without a key (sizes 'oversize')")
@click.option("--json", "as_json", is_flag=True, help="print ONE JSON object at exit")
def command(target: str, rate: float, duration: float, session: int, peer: int, members: str,
            dof: int, channels: str, kinds: str | None, seed: int, ports: int, spoof: str | None,
            spoof_rate: float, capture_s: float, key_file: Path | None, no_key: bool,
            as_json: bool) -> None:
    """Attack a live peer on this host with hostile datagrams, to test its defences.

    Random bytes, truncated packets, wrong versions, bad checksums, oversize datagrams,
    wrong session / receiver, unknown and forged sender ids, forged MACs, NaN and huge
    values, replays of captured genuine datagrams. Refuses any non-loopback target.
    """
    from wavepeer.security.blast import SPOOFABLE, Blaster, BlastTarget, HostileKind

    dst = loopback_address(target, "--target")
    src = loopback_address(spoof, "--spoof") if spoof is not None else None
    key = None
    if key_file is not None:
        from wavepeer.security.keys import load_key_file

        try:
            key = load_key_file(key_file)
        except KeyFileError as err:
            raise click.BadParameter(err.message, param_hint="--key-file") from None
    try:
        tgt = BlastTarget(session=session, receiver=peer, members=_int_list(members, "--members"),
                          dof=dof, channels=_int_list(channels, "--channels"), keyed=not no_key)
    except ConfigError as err:
        raise click.UsageError(str(err)) from None
    captured = capture(dst, src, capture_s) if capture_s > 0 else []
    want = None if kinds is None else [k.strip() for k in kinds.split(",") if k.strip()]
    if want is not None:
        valid = {k.value for k in HostileKind}
        bad = [k for k in want if k not in valid]
        if bad:
            raise click.BadParameter(f"unknown kind(s) {bad}; known: {sorted(valid)}",
                                     param_hint="--kinds")
    try:
        main = Blaster(tgt, seed=seed, key=key, captured=captured, kinds=want)
        spoofer = None
        if src is not None:
            sk = [k for k in main.kinds_available if k in SPOOFABLE]
            spoofer = Blaster(tgt, seed=seed + 1, key=key, captured=captured, kinds=sk) if sk else None
    except ConfigError as err:
        raise click.BadParameter(str(err), param_hint="--kinds") from None
    report = run_blast(dst, rate=rate, duration_s=duration, blaster=main, spoof=src,
                       spoof_blaster=spoofer, spoof_rate=spoof_rate, ports=ports)
    report["captured"] = len(captured)
    if as_json:
        click.echo(json.dumps(report))
        return
    click.echo(f"blast {report['target']}: {report['sent']} datagrams in {report['duration_s']} s "
               f"({report['rate_hz']}/s) from {report['source_ports']} source ports; "
               f"captured {len(captured)}")
    click.echo("  by kind: " + json.dumps(report["by_kind"]))
    if "spoofed" in report:
        click.echo("  spoofed: " + json.dumps(report["spoofed"]))
