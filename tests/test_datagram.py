"""The one UDP endpoint under every datagram link, on real loopback sockets."""

from __future__ import annotations

import socket
import time

import pytest

from medusa_onboard.links.datagram import DatagramEndpoint


def _wait_readable(ep: DatagramEndpoint, n: int, timeout: float = 2.0) -> list:
    """Collect ``n`` datagrams (bounded in time)."""
    got: list = []
    deadline = time.monotonic() + timeout
    while len(got) < n and time.monotonic() < deadline:
        got.extend(ep.datagrams())
        time.sleep(0.005)
    return got


def test_sends_and_reads_every_waiting_datagram_in_order() -> None:
    a = DatagramEndpoint(("127.0.0.1", 0), name="a").open()
    b = DatagramEndpoint(("127.0.0.1", 0), name="b").open()
    try:
        for i in range(5):
            assert a.send_to(bytes([i]) * (i + 1), b.local_address)
        got = _wait_readable(b, 5)
        assert [d for d, _ in got] == [bytes([i]) * (i + 1) for i in range(5)]
        assert {addr for _, addr in got} == {a.local_address}
        assert list(b.datagrams()) == []  # empty now: returns at once, never blocks
    finally:
        a.close()
        b.close()


def test_connected_endpoint_hears_only_its_peer() -> None:
    world = DatagramEndpoint(("127.0.0.1", 0), name="world").open()
    stranger = DatagramEndpoint(("127.0.0.1", 0), name="stranger").open()
    modem = DatagramEndpoint(("127.0.0.1", 0), name="modem", peer=world.local_address).open()
    try:
        assert modem.send(b"hello")
        [(data, addr)] = _wait_readable(world, 1)
        assert data == b"hello" and addr == modem.local_address
        stranger.send_to(b"forged", modem.local_address)
        world.send_to(b"welcome", modem.local_address)
        assert [d for d, _ in _wait_readable(modem, 1)] == [b"welcome"]
    finally:
        for ep in (world, stranger, modem):
            ep.close()


def test_errors_are_counted_never_raised() -> None:
    # a port nobody listens on: the ICMP "port unreachable" comes back as a receive error
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        dead = s.getsockname()
    ep = DatagramEndpoint(("127.0.0.1", 0), name="t", peer=dead).open()
    try:
        ep.send(b"x")  # accepted by the OS; the refusal arrives asynchronously
        deadline = time.monotonic() + 2.0
        while ep.receive_errors == 0 and time.monotonic() < deadline:
            assert list(ep.datagrams()) == []
            ep.send(b"x")  # or the refusal surfaces on the next send
            time.sleep(0.01)
        assert ep.receive_errors >= 1 or isinstance(ep.last_error, ConnectionRefusedError)
        assert isinstance(ep.last_error, ConnectionRefusedError)
    finally:
        ep.close()
    assert not ep.is_open
    assert ep.send(b"x") is False and ep.send_to(b"x", dead) is False
    assert list(ep.datagrams()) == []
    ep.close()  # twice is fine
    with pytest.raises(ValueError, match="not open"):
        ep.fileno()


def test_bind_errors_are_raised_at_open() -> None:
    a = DatagramEndpoint(("127.0.0.1", 0)).open()
    try:
        b = DatagramEndpoint(a.local_address)
        with pytest.raises(OSError):
            b.open()
        assert not b.is_open
    finally:
        a.close()
