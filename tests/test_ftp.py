"""MAVLink FTP (``autopilot.mavlink.ftp``) and the component metadata it serves
(``autopilot.mavlink.metadata``), in memory behind a real GcsLink: listing, open, read, burst
read through a lost packet, CRC32, the protocol's NAKs, COMPONENT_METADATA, and a parameter
metadata file that holds every served parameter with its unit, range and default."""

from __future__ import annotations

import json
import struct
import zlib

import numpy as np

from autopilot.core import FlightCore
from autopilot.mavlink.dialect import mavlink as M, packer, parse_datagram, parser
from autopilot.mavlink.ftp import DATA_LEN, VirtualTree, crc32, normalise
from autopilot.mavlink.gcs_link import GcsLink
from autopilot.mavlink.events import EVENTS_PATH
from autopilot.mavlink.metadata import GENERAL_PATH, PARAMETERS_PATH, metadata_files
from params import load_airframe

GCS = ("127.0.0.1", 14540)
_HDR = struct.Struct("<HBBBBBBI")


class _Client:
    """A ground station's FTP requests to a GcsLink serving ``tree``; the answers parsed."""

    def __init__(self, tree):
        self.core = FlightCore(load_airframe("tiltarm"), "geometric")
        self.sent: list = []
        self.link = GcsLink(self.core, [GCS], lambda b, a: self.sent.append(b), packer(1, 1), None, None, tree)
        self.link.intervals = dict.fromkeys(self.link.intervals, 0)
        self.gcs = packer(245, 190)
        self.rx = parser()
        self.seq = 0

    def _take(self) -> list:
        out = []
        for data in self.sent:
            out += parse_datagram(self.rx, data)[0]
        self.sent.clear()
        return out

    def request(self, opcode: int, data: bytes = b"", offset: int = 0, size: int | None = None,
                session: int = 0, steps: int = 0) -> list[tuple]:
        """One request (seq counting up); the answers as (seq, session, opcode, size, req_opcode,
        burst_complete, offset, data), after ``steps`` samples of the link's pump."""
        self.seq += 1
        size = len(data) if size is None else size
        payload = _HDR.pack(self.seq, session, opcode, size, 0, 0, 0, offset) + data
        msg = self.gcs.file_transfer_protocol_encode(0, 1, 1, list(payload.ljust(251, b"\0")))
        msgs, bad = parse_datagram(parser(), msg.pack(self.gcs))
        self.link.handle(msgs, GCS)
        got = self._take()
        for k in range(steps):
            self.link.telemetry(1000 * (k + 1))
            got += self._take()
        out = []
        for m in got:
            if m.get_type() != "FILE_TRANSFER_PROTOCOL":
                continue
            assert (m.target_system, m.target_component) == (245, 190)
            p = bytes(m.payload)
            seq, sess, op, n, req, burst, _pad, ofs = _HDR.unpack_from(p)
            out.append((seq, sess, op, n, req, burst, ofs, p[12:12 + n]))
        return out

    def listing(self, path: str) -> list[str]:
        names, offset = [], 0
        while True:
            (r,) = self.request(3, path.encode() + b"\0", offset)
            if r[2] == 129:
                assert r[7][0] == 6, r                   # EOF ends the listing
                return names
            entries = [e for e in r[7].split(b"\0") if e]
            names += [e.decode() for e in entries]
            offset += len(entries)


def _tree(tmp_path, core=None):
    logs = tmp_path / "logs" / "2026-12-25" / "03-10-52"
    logs.mkdir(parents=True)
    blob = np.random.default_rng(5).integers(0, 256, 3000, dtype=np.uint8).tobytes()
    (logs / "flight.ulg").write_bytes(blob)
    core = core or FlightCore(load_airframe("tiltarm"), "geometric")
    return VirtualTree(metadata_files(core.params), {"/logs": str(tmp_path / "logs")}), blob


def test_the_tree_is_listed_as_mavsdk_and_px4_list_it(tmp_path):
    tree, blob = _tree(tmp_path)
    c = _Client(tree)
    assert c.listing("/") == ["Detc", "Dlogs"]
    root_16 = c.request(16, b"/\0")                     # ListDirectoryWithTime: MAVSDK falls back to 3
    assert [(r[2], r[4], r[7][0]) for r in root_16] == [(129, 16, 7)]
    extras = c.listing("etc/extras")                     # a relative path, as an mftp:// URI gives it
    sizes = {e.split("\t")[0]: int(e.split("\t")[1]) for e in extras}
    assert sizes == {"Fcomponent_general.json": len(tree.files[GENERAL_PATH]),
                     "Fparameters.json": len(tree.files[PARAMETERS_PATH]),
                     "Fall_events.json": len(tree.files[EVENTS_PATH])}
    assert c.listing("/logs/2026-12-25/03-10-52") == [f"Fflight.ulg\t{len(blob)}"]
    (r,) = c.request(3, b"/nowhere\0")
    assert (r[2], r[7][0]) == (129, 10)                  # FileNotFound
    assert normalise(b"/logs/../../etc\0") is None and normalise(b"a/./b/../c\0") == "/a/c"
    (r,) = c.request(4, b"/logs/../../../etc/passwd\0")
    assert (r[2], r[7][0]) == (129, 10)                  # never outside the tree


def test_open_read_burst_crc_and_terminate(tmp_path):
    tree, blob = _tree(tmp_path)
    c = _Client(tree)
    (r,) = c.request(5, b"", 0, 10)
    assert (r[2], r[7][0]) == (129, 4)                   # no session open: InvalidSession
    (r,) = c.request(4, b"/logs/2026-12-25/03-10-52/flight.ulg\0")
    assert (r[0], r[2], r[4], struct.unpack("<I", r[7])[0]) == (c.seq + 1, 128, 4, len(blob))
    (r,) = c.request(5, b"", 500, 100)
    assert (r[2], r[6], r[7]) == (128, 500, blob[500:600])       # the offset echoed
    (r,) = c.request(5, b"", len(blob), 100)
    assert (r[2], r[7][0]) == (129, 6)                           # EOF
    got = c.request(15, b"", 239, DATA_LEN, steps=5)
    assert [g[0] for g in got] == list(range(c.seq + 1, c.seq + 1 + len(got)))   # seq + 1, + 2, ...
    assert got[-1][5] == 1 and all(g[5] == 0 for g in got[:-1])   # burst_complete on the last
    data = {g[6]: g[7] for g in got}
    del data[239 * 4]                                            # a packet lost on the way
    (r,) = c.request(5, b"", 239 * 4, DATA_LEN)                  # the client fills the gap
    data[r[6]] = r[7]
    assert b"".join(data[k] for k in sorted(data)) == blob[239:]
    (r,) = c.request(14, b"/etc/extras/parameters.json\0")
    assert struct.unpack("<I", r[7])[0] == crc32(tree.files[PARAMETERS_PATH])
    assert crc32(b"\xff") == 0x2D02EF8D and crc32(b"abc") != zlib.crc32(b"abc")   # MAVLink's, not zlib's
    for op in (6, 7, 8, 9, 10, 11, 12, 13):                      # writing: FileProtected
        (r,) = c.request(op, b"/etc/x\0")
        assert (r[2], r[4], r[7][0]) == (129, op, 9)
    (r,) = c.request(42)
    assert (r[2], r[7][0]) == (129, 7)                           # UnknownCommand
    for op in (1, 2):
        (r,) = c.request(op)
        assert (r[2], r[4], r[3]) == (128, op, 0)                # Terminate / Reset: ACK, always
    (r,) = c.request(5, b"", 0, 10)
    assert (r[2], r[7][0]) == (129, 4)                           # the session is gone


def test_component_metadata_points_at_a_parameter_file_with_every_served_parameter(tmp_path):
    tree, _ = _tree(tmp_path)
    c = _Client(tree)
    out = c.link.fs.params
    msgs = []
    c.link.handle(parse_datagram(parser(), c.gcs.command_long_encode(
        1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_COMPONENT_METADATA, 0, 0, 0, 0, 0, 0).pack(c.gcs))[0],
        GCS)
    msgs = c._take()
    (meta,) = [m for m in msgs if m.get_type() == "COMPONENT_METADATA"]
    (ack,) = [m for m in msgs if m.get_type() == "COMMAND_ACK"]
    assert ack.result == M.MAV_RESULT_ACCEPTED and meta.get_srcComponent() == 1
    assert meta.uri == "mftp://etc/extras/component_general.json"
    assert meta.file_crc == crc32(tree.files[GENERAL_PATH])
    general = json.loads(tree.files[GENERAL_PATH])
    ptype, etype = general["metadataTypes"]
    assert (general["version"], ptype["type"], ptype["uri"]) == (1, 1, "mftp://etc/extras/parameters.json")
    assert ptype["fileCrc"] == crc32(tree.files[PARAMETERS_PATH])
    assert (etype["type"], etype["uri"], etype["fileCrc"]) == (4, "mftp://etc/extras/all_events.json",
                                                              crc32(tree.files[EVENTS_PATH]))
    doc = json.loads(tree.files[PARAMETERS_PATH])
    by_name = {p["name"]: p for p in doc["parameters"]}
    assert set(by_name) == {s.name for s in out.specs}            # every served parameter, once
    for s in out.specs:
        p = by_name[s.name]
        assert {"units", "min", "max", "default", "type", "shortDesc", "group"} <= set(p)
        assert p["units"] == s.unit and p["min"] == s.min and p["max"] == s.max
        assert p["type"] == ("Int32" if s.type == "int" else "Float")
    assert by_name["NAV_DLL_ACT"] == {**by_name["NAV_DLL_ACT"], "type": "Int32", "default": 0, "min": 0, "max": 3}
    assert by_name["GF_ACTION"]["default"] == 2 and by_name["MPC_XY_CRUISE"]["units"] == "m/s"
    belief = [p for p in doc["parameters"] if p["group"] == "Belief airframe"]
    assert belief and all(p["default"] == out.values[p["name"]] for p in belief)   # the airframe file's values
    law = [p for p in doc["parameters"] if p["group"] == "Controller"]
    assert law                                                     # the flying law's own parameters too
