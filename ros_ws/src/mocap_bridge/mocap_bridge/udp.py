"""DTrack2 over UDP: the receiving socket (kernel arrival stamps) and an unconnected sender."""

from __future__ import annotations

import socket
import struct
import sys
import time

from mocap_bridge.dtrack_types import MAX_DATAGRAM

# Linux's SO_TIMESTAMPNS (= its SCM_TIMESTAMPNS control message); Python's socket module has no name.
_SO_TIMESTAMPNS = 35 if sys.platform.startswith('linux') else None
_TIMESPEC = struct.Struct('@qq')  # struct timespec on 64-bit Linux: tv_sec, tv_nsec

class UdpSource:
    """A UDP socket receiving DTrack2 datagrams (unicast, or a multicast group joined on any interface)."""

    def __init__(self, bind_address: str = '0.0.0.0', port: int = 5000, multicast_group: str = '',
                 receive_buffer: int = 4 << 20) -> None:
        if not 0 <= port <= 65535:
            raise ValueError(f'port {port} out of range')
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, receive_buffer)
            self.sock.bind((multicast_group, port) if multicast_group else (bind_address, port))
            if multicast_group:
                interface = bind_address if bind_address not in ('', '0.0.0.0') else '0.0.0.0'
                membership = struct.pack('4s4s', socket.inet_aton(multicast_group),
                                         socket.inet_aton(interface))
                self.sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, membership)
        except OSError:
            self.sock.close()
            raise
        self.port = self.sock.getsockname()[1]
        # The kernel stamps each datagram as it arrives (wall clock, ns): the receive time then
        # includes any wait in the socket buffer, and a busy receiver does not shift it.
        self.kernel_stamps = False
        if _SO_TIMESTAMPNS is not None:
            try:
                self.sock.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMPNS, 1)
                self.kernel_stamps = True
            except OSError:
                pass

    def receive(self, timeout: float | None = 0.1) -> tuple[bytes, float] | None:
        """One datagram and its receive time (s, wall clock: the kernel's arrival stamp where it
        gives one, else time.time() on return), or None after ``timeout`` seconds."""
        self.sock.settimeout(timeout)
        try:
            data, ancillary, _, _ = self.sock.recvmsg(MAX_DATAGRAM, 64)
        except (TimeoutError, BlockingIOError):
            return None
        except OSError:
            return None  # closed while waiting
        now = time.time()
        for level, kind, payload in ancillary:
            if level == socket.SOL_SOCKET and kind == _SO_TIMESTAMPNS and len(payload) >= _TIMESPEC.size:
                sec, nsec = _TIMESPEC.unpack_from(payload)
                stamp = sec + nsec * 1e-9
                # never later than now (a clock step between arrival and return)
                return data, min(stamp, now)
        return data, now

    def close(self) -> None:
        self.sock.close()

    def __enter__(self) -> UdpSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class UdpSender:
    """Unconnected UDP sender (no ICMP 'connection refused' errors while nobody listens yet)."""

    def __init__(self, host: str = '127.0.0.1', port: int = 5000, multicast_ttl: int = 1,
                 interface: str = '') -> None:
        self.address = (host, port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, multicast_ttl)
        if interface:  # outgoing interface for multicast groups (e.g. 127.0.0.1)
            self.sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton(interface))

    def send(self, data: bytes) -> None:
        self.sock.sendto(data, self.address)

    def close(self) -> None:
        self.sock.close()


def free_udp_port(host: str = '127.0.0.1') -> int:
    """A UDP port of ``host`` that nothing is bound to right now (for tests and the benchmark: the
    kernel picks it, so parallel runs do not collide)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]
