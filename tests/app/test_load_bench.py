"""``bench/load.py``'s HTTP client and closed-loop counting against a tiny local server."""

from __future__ import annotations

import asyncio
import importlib.util
import random
import sys
import time
from pathlib import Path

BENCH = Path(__file__).resolve().parents[2] / "bench" / "load.py"


def load_bench():
    spec = importlib.util.spec_from_file_location("bench_load", BENCH)
    assert spec is not None and spec.loader is not None
    bench = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = bench  # its dataclasses look their module up
    spec.loader.exec_module(bench)
    return bench


async def serve(handler):
    """A server on 127.0.0.1 answering each request line with ``handler(path)``: bytes to
    write, ``None`` to never answer, ``b""`` to close the connection."""

    async def on_client(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            while True:
                head = await reader.readuntil(b"\r\n\r\n")
                lines = head.decode().split("\r\n")
                length = next((int(h.split(":")[1]) for h in lines
                               if h.lower().startswith("content-length:")), 0)  # fmt: skip
                await reader.readexactly(length)
                answer = handler(lines[0].split(" ")[1])
                if answer is None:
                    await asyncio.sleep(3600)
                if not answer:
                    writer.close()
                    return
                writer.write(answer)
                await writer.drain()
        except (asyncio.IncompleteReadError, ConnectionError):
            writer.close()

    server = await asyncio.start_server(on_client, "127.0.0.1", 0)
    return server, server.sockets[0].getsockname()[1]


def ok(body: bytes, status: str = "200 OK", extra: str = "") -> bytes:
    return (f"HTTP/1.1 {status}\r\ncontent-length: {len(body)}\r\n{extra}\r\n").encode() + body


def test_the_client_parses_answers_on_one_kept_connection_and_reports_no_answer():
    bench = load_bench()

    def handler(path: str) -> bytes | None:
        return {
            "/len": ok(b'{"a": 1}'),
            "/chunked": b"HTTP/1.1 200 OK\r\ntransfer-encoding: chunked\r\n\r\n"
            b"3\r\nabc\r\n2\r\nde\r\n0\r\n\r\n",
            "/busy": ok(b"{}", "503 Service Unavailable", "retry-after: 1\r\n"),
            "/hang": None,
            "/close": b"",
        }[path]

    async def run() -> None:
        server, port = await serve(handler)
        async with server:
            h = bench.Http("127.0.0.1", port, "tok", timeout_s=0.3)
            assert await h.request("GET", "/len") == (200, {"content-length": "8"}, b'{"a": 1}')
            status, _, body = await h.request("POST", "/chunked", '{"x": 1}')
            assert (status, body) == (200, b"abcde")
            status, headers, _ = await h.request("GET", "/busy")
            assert status == 503 and headers["retry-after"] == "1"
            assert h.opened == 1  # keep-alive: one connection for the three
            t0 = time.perf_counter()
            try:
                await h.request("GET", "/hang")
                raise AssertionError("a request without an answer returned")
            except bench.NoAnswerError as err:
                assert err.timeout and 0.25 < time.perf_counter() - t0 < 1.0
            try:
                await h.request("GET", "/close")
                raise AssertionError("a closed connection gave an answer")
            except bench.NoAnswerError as err:
                assert not err.timeout
            assert (await h.request("GET", "/len"))[0] == 200 and h.opened == 3  # reopened
            h.close()

    asyncio.run(run())


def test_closed_loop_counts_answers_statuses_and_timeouts_in_the_window():
    bench = load_bench()
    hung: list[str] = []

    def handler(path: str) -> bytes | None:
        if path == "/hang":
            hung.append(path)
            return None
        return ok(b"{}", "503 Service Unavailable", "retry-after: 1\r\n") if path == "/busy" \
            else ok(b"{}")

    async def run():
        server, port = await serve(handler)
        async with server:
            stats = bench.ClientStats()
            conn = bench.Http("127.0.0.1", port, None, timeout_s=0.2)
            requests = [("GET", "/ok", None)] * 8 + [("GET", "/busy", None), ("GET", "/hang", None)]
            t_start = time.time()
            await bench.closed_loop(conn, requests, random.Random(1), t_start, t_start + 1.5,
                                    stats, max_requests=400)  # fmt: skip
            conn.close()
            return stats

    stats = asyncio.run(run())
    assert stats.timeouts == len(hung) >= 1 and stats.failed == 0
    assert stats.reconnects == stats.timeouts
    assert stats.statuses.get("503", 0) == stats.retry_after_503 >= 1
    assert stats.answered == sum(stats.statuses.values()) == len(stats.latencies_ms)
    assert stats.statuses["2xx"] > stats.statuses["503"]


def test_one_second_buckets_and_quantiles():
    bench = load_bench()
    t0 = 1000.0
    arrivals = [t0 + k * 0.05 for k in range(60)]  # 3 s at 20 Hz
    del arrivals[25]  # one missing in the second bucket
    assert bench.min_bucket(arrivals, t0, t0 + 3.0) == 19
    assert bench.min_bucket(arrivals, t0, t0 + 3.5) == 19  # only complete buckets
    assert bench.quantile([1.0, 2.0, 3.0, 4.0], 0.5) == 2.5
    assert bench.percentile([10.0, float("nan")], 99) == float("inf")  # no answer is worst
