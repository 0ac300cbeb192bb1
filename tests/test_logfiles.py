"""Log download over MAVLink in memory (``autopilot.mavlink.logfiles`` behind a real GcsLink):
the run folders' ULogs listed as PX4 lists them, served byte for byte in MAVSDK's chunks and in
MAVProxy's one request, through lost pieces asked for again, and the protocol's answers to ids
and offsets that do not exist, erase and end."""

from __future__ import annotations

import calendar

import numpy as np
import pytest

from autopilot.core import FlightCore
from autopilot.mavlink.dialect import mavlink as M, packer, parse_datagram, parser
from autopilot.mavlink.gcs_link import GcsLink
from autopilot.mavlink.logfiles import LOG_DATA_LEN, PIECES_PER_STEP, LogDirectory, folder_time
from params import load_airframe
from params.ulog import Topic, UlogWriter

GCS = ("127.0.0.1", 14550)
_T = Topic("vehicle_status", (("uint8_t", "nav_state"), ("float", "x")))


def _ulog(path, n: int) -> bytes:
    path.parent.mkdir(parents=True, exist_ok=True)
    w = UlogWriter(str(path), [_T], {"sys_name": "tiltsitl"}, {"NAV_DLL_ACT": 0})
    for k in range(n):
        w.data(_T, 1000 * k, k % 7, 0.5 * k)
    w.close()
    return path.read_bytes()


class _Link:
    """A flight core's GcsLink serving ``root``'s logs, a ground station's packer, and what it sent."""

    def __init__(self, root, current=None):
        self.core = FlightCore(load_airframe("tiltarm"), "geometric")
        self.sent: list = []
        self.link = GcsLink(self.core, [GCS], lambda b, a: self.sent.append(b), packer(1, 1), None,
                            LogDirectory(str(root), str(current) if current else None))
        self.link.intervals = dict.fromkeys(self.link.intervals, 0)     # no streams: the log messages alone
        self.gcs = packer(255, 190)
        self.rx = parser()
        self.t_us = 0

    def send(self, msg) -> list:
        msgs, bad = parse_datagram(parser(), msg.pack(self.gcs))
        assert bad == 0
        self.link.handle(msgs, GCS)
        return self.take()

    def take(self) -> list:
        out = []
        for data in self.sent:
            out += parse_datagram(self.rx, data)[0]
        self.sent.clear()
        return out

    def step(self) -> list:
        self.t_us += 2000
        self.link.telemetry(self.t_us)
        return self.take()

    def entries(self) -> list:
        return [m for m in self.send(self.gcs.log_request_list_encode(1, 1, 0, 0xFFFF)) if m.get_type() == "LOG_ENTRY"]


def _folders(tmp_path):
    root = tmp_path / "logs"
    a = _ulog(root / "2026-12-24" / "23-59-58" / "flight.ulg", 3000)
    b = _ulog(root / "2026-12-25" / "03-10-52" / "flight.ulg", 777)
    _ulog(root / "2026-12-25" / "03-10-52-i1" / "flight.ulg", 50)       # another instance's
    (root / "2026-12-25" / "notes").mkdir()                               # not a run folder
    cur = root / "2026-12-25" / "03-11-28-2" / "flight.ulg"
    c = _ulog(cur, 10)
    return root, cur, [a, b, c]


def test_the_run_folders_ulogs_are_listed_oldest_first_with_their_sizes_and_times(tmp_path):
    root, cur, data = _folders(tmp_path)
    link = _Link(root, cur)
    got = link.entries()
    assert [(m.id, m.num_logs, m.last_log_num, m.size) for m in got] == [
        (0, 3, 2, len(data[0])), (1, 3, 2, len(data[1])), (2, 3, 2, len(data[2]))]
    assert got[0].time_utc == calendar.timegm((2026, 12, 24, 23, 59, 58, 0, 0, 0))
    assert got[2].time_utc == calendar.timegm((2026, 12, 25, 3, 11, 28, 0, 0, 0))
    other = _Link(root, root / "2026-12-25" / "03-10-52-i1" / "flight.ulg").entries()
    assert [(m.id, m.num_logs, m.size) for m in other] == [(0, 1, len(_ulog(tmp_path / "x.ulg", 50)))]
    assert folder_time("2026-12-25/03-10-52-i1-3") == (calendar.timegm((2026, 12, 25, 3, 10, 52, 0, 0, 0)), 1)
    assert folder_time("2026-12-25/notes") is None and folder_time("2026-13-45/03-10-52") is None


def test_no_log_is_one_entry_of_none(tmp_path):
    (m,) = _Link(tmp_path / "empty").entries()
    assert (m.id, m.num_logs, m.last_log_num, m.size) == (0, 0, 0, 0)


def _download(link, i: int, size: int, chunk: int | None, loss: float = 0.0, seed: int = 0) -> tuple[bytes, int]:
    """A client's download of log ``i``: MAVSDK's (``chunk`` bytes per request, the missing
    pieces of a chunk asked for again) or MAVProxy's (``chunk`` None: one request to the end,
    then the gaps); ``loss``: the fraction of LOG_DATA lost on the way. Returns the bytes and
    how many requests it took."""
    rng = np.random.default_rng(seed)
    got: dict[int, bytes] = {}
    requests = 0
    while len(got) * LOG_DATA_LEN < size and requests < 10_000:
        missing = [o for o in range(0, size, LOG_DATA_LEN) if o not in got]
        first = missing[0]
        if chunk is None:
            last = missing[-1] + LOG_DATA_LEN if requests else 0xFFFFFFFF
        else:
            start = first // chunk * chunk
            last = min(size, start + chunk)
            gap = [o for o in missing if o < last]
            last = gap[-1] + LOG_DATA_LEN
        count = 0xFFFFFFFF if last == 0xFFFFFFFF else min(last, size) - first
        msgs = link.send(link.gcs.log_request_data_encode(1, 1, i, first, count))
        requests += 1
        for _ in range(size // (LOG_DATA_LEN * PIECES_PER_STEP) + 3):
            msgs += link.step()
        for m in msgs:
            if m.get_type() == "LOG_DATA" and m.id == i and m.count > 0 and rng.random() >= loss:
                got[m.ofs] = bytes(m.data[:m.count])
    return b"".join(got[o] for o in sorted(got)), requests


@pytest.mark.parametrize("chunk", [32 * LOG_DATA_LEN, None], ids=["mavsdk-chunks", "mavproxy-to-the-end"])
def test_a_log_is_served_byte_for_byte_also_through_lost_pieces(tmp_path, chunk):
    root, cur, data = _folders(tmp_path)
    link = _Link(root, cur)
    link.entries()
    clean, n_clean = _download(link, 0, len(data[0]), chunk)
    assert clean == data[0]
    lossy, n_lossy = _download(link, 0, len(data[0]), chunk, loss=0.1, seed=3)
    assert lossy == data[0] and n_lossy > n_clean                 # the lost pieces asked for and served again
    assert _download(link, 1, len(data[1]), chunk)[0] == data[1]


def test_ids_and_offsets_that_do_not_exist_get_the_end_of_log_and_a_text(tmp_path):
    root, cur, data = _folders(tmp_path)
    link = _Link(root, cur)
    link.entries()
    out = link.send(link.gcs.log_request_data_encode(1, 1, 7, 0, 90))
    (d,) = [m for m in out if m.get_type() == "LOG_DATA"]
    assert (d.id, d.count) == (7, 0)
    texts = [m.text for m in out + link.step() if m.get_type() == "STATUSTEXT"]
    assert texts == ["log 7: no such log (the vehicle has 3: 0..2)"]
    out = link.send(link.gcs.log_request_data_encode(1, 1, 1, len(data[1]) + 900, 90))
    (d,) = [m for m in out if m.get_type() == "LOG_DATA"]
    assert (d.id, d.ofs, d.count) == (1, len(data[1]) + 900, 0)
    assert [m for m in link.step() if m.get_type() == "LOG_DATA"] == []       # nothing in progress


def test_request_end_stops_a_transfer_and_erase_keeps_the_log_being_written(tmp_path):
    root, cur, data = _folders(tmp_path)
    link = _Link(root, cur)
    link.entries()
    link.send(link.gcs.log_request_data_encode(1, 1, 0, 0, 0xFFFFFFFF))
    assert len([m for m in link.step() if m.get_type() == "LOG_DATA"]) == PIECES_PER_STEP
    link.send(link.gcs.log_request_end_encode(1, 1))
    assert [m for m in link.step() if m.get_type() == "LOG_DATA"] == []
    out = link.send(link.gcs.log_erase_encode(1, 1))
    texts = [m.text for m in out + link.step() if m.get_type() == "STATUSTEXT"]
    assert texts == ["logs erased: 2 of 3, the current one kept"]
    assert [(m.id, m.num_logs, m.size) for m in link.entries()] == [(0, 1, len(data[2]))]
    assert cur.exists() and not (root / "2026-12-24" / "23-59-58" / "flight.ulg").exists()
    assert M.MAVLINK_MSG_ID_LOG_DATA == 120
