"""The physics process's configuration: its HIL link (:class:`LinkConfig`; the world is a
``sim.world.WorldConfig``) and its sections of a run's configuration file (``params.runconfig``):
``world``, ``link`` and ``physics`` (the run: duration, log). Pure data and checks."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from autopilot.mavlink.endpoints import parse_endpoint
from autopilot.mavlink.linkfault import FaultSpec, check_hil_fault
from params.errors import BadInput
from sim.world import WorldConfig


@dataclass(frozen=True)
class LinkConfig:
    """The physics process's side of the HIL link (the world is a ``sim.world.WorldConfig``)."""

    hil_url: str = "udpin:127.0.0.1:4560"
    speed: float | None = None                  #: None: lockstep; else real time times this
    resend_ms: float = 200.0                    #: lockstep: wall ms of silence before a re-send
    reply_timeout_s: float = 10.0               #: lockstep: wall s of silence that end the run
    hil_fault: FaultSpec | None = None          #: this side's impairment, in simulated time
    fault_seed: int = 0
    spin_us: float = 0.0                        #: poll this long before blocking on a receive

    def to_dict(self) -> dict:
        out = dataclasses.asdict(self)
        if self.hil_fault is not None:
            out["hil_fault"] = {k: (None if isinstance(v, float) and math.isinf(v) else v)
                                for k, v in out["hil_fault"].items()}
        return out

    @classmethod
    def from_dict(cls, data: dict, where: str = "link") -> "LinkConfig":
        """The configuration of :meth:`to_dict`'s form, checked; BadInput naming the key."""
        if not isinstance(data, dict):
            raise BadInput(f"{where}: expected a table of the HIL link's options")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise BadInput(f"{where}: unknown key(s) {', '.join(unknown)} (the link's: {', '.join(sorted(names))})")
        kw = dict(data)
        if kw.get("hil_fault") is not None:
            f = dict(kw["hil_fault"])
            if f.get("rate_bps", 0) is None:
                f["rate_bps"] = math.inf
            f["blackouts"] = tuple(tuple(b) for b in f.get("blackouts", ()))
            try:
                kw["hil_fault"] = check_hil_fault(FaultSpec(**f))
            except TypeError as exc:
                raise BadInput(f"{where}: hil_fault: {exc}") from None
        try:
            return cls(**kw).check()
        except TypeError as exc:
            raise BadInput(f"{where}: {exc}") from None

    def check(self) -> "LinkConfig":
        if self.speed is not None and not 0.1 <= self.speed <= 50.0:
            raise BadInput(f"--speed must be in [0.1, 50], got {self.speed:g}")
        if not (math.isfinite(self.resend_ms) and 0.1 <= self.resend_ms <= 10_000):
            raise BadInput(f"--resend-ms must be in [0.1, 10000], got {self.resend_ms!r}")
        if not (math.isfinite(self.spin_us) and 0.0 <= self.spin_us <= 100_000.0):
            raise BadInput(f"--spin-us must be in [0, 100000], got {self.spin_us!r}")
        parse_endpoint(self.hil_url, ("udpin",))
        return self


#: the physics process's settings in a run configuration (``params.runconfig``), with defaults
PHYSICS_KEYS = {"duration_s": 60.0, "log": None, "log_every": 1, "link_timeout_s": 30.0, "profile": False}


def config_sections(doc: dict, path: str) -> tuple[WorldConfig, LinkConfig, dict]:
    """The world, the link and the physics process's settings of a run configuration, checked."""
    world = WorldConfig.from_dict(doc.get("world"), f"{path}: world")
    link = LinkConfig.from_dict(doc.get("link"), f"{path}: link")
    phys = doc.get("physics")
    if not isinstance(phys, dict) or set(phys) - set(PHYSICS_KEYS):
        raise BadInput(f"{path}: physics: expected the keys {', '.join(PHYSICS_KEYS)}, got {phys!r}")
    return world, link, {**PHYSICS_KEYS, **phys}
