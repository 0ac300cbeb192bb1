"""``tiltgcs``: the ground station command line (placeholder-free: only what exists is offered)."""

from __future__ import annotations

import argparse
import sys
from typing import Sequence


def build_parser() -> argparse.ArgumentParser:
    return argparse.ArgumentParser(prog="tiltgcs", description="tiltsitl ground station.")


def main(argv: Sequence[str] | None = None) -> int:
    build_parser().parse_args(argv)
    return 0


if __name__ == "__main__":
    sys.exit(main())
