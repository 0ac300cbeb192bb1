"""The UDP impairment proxy over loopback, in one thread: a client and a target socket, the
proxy between them pumped by the test; what crosses it per direction, against its counters and
across two runs with one seed."""

import socket

import pytest

from autopilot.mavlink.linkfault import FaultSpec
from sim.linkproxy import LinkProxy
from sitl_helpers import free_port


def sockets():
    a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    a.bind(("127.0.0.1", 0))
    a.setblocking(False)
    return a


def drain(sock) -> list[tuple[bytes, tuple]]:
    out = []
    while True:
        try:
            out.append(sock.recvfrom(65536))
        except BlockingIOError:
            return out


def crossing(seed: int, n: int = 1500):
    client, target = sockets(), sockets()
    proxy = LinkProxy(free_port(), target.getsockname(), FaultSpec(drop=0.3, duplicate=0.05), FaultSpec(),
                      seed=seed)
    try:
        at_target, at_client = [], []
        for k in range(n):
            client.sendto(k.to_bytes(4, "big"), ("127.0.0.1", proxy.port))
            if k % 50 == 49:
                for _ in range(5):
                    proxy.pump(0.002)
                for d, sender in drain(target):
                    at_target.append(d)
                    target.sendto(d, sender)                        # the answer, to whoever sent it
                for _ in range(5):
                    proxy.pump(0.002)
                at_client += [d for d, _ in drain(client)]
        return at_target, at_client, proxy.counts()
    finally:
        proxy.close()
        client.close()
        target.close()


def test_the_proxy_impairs_the_up_direction_and_relays_the_answers():
    at_target, at_client, counts = crossing(seed=4)
    up = counts["up"]
    assert up["in"] == 1500 and len(at_target) == up["out"] == 1500 - up["dropped"] + up["duplicated"]
    assert up["dropped"] / 1500 == pytest.approx(0.3, abs=0.05)
    assert sorted(at_client) == sorted(at_target)                  # the lossless way back: every answer
    assert counts["down"]["in"] == len(at_target) == counts["down"]["out"]


def test_one_seed_one_link():
    a, _, _ = crossing(seed=9)
    b, _, _ = crossing(seed=9)
    c, _, _ = crossing(seed=10)
    ints = [sorted(int.from_bytes(d, "big") for d in x) for x in (a, b, c)]
    assert ints[0] == ints[1] and ints[0] != ints[2]


def test_a_busy_proxy_port_is_named():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    try:
        with pytest.raises(ValueError, match=f"the proxy port {s.getsockname()[1]} on 127.0.0.1 is in use"):
            LinkProxy(s.getsockname()[1], ("127.0.0.1", 9), FaultSpec(), FaultSpec())
    finally:
        s.close()
