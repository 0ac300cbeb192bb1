"""Progress of the long commands (campaigns, the mu analyses, ``results``): a tqdm bar on a
terminal, a plain line every few seconds otherwise, always on stderr (stdout stays the command's
output: its text, or its ``--json`` document). Wall-clock time is read for the display only."""

from __future__ import annotations

import sys
import time

PLAIN_EVERY_S = 5.0            #: a plain progress line at most this often (not on a terminal)


class Progress:
    """``done`` / ``total`` ``unit``s (and failures, with ``failures``), rate and ETA."""

    def __init__(self, desc: str, total: int, unit: str = "step", done: int = 0, stream=None,
                 enabled: bool = True, failures: bool = False):
        self.desc, self.total, self.unit, self.done, self.failed = desc, total, unit, done, 0
        self.failures = failures
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.start_done = done
        self.t0 = self.t_last = time.monotonic()
        self.bar = None
        if enabled and getattr(self.stream, "isatty", lambda: False)():
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=done, desc=desc, unit=unit, file=self.stream, dynamic_ncols=True)

    def update(self, n: int = 1, failed: bool = False) -> None:
        self.done += n
        self.failed += failed
        if self.bar is not None:
            self.bar.update(n)
            if self.failures:
                self.bar.set_postfix(failed=self.failed, refresh=False)
            return
        now = time.monotonic()
        if self.enabled and (now - self.t_last >= PLAIN_EVERY_S or self.done == self.total):
            self.t_last = now
            print(self.line(now), file=self.stream, flush=True)

    def line(self, now: float) -> str:
        rate = (self.done - self.start_done) / max(now - self.t0, 1e-9)
        eta = (self.total - self.done) / rate if rate > 0 else float("inf")
        failed = f", {self.failed} failed" if self.failures else ""
        return f"{self.desc}: {self.done}/{self.total} {self.unit}s{failed}, {rate:.2f} {self.unit}s/s, ETA {eta:.0f} s"

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
