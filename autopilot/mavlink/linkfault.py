"""Seeded impairment of one direction of a datagram link: the model behind
``tiltsitl linkfault`` (a UDP proxy, wall clock) and ``--hil-fault`` (the HIL link, simulation
time). Pure: no sockets, no clock; time is whatever the caller passes, every draw comes from the
``numpy.random.Generator`` it is given, so a seed gives the same impairment twice.

Per datagram, in this order (:meth:`Impairment.push`):

1. **blackout**: inside a scheduled ``[start, end)`` window every datagram is lost;
2. **rate limit**: a token bucket of ``rate_bps`` bits per second (bucket of one second): a
   datagram that does not fit is lost (a saturated radio drops, it does not queue forever);
3. **loss**: independent with probability ``drop``, and Gilbert-Elliott bursts: a two-state
   Markov chain stepped once per datagram, good -> bad with ``ge_enter``, bad -> good with
   ``ge_leave``, loss ``ge_loss`` while bad (mean burst 1 / ``ge_leave`` datagrams; the
   stationary bad fraction ``ge_enter / (ge_enter + ge_leave)``);
4. **corruption**: with ``corrupt``, 1-3 random bits flipped anywhere (the CRC then fails: the
   receiver's parser drops it); with ``mutate``, one payload byte of each MAVLink frame replaced
   and the frame's CRC recomputed with its message's ``crc_extra``, so the frame passes the CRC
   and reaches the handlers with a wrong field;
5. **delay**: ``delay_s`` plus a uniform ``[0, jitter_s]`` (datagrams may overtake each other);
   with ``reorder`` a datagram is also held back by ``reorder_s`` more (an explicit swap);
6. **duplication**: with ``duplicate`` a second copy, delivered ``duplicate_gap_s`` later.

Datagrams come out of :meth:`Impairment.due` in delivery-time order; :attr:`Impairment.counts`
says what happened to how many.

A :class:`FaultSpec` is written as a preset name (:data:`PRESETS`: ``lossy10``, ``lossy30``,
``lte``, ``satcom``) or as ``key=value`` pairs separated by commas (:func:`parse_fault`), e.g.
``drop=0.05,dup=0.02,delay=20ms,jitter=100ms,reorder=0.01,ge=0.01/0.3,blackout=10-22s``.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

from autopilot.mavlink.dialect import mavlink
from params.errors import BadInput

_X25 = mavlink.x25crc


@dataclass(frozen=True)
class FaultSpec:
    """One direction's impairments (probabilities per datagram, seconds, bits per second)."""

    drop: float = 0.0
    duplicate: float = 0.0
    duplicate_gap_s: float = 0.001
    delay_s: float = 0.0
    jitter_s: float = 0.0
    reorder: float = 0.0
    reorder_s: float = 0.005
    corrupt: float = 0.0
    mutate: float = 0.0
    ge_enter: float = 0.0               #: Gilbert-Elliott: P(good -> bad) per datagram
    ge_leave: float = 1.0               #: P(bad -> good) per datagram
    ge_loss: float = 1.0                #: loss probability in the bad state
    blackouts: tuple[tuple[float, float], ...] = ()
    rate_bps: float = math.inf

    def __post_init__(self):
        for name in ("drop", "duplicate", "reorder", "corrupt", "mutate", "ge_enter", "ge_leave", "ge_loss"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0.0 <= v <= 1.0):
                raise BadInput(f"link fault {name} must be a probability in [0, 1], got {v!r}")
        if self.ge_enter > 0 and self.ge_leave <= 0:
            raise BadInput("link fault ge_leave must be > 0 when ge_enter is: a burst must end")
        for name in ("duplicate_gap_s", "delay_s", "jitter_s", "reorder_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0.0 <= v <= 60.0):
                raise BadInput(f"link fault {name} must be in [0, 60] s, got {v!r}")
        if not (self.rate_bps > 0):
            raise BadInput(f"link fault rate_bps must be positive, got {self.rate_bps!r}")
        for w in self.blackouts:
            if not (len(w) == 2 and all(math.isfinite(x) for x in w) and 0.0 <= w[0] < w[1]):
                raise BadInput(f"link fault blackout must be START-END seconds with 0 <= START < END, got {w!r}")

#: named impairments (both directions alike): mild and heavy loss with jitter, a cellular link
#: (latency, jitter, rare bursts), a geostationary satellite link (600 ms, bursts, 64 kbit/s)
PRESETS: dict[str, FaultSpec] = {
    "lossy10": FaultSpec(drop=0.10, jitter_s=0.05),
    "lossy30": FaultSpec(drop=0.30, jitter_s=0.10),
    "lte": FaultSpec(drop=0.01, delay_s=0.030, jitter_s=0.020, ge_enter=0.002, ge_leave=0.2, duplicate=0.001),
    "satcom": FaultSpec(drop=0.02, delay_s=0.300, jitter_s=0.050, ge_enter=0.005, ge_leave=0.1,
                        rate_bps=64_000.0),
}

_KEYS = {"drop": "drop", "dup": "duplicate", "duplicate": "duplicate", "dup_gap": "duplicate_gap_s",
         "delay": "delay_s", "jitter": "jitter_s", "reorder": "reorder", "reorder_gap": "reorder_s",
         "corrupt": "corrupt", "mutate": "mutate", "rate": "rate_bps"}


def _seconds(text: str, key: str) -> float:
    t = text.strip().lower()
    scale = 1.0
    for suffix, factor in (("ms", 1e-3), ("us", 1e-6), ("s", 1.0)):
        if t.endswith(suffix):
            t, scale = t[:-len(suffix)], factor
            break
    try:
        return float(t) * scale
    except ValueError:
        raise BadInput(f"link fault {key}: not a duration: {text!r} (e.g. 20ms, 0.5s)") from None


def parse_fault(text: str) -> FaultSpec:
    """A preset name or ``key=value,...`` (keys: drop, dup, dup_gap, delay, jitter, reorder,
    reorder_gap, corrupt, mutate, rate (bit/s), ge=ENTER/LEAVE[/LOSS], blackout=START-END[s],
    repeatable); BadInput naming the bad part."""
    text = text.strip()
    if text in PRESETS:
        return PRESETS[text]
    if not text or "=" not in text:
        raise BadInput(f"link fault {text!r}: not a preset ({', '.join(PRESETS)}) nor key=value pairs")
    fields: dict = {}
    blackouts = []
    for part in text.split(","):
        key, sep, value = part.partition("=")
        key = key.strip().lower()
        if not sep:
            raise BadInput(f"link fault {part!r}: expected key=value")
        if key == "ge":
            nums = value.split("/")
            try:
                vals = [float(v) for v in nums]
            except ValueError:
                raise BadInput(f"link fault ge={value}: expected ENTER/LEAVE[/LOSS] probabilities") from None
            if len(vals) not in (2, 3):
                raise BadInput(f"link fault ge={value}: expected ENTER/LEAVE[/LOSS] probabilities")
            fields["ge_enter"], fields["ge_leave"] = vals[0], vals[1]
            if len(vals) == 3:
                fields["ge_loss"] = vals[2]
        elif key == "blackout":
            a, dash, b = value.rstrip("s").partition("-")
            if not dash:
                raise BadInput(f"link fault blackout={value}: expected START-END seconds")
            blackouts.append((_seconds(a, key), _seconds(b, key)))
        elif key in _KEYS:
            field = _KEYS[key]
            if field.endswith("_s"):
                fields[field] = _seconds(value, key)
            else:
                try:
                    fields[field] = float(value)
                except ValueError:
                    raise BadInput(f"link fault {key}={value}: not a number") from None
        else:
            raise BadInput(f"link fault {key!r}: unknown (known: {', '.join(sorted({*_KEYS, 'ge', 'blackout'}))})")
    return FaultSpec(**fields, blackouts=tuple(blackouts))


class Impairment:
    """One direction of a link under a :class:`FaultSpec` (see the module docstring)."""

    def __init__(self, spec: FaultSpec, rng: np.random.Generator):
        if not isinstance(rng, np.random.Generator):
            raise TypeError("Impairment needs a numpy.random.Generator (seeded by the caller)")
        self.spec = spec
        self.rng = rng
        self._queue: list[tuple[float, int, bytes]] = []
        self._n = 0
        self._bad = False
        self._tokens = spec.rate_bps
        self._t_tokens: float | None = None
        self.counts = {"in": 0, "out": 0, "dropped": 0, "burst_dropped": 0, "blackout_dropped": 0,
                       "rate_dropped": 0, "duplicated": 0, "corrupted": 0, "mutated": 0, "reordered": 0}

    def push(self, t: float, data: bytes, rng: np.random.Generator | None = None, step_chain: bool = True) -> None:
        """A datagram sent at time ``t`` (s, the caller's clock); ``rng`` replaces the
        generator for this datagram's draws, ``step_chain`` False leaves the Gilbert-Elliott
        state where it is (:class:`HilImpairment`)."""
        s = self.spec
        c = self.counts
        rng = self.rng if rng is None else rng
        c["in"] += 1
        if any(a <= t < b for a, b in s.blackouts):
            c["blackout_dropped"] += 1
            return
        if math.isfinite(s.rate_bps):
            if self._t_tokens is not None:
                self._tokens = min(s.rate_bps, self._tokens + (t - self._t_tokens) * s.rate_bps)
            self._t_tokens = t
            bits = 8 * len(data)
            if bits > self._tokens:
                c["rate_dropped"] += 1
                return
            self._tokens -= bits
        u = rng.random(8)
        if s.ge_enter > 0.0:
            if step_chain:
                self._bad = (u[0] >= s.ge_leave) if self._bad else (u[0] < s.ge_enter)
            if self._bad and u[1] < s.ge_loss:
                c["burst_dropped"] += 1
                return
        if u[2] < s.drop:
            c["dropped"] += 1
            return
        if u[3] < s.corrupt:
            data = flip_bits(data, rng)
            c["corrupted"] += 1
        elif u[4] < s.mutate:
            data = mutate_frames(data, rng)
            c["mutated"] += 1
        t_out = t + s.delay_s + s.jitter_s * u[5]
        if u[6] < s.reorder:
            t_out += s.reorder_s
            c["reordered"] += 1
        self._put(t_out, data)
        if u[7] < s.duplicate:
            self._put(t_out + s.duplicate_gap_s, data)
            c["duplicated"] += 1

    def _put(self, t: float, data: bytes) -> None:
        heapq.heappush(self._queue, (t, self._n, data))
        self._n += 1

    def due(self, t: float) -> list[bytes]:
        """The datagrams to deliver by time ``t``, in delivery order."""
        out = []
        while self._queue and self._queue[0][0] <= t:
            out.append(heapq.heappop(self._queue)[2])
        self.counts["out"] += len(out)
        return out

    def next_time(self) -> float | None:
        """When the next datagram is due (None: nothing queued)."""
        return self._queue[0][0] if self._queue else None


#: what a lockstep HIL link can be given: the physics waits for every answer, so a delay, a
#: blackout or a rate limit in simulated time would only stall it (simulated time stands still
#: while it waits); loss, bursts, duplicates, reordering and corruption are what it must survive
HIL_FAULT_PHYSICS = 0         #: the key stream of the physics' sends (samples)
HIL_FAULT_FLIGHT_STACK = 1    #: the key stream of the flight stack's sends (answers)

def check_hil_fault(spec: FaultSpec) -> FaultSpec:
    """``spec`` if a lockstep HIL link can be given it, else BadInput naming the field."""
    for name in ("delay_s", "jitter_s"):
        if getattr(spec, name):
            raise BadInput(f"--hil-fault: no {name[:-2]} on the lockstep HIL link (simulated time stands still "
                             "while the physics waits: use reorder=P, reorder_gap=T to deliver late)")
    if spec.blackouts:
        raise BadInput("--hil-fault: no blackout on the lockstep HIL link (simulated time would stand still "
                         "in it; use ge=ENTER/LEAVE for bursts of loss)")
    if math.isfinite(spec.rate_bps):
        raise BadInput("--hil-fault: no rate limit on the lockstep HIL link")
    return spec


class HilImpairment:
    """One side of the lockstep HIL link under a :class:`FaultSpec`, in simulated time and
    deterministic under its seed however the wall clock runs.

    Each datagram is keyed by the sample time it belongs to (``t_us``) and its attempt number at
    that time (0 for the first send, 1, 2 ... for the re-sends of a lost sample or re-answers of
    a re-sent one): its draws come from a generator seeded with ``(seed, stream, t_us, attempt)``,
    and the Gilbert-Elliott chain steps once per sample time (on attempt 0). So a re-send caused
    by a slow wall clock (a spurious time-out) changes no later draw: the same seed gives the
    same deliveries, and the same flight. A datagram held back (reordering, a duplicate's copy)
    goes out with the first send whose sample time has reached its delivery time: it arrives
    stale, and the receiver drops it by ``time_usec``.
    """

    def __init__(self, spec: FaultSpec, seed: int, stream: int):
        self.imp = Impairment(check_hil_fault(spec), np.random.default_rng(0))
        self.key = (int(seed), int(stream))
        self._t_us = -1
        self._attempt = 0

    def send(self, t_us: int, data: bytes) -> list[bytes]:
        """The datagrams to put on the wire now for ``data`` sent at sample time ``t_us``."""
        if t_us == self._t_us:
            self._attempt += 1
        else:
            self._t_us, self._attempt = t_us, 0
        rng = np.random.default_rng([*self.key, int(t_us), self._attempt])
        t = t_us * 1e-6
        self.imp.push(t, data, rng=rng, step_chain=self._attempt == 0)
        return self.imp.due(t)

    @property
    def counts(self) -> dict[str, int]:
        return self.imp.counts


def flip_bits(data: bytes, rng: np.random.Generator) -> bytes:
    """1-3 distinct random bits flipped (a CRC-16 detects every 1-3 bit error in a MAVLink
    frame; a flipped message id that names no known message is dropped as unknown)."""
    if not data:
        return data
    b = bytearray(data)
    k = min(int(rng.integers(1, 4)), 8 * len(b))
    for i in rng.choice(8 * len(b), size=k, replace=False):
        b[int(i) // 8] ^= 1 << (int(i) % 8)
    return bytes(b)


def mutate_frames(data: bytes, rng: np.random.Generator) -> bytes:
    """Each MAVLink 2 (or 1) frame of a datagram with one payload byte replaced and its CRC
    recomputed (``crc_extra`` of its message): valid frames with a wrong field. Bytes that are
    not frames of a known message are left as they are."""
    b = bytearray(data)
    i = 0
    while i < len(b):
        if b[i] == 0xFD and i + 10 <= len(b):
            n, head = b[i + 1], 10
            msgid = b[i + 7] | b[i + 8] << 8 | b[i + 9] << 16
            signed = 13 if b[i + 2] & 0x01 else 0
        elif b[i] == 0xFE and i + 6 <= len(b):
            n, head, msgid, signed = b[i + 1], 6, b[i + 5], 0
        else:
            i += 1
            continue
        end = i + head + n + 2
        cls = mavlink.mavlink_map.get(msgid)
        if cls is None or end + signed > len(b):
            i += 1
            continue
        if n:
            b[i + head + int(rng.integers(0, n))] = int(rng.integers(0, 256))
        crc = _X25(bytes(b[i + 1:i + head + n]))
        crc.accumulate(bytes([cls.crc_extra]))
        b[end - 2], b[end - 1] = crc.crc & 0xFF, crc.crc >> 8
        i = end + signed
    return bytes(b)



def hil_fault_argument(text: str) -> FaultSpec:
    """Argument type of the processes' ``--hil-fault SPEC``: the spec checked for the HIL link
    (``argparse.ArgumentTypeError`` with the reason otherwise)."""
    import argparse

    try:
        return check_hil_fault(parse_fault(text))
    except BadInput as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
