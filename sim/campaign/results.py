"""A campaign's output directory: ``results.jsonl`` (one line per flight, as flights finish),
``campaign.json`` (what the flights depend on: ``replay`` and ``--resume`` read it), the
per-flight error traces (``traces/ID.npz``, for the envelope plots), ``summary.json`` and
``summary.md``.

``results.jsonl`` is only appended to, one whole line per write, flushed and fsynced: a stop at
any moment (Ctrl-C, SIGTERM, a crash) leaves complete lines, plus at most one torn last line,
which ``--resume`` drops (with the failed flights, which it flies again). The other files are
written atomically (a temporary file renamed).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from params.errors import BadInput
from params.files import atomic_write

RESULTS = "results.jsonl"
META = "campaign.json"
SUMMARY_JSON = "summary.json"
SUMMARY_MD = "summary.md"
TRACES = "traces"
#: figures that vary from run to run (wall-clock time): everything else of a line is reproducible
WALL_KEYS = ("wall_s", "wall_time_s")


class CampaignDirError(BadInput):
    """An output directory that cannot be used as asked (the message says why and what to do)."""


def read_results(path: Path) -> tuple[list[dict], int]:
    """The complete lines of a results file, and how many lines were torn or unreadable."""
    records, bad = [], 0
    if not path.exists():
        return records, bad
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            if not line.endswith("\n"):
                bad += 1                      # torn by a stop mid-write
                continue
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                bad += 1
                continue
            if isinstance(rec, dict) and isinstance(rec.get("id"), str):
                records.append(rec)
            else:
                bad += 1
    return records, bad


class ResultsDir:
    """The output directory of one campaign run (see the module docstring)."""

    def __init__(self, out: str | Path, meta: dict, resume: bool):
        self.dir = Path(out)
        if self.dir.exists() and not self.dir.is_dir():
            raise CampaignDirError(f"--out {out}: exists and is not a directory")
        self.dir.mkdir(parents=True, exist_ok=True)
        self.path = self.dir / RESULTS
        old_meta = self._read_meta()
        records, torn = read_results(self.path)
        if (records or torn) and not resume:
            raise CampaignDirError(f"{self.path} already holds {len(records)} flights: --resume continues "
                                   "that campaign, or choose another --out")
        if resume and old_meta is not None and old_meta.get("defining") != meta["defining"]:
            raise CampaignDirError(f"{self.dir / META}: --resume of a different campaign (its spec, "
                                   f"{old_meta.get('spec_file')}, flew other flights); choose another --out")
        self.failed_before = [r for r in records if "error" in r]
        keep = [r for r in records if "error" not in r]
        self.records: dict[str, dict] = {}
        for r in keep:
            self.records.setdefault(r["id"], r)
        self.dropped = torn + len(self.failed_before) + (len(keep) - len(self.records))
        if self.dropped:                       # rewrite without the torn, failed or repeated lines
            atomic_write(self.path, lambda fh: fh.writelines(_line(r) for r in self.records.values()))
        atomic_write(self.dir / META, lambda fh: json.dump(meta, fh, indent=2))
        (self.dir / TRACES).mkdir(exist_ok=True)
        self._fh = open(self.path, "a", encoding="utf-8")

    def _read_meta(self) -> dict | None:
        try:
            with open(self.dir / META, encoding="utf-8") as fh:
                return json.load(fh)
        except (OSError, json.JSONDecodeError):
            return None

    def add(self, record: dict, trace: dict | None) -> None:
        """Append one flight's line (once per id) and write its trace."""
        if record["id"] in self.records:
            return
        if trace is not None:                  # renamed into place, not fsynced: a plot's input
            final = self.dir / TRACES / f"{record['id']}.npz"
            tmp = final.with_name(f".{final.name}.tmp")
            with open(tmp, "wb") as fh:
                np.savez(fh, **trace)
            os.replace(tmp, final)
        self._fh.write(_line(record))
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self.records[record["id"]] = record

    def trace(self, fid: str) -> dict | None:
        try:
            with np.load(self.dir / TRACES / f"{fid}.npz") as z:
                return {k: z[k] for k in z.files}
        except (OSError, ValueError):
            return None

    def close(self) -> None:
        self._fh.close()


def _line(record: dict) -> str:
    return json.dumps(record, allow_nan=False, separators=(", ", ": ")) + "\n"


def load_meta(out: str | Path) -> dict:
    path = Path(out) / META
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except FileNotFoundError:
        raise CampaignDirError(f"{out}: not a campaign directory (no {META})") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise CampaignDirError(f"{path}: unreadable: {exc}") from None


def find_record(out: str | Path, fid: str) -> dict:
    records, _ = read_results(Path(out) / RESULTS)
    for r in records:
        if r["id"] == fid:
            return r
    raise CampaignDirError(f"{Path(out) / RESULTS}: no flight with id {fid!r} ({len(records)} flights recorded)")


# -- summary ------------------------------------------------------------------------------------

def _worst(values) -> float | None:
    vals = [v for v in values if v is not None]
    return max(vals) if vals else None


VERDICTS = ("stable", "degraded", "lost")


def record_verdict(r: dict) -> str:
    """A results line's verdict (``sim.inprocess.metrics.judge``); a line written before verdicts
    existed (a campaign resumed across versions) has only ``stable``: not stable and with a
    non-finite (null) position error is ``lost``, otherwise ``degraded``."""
    v = r.get("verdict")
    if v in VERDICTS:
        return v
    return "stable" if r.get("stable") else "lost" if r.get("pos_err_max_m") is None else "degraded"


def groups(plans, records: dict[str, dict]) -> list[dict]:
    """Per law x set x delay (in plan order): ``n`` flights planned, ``done`` (recorded),
    ``flown`` (done without an error), the verdicts' counts (``stable``, ``degraded``, ``lost``),
    ``failed`` (raised: an error, no verdict), ``stable_fraction`` of the flown ones (None if none
    was flown), worst and median errors over the flown ones."""
    out: dict[tuple, dict] = {}
    for plan in plans:
        c = plan.coords
        key = (c["law"], c["set"], c["delay_samples"])
        g = out.setdefault(key, {"law": key[0], "set": key[1], "delay_samples": key[2], "n": 0, "done": 0,
                                 "flown": 0, **{v: 0 for v in VERDICTS}, "failed": 0, "_pos": [], "_att": [],
                                 "_final": [], "_final_att": []})
        g["n"] += 1
        r = records.get(plan.id)
        if r is None:
            continue
        g["done"] += 1
        if "error" in r:
            g["failed"] += 1
            continue
        g["flown"] += 1
        g[record_verdict(r)] += 1
        g["_pos"].append(r["pos_err_max_m"])
        g["_att"].append(r["att_err_max_deg"])
        g["_final"].append(r["final_pos_err_m"])
        g["_final_att"].append(r["final_att_err_deg"])
    result = []
    for g in out.values():
        pos, att, fin, fin_att = g.pop("_pos"), g.pop("_att"), g.pop("_final"), g.pop("_final_att")
        g["stable_fraction"] = g["stable"] / g["flown"] if g["flown"] else None
        g.update(pos_err_max_m=_worst(pos), att_err_max_deg=_worst(att), final_pos_err_max_m=_worst(fin),
                 final_att_err_max_deg=_worst(fin_att), pos_err_median_m=_median(pos), att_err_median_deg=_median(att))
        result.append(g)
    return result


def _median(values) -> float | None:
    vals = [v if v is not None else float("inf") for v in values]
    return float(np.median(vals)) if vals and np.isfinite(np.median(vals)) else None


def summary(spec, plans, records: dict[str, dict], engine: str, workers: int, wall_s: float,
            flown: int, retried: int | None = None) -> dict:
    """``summary.json``: the campaign's figures (see ``tiltsitl campaign run --help``)."""
    ids = {p.id for p in plans}
    mine = {k: v for k, v in records.items() if k in ids}
    failed = [{"id": r["id"], **{k: r[k] for k in ("law", "set", "sample", "delay_samples") if k in r},
               "error": r["error"]} for r in mine.values() if "error" in r]
    return {"campaign": spec.name, "spec": spec.file, "section": spec.section, "flights": len(plans),
            "done": len(mine), "not_flown": len(plans) - len(mine), "complete": len(mine) == len(plans),
            "failed": failed, "verdicts": {v: sum(record_verdict(r) == v for r in mine.values() if "error" not in r)
                                           for v in VERDICTS},
            "wall_s": wall_s, "flown": flown, "flights_per_s": flown / wall_s if wall_s > 0 else 0.0,
            "engine": engine, "workers": workers, "retried": retried,
            "stable_criteria": {"pos_err_max_m": spec.stable.pos_err_max_m,
                                "att_err_max_deg": spec.stable.att_err_max_deg,
                                "final_pos_err_m": spec.stable.final_pos_err_m},
            "groups": groups(plans, mine)}


def progress_line(s: dict) -> str:
    """``all 180 flights flown`` or ``interrupted: 57 of 180 flown, 123 not flown``."""
    if s["complete"]:
        return f"all {s['flights']} flights flown"
    return f"interrupted: {s['done']} of {s['flights']} flown, {s['not_flown']} not flown"


def _fmt(v, digits: int = 3, flown: bool = True) -> str:
    """A worst or median error; "diverged" for None among flights, "—" when none was flown."""
    if not flown:
        return "—"
    return "diverged" if v is None else f"{v:.{digits}f}"


#: summary.md's error columns: (group key, digits)
_ERROR_COLUMNS = (("pos_err_max_m", 3), ("pos_err_median_m", 3), ("att_err_max_deg", 2), ("att_err_median_deg", 2),
                  ("final_pos_err_max_m", 4), ("final_att_err_max_deg", 2))


def summary_markdown(spec, s: dict) -> str:
    """``summary.md``: per law and set, stable count and worst errors beside the thesis' claim."""
    c = s["stable_criteria"]
    lines = [f"# Campaign `{s['campaign']}`" + (f" (thesis §{spec.section})" if spec.section else ""), ""]
    if spec.description:
        lines += [spec.description, ""]
    v = s["verdicts"]
    lines += [f"{progress_line(s)}: {v['stable']} stable, {v['degraded']} degraded, {v['lost']} lost, "
              f"{len(s['failed'])} failed (an error); {s['flown']} flown by this run in {s['wall_s']:.1f} s "
              f"({s['flights_per_s']:.2f} flights/s, engine {s['engine']}, {s['workers']} workers). Scenario "
              f"`{spec.scenario}` on `{spec.airframe}`, feedback `{spec.feedback}` at {spec.rate_hz:g} Hz.", "",
              f"*Stable*: position error < {c['pos_err_max_m']:g} m, attitude error < {c['att_err_max_deg']:g} deg "
              f"and last second's position error < {c['final_pos_err_m']:g} m; *degraded*: finite, a bound "
              "exceeded; *lost*: diverged, hit the ground or the law failed (docs/verdicts.md). Counts over "
              "the flights flown (a flight not flown counts in no column).", "",
              "| law | set | delay | stable / flown | degraded | lost | worst pos. err. (m) | median (m) "
              "| worst att. err. (deg) | median (deg) | worst final pos. err. (m) | worst final att. err. (deg) |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for g in s["groups"]:
        rest = [f"{g['failed']} failed" if g["failed"] else "", f"{g['n'] - g['done']} not flown"
                if g["done"] < g["n"] else ""]
        note = ", ".join(x for x in rest if x)
        lines.append(f"| {g['law']} | {g['set']} | {g['delay_samples']} | {g['stable']}/{g['flown']}"
                     f"{' (' + note + ')' if note else ''} | {g['degraded']} | {g['lost']} | "
                     + " | ".join(_fmt(g[k], d, g["flown"] > 0) for k, d in _ERROR_COLUMNS) + " |")
    if spec.claims:
        lines += ["", "## The thesis' claims", ""]
        for law, claim in spec.claims.items():
            mine = [g for g in s["groups"] if g["law"] == law]
            measured = "; ".join(f"{g['set']}" + (f" delay {g['delay_samples']}" if len(spec.delay_samples) > 1
                                                  or g['delay_samples'] else "")
                                 + f": {g['stable']}/{g['flown']} stable" for g in mine)
            lines.append(f"- **{law}** — thesis: {claim} — measured: {measured}.")
    if s["failed"]:
        lines += ["", "## Failed flights", ""]
        lines += [f"- `{f['id']}` ({f['law']}, {f.get('set')}, sample {f.get('sample')}): {f['error']}"
                  for f in s["failed"]]
    return "\n".join(lines) + "\n"


def write_summary(out: Path, spec, s: dict) -> None:
    atomic_write(out / SUMMARY_JSON, lambda fh: json.dump(s, fh, indent=2, allow_nan=False))
    atomic_write(out / SUMMARY_MD, lambda fh: fh.write(summary_markdown(spec, s)))
