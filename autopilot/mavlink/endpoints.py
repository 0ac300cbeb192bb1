"""MAVLink endpoint URLs as PX4 / MAVProxy / MAVSDK write them: ``udpin:HOST:PORT`` listens,
``udpout:HOST:PORT`` sends to a listener."""

from __future__ import annotations


def parse_endpoint(url: str, kinds=("udpin", "udpout")) -> tuple[str, str, int]:
    """``udpin:HOST:PORT`` / ``udpout:HOST:PORT`` -> (kind, host, port); ValueError otherwise."""
    parts = url.split(":")
    if len(parts) != 3 or parts[0] not in kinds:
        raise ValueError(f"endpoint {url!r}: expected {' or '.join(k + ':HOST:PORT' for k in kinds)}")
    try:
        port = int(parts[2])
    except ValueError:
        raise ValueError(f"endpoint {url!r}: port must be a number") from None
    if not 0 < port < 65536:
        raise ValueError(f"endpoint {url!r}: port out of range")
    return parts[0], parts[1], port
