"""Real-time emulator: the DSP twin on a 1 kHz wall-clock schedule behind a pty or TCP port.

:class:`RealTimeServer` runs one thread that interleaves the control periods and the host
I/O the way the board's main loop does: it waits for the next wake-up in ``select``
(serving host bytes as they arrive, so an ACK leaves at once), runs the control periods due
by then with :meth:`FirmwareLink.advance` (sensors -> supervisor -> control -> PWM -> plant,
each period computed in full at its 1 ms step of simulated time), and writes what the link
produced (telemetry every 50 ms, fault reports, answers).

The loop wakes every ``ticks_per_wake`` periods (default 10, i.e. 100 wake-ups/s) and at
every telemetry tick, not once per period: the control periods between two wake-ups are
computed in one call of the compiled twin (the per-call cost, not the arithmetic, dominated
a 1 kHz Python loop: ~18 % of a core per idle 4-finger board). Simulated time stays on the
1 kHz schedule and host input keeps its place in it: before host bytes are applied, the
periods due by their arrival (``floor((now - t0) / period)``) are computed, so a command or
heartbeat takes effect at the period boundary it arrived in, as with one wake-up per period.
What changes is only when the board's own output leaves: telemetry still leaves at its
tick's deadline (a wake-up falls on every telemetry tick); a fault report raised by the
supervisor in period ``k`` leaves at the next wake-up, at most ``ticks_per_wake - 1`` ms
after ``k``'s deadline (its TICK field still names ``k``). ``ticks_per_wake=1`` is the
one-wake-up-per-period loop.

Deadlines are absolute (``t0 + k * period``), so lateness never accumulates into drift; the
lateness of each wake-up is recorded as the loop's jitter. If the process is stalled for
more than ``max_catchup_s`` the schedule is moved forward instead of running a burst of late
ticks (counted in ``skipped_ticks``).

Control commands (fault injection, statistics) are executed by the loop thread between
ticks, either from another thread (:meth:`RealTimeServer.call`) or as text lines on a file
descriptor (the ``exohand emulator`` process reads them from stdin, see :meth:`execute`).
"""

from __future__ import annotations

import contextlib
import gc
import json
import os
import queue
import select
import threading
import time
from array import array
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any, TypeVar

from device.emulator.link import FirmwareLink, FrameFaults
from device.emulator.transport import Transport

_T = TypeVar("_T")


class JitterLog:
    """Lateness of tick starts (s), kept for the last ``capacity`` ticks."""

    def __init__(self, capacity: int = 120_000) -> None:
        self._buf = array("d", bytes(8 * capacity))
        self._n = 0
        self.capacity = capacity

    def add(self, lateness_s: float) -> None:
        self._buf[self._n % self.capacity] = lateness_s
        self._n += 1

    def clear(self) -> None:
        self._n = 0

    def summary(self) -> dict[str, float]:
        """p50, p99 and max lateness in microseconds over the kept ticks."""
        n = min(self._n, self.capacity)
        if n == 0:
            return {"n": 0, "p50_us": 0.0, "p99_us": 0.0, "max_us": 0.0}
        values = sorted(self._buf[:n])
        return {
            "n": n,
            "p50_us": values[n // 2] * 1e6,
            "p99_us": values[min(n - 1, int(0.99 * n))] * 1e6,
            "max_us": values[-1] * 1e6,
        }


class RealTimeServer:
    """Run ``link`` at its control period on the wall clock, its bytes on ``transport``."""

    def __init__(
        self,
        link: FirmwareLink,
        transport: Transport,
        *,
        control_fd: int | None = None,
        reply: Callable[[str], None] | None = None,
        max_catchup_s: float = 0.1,
        clock: Callable[[], float] = time.monotonic,
        freeze_gc: bool = False,
        ticks_per_wake: int = 10,
    ) -> None:
        if ticks_per_wake < 1:
            raise ValueError(f"ticks_per_wake must be >= 1, got {ticks_per_wake}")
        self.link = link
        self.ticks_per_wake = ticks_per_wake
        self.transport = transport
        self.jitter = JitterLog()
        self.skipped_ticks = 0
        self.max_catchup_s = max_catchup_s
        self.freeze_gc = freeze_gc  # the process exists for this loop (``exohand emulator``)
        self._clock = clock
        self._control_fd = control_fd
        self._control_buf = b""
        self._reply = reply or (lambda line: None)
        self._calls: queue.Queue[tuple[Callable[[], Any], Future[Any]]] = queue.Queue()
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_r, False)
        self._running = False
        self._stopping = False
        self._replug_at: float | None = None
        self._ready = threading.Event()
        # schedule: period k (counted from the loop's start) is due at t0 + k * period
        self._t0 = 0.0
        self._k = 0

    # ---------------------------------------------------------------- control from threads

    def call(self, fn: Callable[[], _T]) -> Future[_T]:
        """Run ``fn`` in the loop thread between two ticks; the future carries its result."""
        fut: Future[_T] = Future()
        self._calls.put((fn, fut))
        with contextlib.suppress(OSError):
            os.write(self._wake_w, b"x")
        return fut

    def stop(self) -> None:
        """Ask the loop to end after the current tick (from any thread)."""
        self._stopping = True
        with contextlib.suppress(OSError):
            os.write(self._wake_w, b"x")

    def wait_ready(self, timeout_s: float = 5.0) -> bool:
        """Block until the loop runs its first tick (the port is open and served)."""
        return self._ready.wait(timeout_s)

    def start_thread(self) -> threading.Thread:
        """Run the loop in a daemon thread (the in-process variant of the emulator process)."""
        t = threading.Thread(target=self.run, name="exohand-emulator", daemon=True)
        t.start()
        self.wait_ready()
        return t

    # ---------------------------------------------------------------- commands

    def unplug(self, for_s: float | None = None) -> None:
        """Pull the cable (loop thread); plug it back after ``for_s`` seconds if given."""
        self.transport.unplug()
        self.link.reset_connection()
        self._replug_at = None if for_s is None else self._clock() + for_s

    def replug(self) -> None:
        self._replug_at = None
        self.transport.replug()

    def stats(self) -> dict[str, Any]:
        c = self.link.counters
        return {
            "tick": self.link.tick_count,
            "time_s": self.link.tick_count * self.link.period_s,
            "endpoint": self.transport.endpoint(),
            "plugged": self.transport.plugged,
            "jitter": self.jitter.summary(),
            "skipped_ticks": self.skipped_ticks,
            "frames_rx": c.frames_rx,
            "frames_tx": c.frames_tx,
            "telemetry_tx": c.telemetry_tx,
            "faults_tx": c.faults_tx,
            "nacks_tx": c.nacks_tx,
            "host_lost_frames": c.host_lost_frames,
            "rx_crc_errors": self.link.decoder.stats.crc_errors,
            "tx_dropped_frames": self.link.faults.tx.dropped,
            "tx_corrupted_frames": self.link.faults.tx.corrupted,
            "rx_dropped_chunks": self.link.faults.rx.dropped,
            "rx_corrupted_chunks": self.link.faults.rx.corrupted,
            "tx_dropped_bytes": self.transport.tx_dropped_bytes,
        }

    def execute(self, line: str) -> dict[str, Any]:
        """Run one text command (loop thread) and return its JSON-able answer.

        ``unplug [SECONDS]``, ``replug``, ``drop N [tx|rx]``, ``corrupt N [tx|rx]``,
        ``drop-rate P [tx|rx]``, ``corrupt-rate P [tx|rx]``, ``stats``, ``jitter-reset``,
        ``samples`` (and forget) the (tick, time) of logged telemetry samples, ``quit``; plant
        faults and objects (:meth:`device.emulator.plant.Plant.inject`):
        ``inject F [stroke_pot=stuck|noisy|open|ok] [qb_pot=...] [noise=X] [stalled=0|1]
        [load_offset_n=X]``, ``clear-injected F``, ``cylinder F DIAMETER_MM|none``.
        """
        words = line.split()
        if not words:
            return {"ok": False, "error": "empty command"}
        cmd, args = words[0], words[1:]
        try:
            if cmd == "unplug":
                self.unplug(float(args[0]) if args else None)
            elif cmd == "replug":
                self.replug()
            elif cmd in ("drop", "corrupt", "drop-rate", "corrupt-rate"):
                direction = args[1] if len(args) > 1 else "tx"
                if direction not in ("tx", "rx"):
                    raise ValueError(f"direction {direction!r} is not tx or rx")
                faults: FrameFaults = getattr(self.link.faults, direction)
                if cmd == "drop":
                    faults.drop_next(int(args[0]))
                elif cmd == "corrupt":
                    faults.corrupt_next(int(args[0]))
                elif cmd == "drop-rate":
                    faults.drop_rate = _probability(args[0])
                else:
                    faults.corrupt_rate = _probability(args[0])
            elif cmd == "inject":
                self.link.twin.plant.inject(int(args[0]), **_plant_faults(args[1:]))
            elif cmd == "clear-injected":
                self.link.twin.plant.clear_injected(int(args[0]))
            elif cmd == "cylinder":
                diameter = None if args[1] == "none" else float(args[1])
                self.link.twin.plant.place_cylinder(int(args[0]), diameter)
            elif cmd == "stats":
                return {"ok": True, "stats": self.stats()}
            elif cmd == "jitter-reset":
                self.jitter.clear()
            elif cmd == "samples":
                samples = list(self.link.sample_times)
                self.link.sample_times.clear()
                return {"ok": True, "samples": samples}
            elif cmd == "quit":
                self._stopping = True
            else:
                return {"ok": False, "error": f"unknown command {cmd!r}"}
        except (IndexError, ValueError) as err:
            return {"ok": False, "error": f"{line.strip()!r}: {err}"}
        return {"ok": True}

    # ---------------------------------------------------------------- the loop

    def run(self, duration_s: float | None = None) -> None:
        """Serve until :meth:`stop`, ``quit`` or ``duration_s`` of wall time."""
        clock = self._clock
        period = self.link.period_s
        link = self.link
        if self.freeze_gc:
            # Everything built so far (modules, compiled code, the plant) is long-lived: move
            # it out of the collector's reach, so a full collection during the loop is short.
            gc.freeze()
        self._t0 = clock()
        self._k = 0
        end = None if duration_s is None else self._t0 + duration_s
        self._running = True
        try:
            while not self._stopping:
                target = self._k + min(self.ticks_per_wake, link.ticks_to_telemetry())
                deadline = self._t0 + target * period
                self._serve_until(deadline, target)
                if self._stopping:
                    break
                now = clock()
                late = now - deadline
                if late > self.max_catchup_s:
                    skip = int(late / period)
                    self.skipped_ticks += skip
                    self._t0 += skip * period
                    late -= skip * period
                self.jitter.add(late)
                self._advance_to(target, now)
                self.transport.write(link.take_output())
                self._ready.set()
                if self._replug_at is not None and now >= self._replug_at:
                    self.replug()
                if end is not None and now >= end:
                    break
        finally:
            self._running = False
            self._ready.set()
            self._fail_calls()

    def _advance_to(self, k: int, now: float) -> None:
        """Compute the control periods up to period ``k`` of the schedule (none if there)."""
        link = self.link
        while self._k < k:
            before = link.tick_count
            link.advance(k - self._k, now)  # stops at a telemetry tick; the loop goes on
            self._k += link.tick_count - before

    def close(self) -> None:
        """Release the port and the wake-up pipe (after :meth:`run` returned)."""
        self.transport.close()
        for fd in (self._wake_r, self._wake_w):
            with contextlib.suppress(OSError):
                os.close(fd)

    def _serve_until(self, deadline: float, target: int) -> None:
        """Serve the host (and commands) until ``deadline``, the due time of period
        ``target``. Host bytes and commands are applied after the periods due by their
        arrival (at most up to ``target``) have been computed. A loop already past the
        deadline still polls once: the board's UART receives whatever the control loop is
        doing, so a late loop must not leave the host's heartbeats unread (a false WATCHDOG
        trip)."""
        clock = self._clock
        period = self.link.period_s
        while not self._stopping:
            timeout = max(0.0, deadline - clock())
            fds = [*self.transport.fds(), self._wake_r]
            if self._control_fd is not None:
                fds.append(self._control_fd)
            try:
                readable, _, _ = select.select(fds, [], [], timeout)
            except (OSError, ValueError):
                if timeout == 0.0:
                    return
                continue  # an fd closed by unplug between fds() and select
            if not readable:
                return  # the deadline came (or the poll of a late loop found nothing)
            # The periods that ended before this input came run first, so host bytes and
            # commands act at the period boundary they arrived in (see the module doc).
            now = clock()
            self._advance_to(min(target, int((now - self._t0) / period)), now)
            for fd in readable:
                if fd == self._wake_r:
                    with contextlib.suppress(BlockingIOError):
                        os.read(self._wake_r, 4096)
                    self._run_calls()
                elif fd == self._control_fd:
                    self._read_control()
                else:
                    data, new_host = self.transport.on_readable(fd)
                    if new_host:
                        self.link.reset_connection()
                    if data:
                        self.link.receive(data)
                        self.transport.write(self.link.take_output())
            if timeout == 0.0:
                return  # late: one poll, then the tick

    def _run_calls(self) -> None:
        while True:
            try:
                fn, fut = self._calls.get_nowait()
            except queue.Empty:
                return
            try:
                fut.set_result(fn())
            except Exception as err:  # handed to the caller through the future
                fut.set_exception(err)

    def _fail_calls(self) -> None:
        while True:
            try:
                _, fut = self._calls.get_nowait()
            except queue.Empty:
                return
            fut.set_exception(RuntimeError("emulator loop stopped"))

    def _read_control(self) -> None:
        assert self._control_fd is not None
        try:
            chunk = os.read(self._control_fd, 4096)
        except BlockingIOError:
            return
        if not chunk:  # end of the command stream: keep serving, stop listening
            self._control_fd = None
            return
        self._control_buf += chunk
        while b"\n" in self._control_buf:
            raw, self._control_buf = self._control_buf.split(b"\n", 1)
            line = raw.decode("utf-8", errors="replace")
            if line.strip():
                self._reply(json.dumps(self.execute(line)))


def request_realtime(priority: int = 10) -> bool:
    """Ask for ``SCHED_FIFO`` at ``priority`` for the calling thread; ``False`` if refused.

    The loop sleeps between wake-ups (about 0.3 ms of work per 10 ms for four fingers on
    the 2-core test machine), so a real-time priority only makes its wake-ups punctual on a
    loaded machine; the kernel's real-time
    throttling still bounds it. Needs CAP_SYS_NICE (or root); otherwise the loop runs at
    normal priority with larger jitter.
    """
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (AttributeError, OSError, PermissionError):
        return False
    return True


def _plant_faults(words: list[str]) -> dict[str, Any]:
    """``key=value`` words of the ``inject`` command as keyword arguments."""
    out: dict[str, Any] = {}
    for word in words:
        key, sep, value = word.partition("=")
        if not sep:
            raise ValueError(f"expected key=value, got {word!r}")
        if key in ("stroke_pot", "qb_pot"):
            out[key] = value
        elif key == "stalled":
            out[key] = value not in ("0", "false", "no")
        elif key in ("noise", "load_offset_n"):
            out[key] = float(value)
        else:
            raise ValueError(f"unknown plant fault {key!r}")
    return out


def _probability(text: str) -> float:
    p = float(text)
    if not 0.0 <= p <= 1.0:
        raise ValueError(f"probability {p} outside 0..1")
    return p
