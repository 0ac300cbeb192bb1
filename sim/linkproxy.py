"""A seeded UDP impairment proxy between two endpoints on one host: the I/O shell
around ``autopilot.mavlink.linkfault`` (the model, pure).

``LinkProxy(listen_port, target, up, down, seed)`` binds ``127.0.0.1:listen_port``. Datagrams
that arrive there (from the *client*, e.g. a flight stack told to send its GCS link to this
port) go to ``target`` through the ``up`` impairment; datagrams from the target (the GCS's
answers, to the proxy's own sending socket) go back to the last client address through
``down``. Both directions draw from child streams of ``seed``. The clock is the wall clock
(``time.monotonic``): the proxy is a real link in real time; the model itself only sees the
times it is given. Counters per direction (:meth:`LinkProxy.counts`) are printed at the end.
"""

from __future__ import annotations

import select
import socket
import time

import numpy as np

from autopilot.mavlink.linkfault import FaultSpec, Impairment
from params.errors import BadInput

MAX_DATAGRAM = 65536


class LinkProxy:
    def __init__(self, listen_port: int, target: tuple[str, int], up: FaultSpec, down: FaultSpec, seed: int = 0,
                 host: str = "127.0.0.1"):
        up_ss, down_ss = np.random.SeedSequence(seed).spawn(2)
        self.up = Impairment(up, np.random.default_rng(up_ss))
        self.down = Impairment(down, np.random.default_rng(down_ss))
        self.target = (socket.gethostbyname(target[0]), int(target[1]))
        self.client_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.client_sock.bind((host, listen_port))
        except OSError as exc:
            self.client_sock.close()
            raise BadInput(f"the proxy port {listen_port} on {host} is in use ({exc.strerror})") from None
        self.target_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.target_sock.bind((host, 0))
        for sock in (self.client_sock, self.target_sock):
            sock.setblocking(False)
        self.client: tuple[str, int] | None = None
        self._t0 = time.monotonic()

    @property
    def port(self) -> int:
        return self.client_sock.getsockname()[1]

    def now(self) -> float:
        return time.monotonic() - self._t0

    def pump(self, timeout: float) -> None:
        """Receive what arrives within ``timeout`` s (less if a datagram falls due) and deliver
        what is due."""
        nxt = [t for t in (self.up.next_time(), self.down.next_time()) if t is not None]
        wait = max(0.0, min([timeout, *(t - self.now() for t in nxt)]))
        ready, _, _ = select.select([self.client_sock, self.target_sock], [], [], wait)
        t = self.now()
        for sock in ready:
            while True:                           # everything queued on that socket
                try:
                    data, addr = sock.recvfrom(MAX_DATAGRAM)
                except BlockingIOError:
                    break
                except OSError:                   # e.g. an ICMP port unreachable of a closed peer
                    break
                if sock is self.client_sock:
                    self.client = addr
                    self.up.push(t, data)
                elif addr == self.target:
                    self.down.push(t, data)
        t = self.now()
        for data in self.up.due(t):
            self._send(self.target_sock, data, self.target)
        for data in self.down.due(t):
            if self.client is not None:
                self._send(self.client_sock, data, self.client)

    @staticmethod
    def _send(sock, data: bytes, addr) -> None:
        try:
            sock.sendto(data, addr)
        except OSError:
            pass                                  # a peer gone: the datagram is lost, as on a link

    def counts(self) -> dict[str, dict[str, int]]:
        return {"up": dict(self.up.counts), "down": dict(self.down.counts)}

    def close(self) -> None:
        self.client_sock.close()
        self.target_sock.close()


class ProxyThread:
    """A :class:`LinkProxy` pumped by a daemon thread until :meth:`stop` (``tiltsitl run
    --gcs-fault/--api-fault``: the launcher puts one in front of a link)."""

    def __init__(self, proxy: LinkProxy, name: str):
        import threading

        self.proxy = proxy
        self.name = name
        self.url = f"udpout:127.0.0.1:{proxy.port}"      #: where the flight stack sends this link
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name=f"linkfault-{name}", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while not self._stop.is_set():
            self.proxy.pump(0.05)

    def stop(self) -> dict[str, dict[str, int]]:
        """Stop pumping, close the sockets; the counters of both directions."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        counts = self.proxy.counts()
        self.proxy.close()
        return counts


def fault_seed(seed: int, link: int) -> int:
    """The proxy seed of link ``link`` (0 GCS, 1 API) of a run seeded ``seed``: a child stream,
    so the links' impairments are independent of each other and of the sensor noise."""
    return int(np.random.SeedSequence(seed, spawn_key=(15, link)).generate_state(1)[0])
