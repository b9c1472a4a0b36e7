"""Closed-loop HTTP/1.1 load for the tests, run as its own process (so its CPU and its
interpreter lock are not the service's):

    python -m tests.app.loadgen HOST PORT TOKEN CLIENTS SECONDS PATH [PATH ...]

Each of ``CLIENTS`` keep-alive connections sends the next GET (paths in turn) as soon as the
previous answer has arrived, for ``SECONDS``. Prints one JSON line: answers per status code,
requests per second, latency p50/p99 (ms) and the requests with no answer within 10 s.
Bounded in time: every request has a 10 s deadline and the run stops after ``SECONDS``.
"""

from __future__ import annotations

import asyncio
import json
import sys
import time

ANSWER_TIMEOUT_S = 10.0


async def _one(
    reader: asyncio.StreamReader, writer: asyncio.StreamWriter, request: bytes
) -> int:
    writer.write(request)
    await writer.drain()
    head = await reader.readuntil(b"\r\n\r\n")
    status = int(head.split(b" ", 2)[1])
    length = 0
    for line in head.split(b"\r\n")[1:]:
        name, _, value = line.partition(b":")
        if name.strip().lower() == b"content-length":
            length = int(value.strip())
    if length:
        await reader.readexactly(length)
    return status


async def _client(host: str, port: int, requests: list[bytes], until: float, out: dict) -> None:
    reader = writer = None
    i = 0
    while time.monotonic() < until:
        if writer is None:
            reader, writer = await asyncio.open_connection(host, port)
        t0 = time.monotonic()
        try:
            status = await asyncio.wait_for(
                _one(reader, writer, requests[i % len(requests)]), ANSWER_TIMEOUT_S
            )  # type: ignore[arg-type]
        except (TimeoutError, ConnectionError, asyncio.IncompleteReadError):
            out["timeouts"] += 1
            writer.close()
            writer = None
            continue
        out["latencies"].append(time.monotonic() - t0)
        out["status"][status] = out["status"].get(status, 0) + 1
        i += 1
    if writer is not None:
        writer.close()


async def run(host: str, port: int, token: str, clients: int, seconds: float,
              paths: list[str]) -> dict:  # fmt: skip
    requests = [
        (f"GET {p} HTTP/1.1\r\nHost: {host}:{port}\r\nAuthorization: Bearer {token}\r\n\r\n")
        .encode()
        for p in paths
    ]
    out: dict = {"status": {}, "latencies": [], "timeouts": 0}
    t0 = time.monotonic()
    until = t0 + seconds
    await asyncio.gather(*(_client(host, port, requests, until, out) for _ in range(clients)))
    elapsed = time.monotonic() - t0
    lat = sorted(out["latencies"])

    def pct(q: float) -> float | None:
        return round(lat[min(len(lat) - 1, int(q * len(lat)))] * 1e3, 1) if lat else None

    return {"answers": len(lat), "rps": round(len(lat) / elapsed, 1), "status": out["status"],
            "p50_ms": pct(0.5), "p99_ms": pct(0.99), "timeouts": out["timeouts"]}  # fmt: skip


def main(argv: list[str]) -> None:
    host, port, token, clients, seconds, *paths = argv
    print(json.dumps(asyncio.run(run(host, int(port), token, int(clients), float(seconds),
                                     paths))))  # fmt: skip


if __name__ == "__main__":
    main(sys.argv[1:])
