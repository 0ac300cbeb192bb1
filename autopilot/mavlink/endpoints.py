"""MAVLink endpoint URLs as PX4 / MAVProxy / MAVSDK write them: ``udpin:HOST:PORT`` listens,
``udpout:HOST:PORT`` sends to a listener."""

from __future__ import annotations

from params.errors import BadInput


def parse_endpoint(url: str, kinds=("udpin", "udpout")) -> tuple[str, str, int]:
    """``udpin:HOST:PORT`` / ``udpout:HOST:PORT`` -> (kind, host, port); BadInput otherwise."""
    parts = url.split(":")
    if len(parts) != 3 or parts[0] not in kinds:
        raise BadInput(f"endpoint {url!r}: expected {' or '.join(k + ':HOST:PORT' for k in kinds)}")
    try:
        port = int(parts[2])
    except ValueError:
        raise BadInput(f"endpoint {url!r}: port must be a number") from None
    if not 0 < port < 65536:
        raise BadInput(f"endpoint {url!r}: port out of range")
    return parts[0], parts[1], port
