"""Per-channel EMG quality reaches the session's viewers over the WebSocket stream.

An EMG-mirrored session replays the synthetic forearm's recording with electrode 2 dead
(constant) and electrode 5 saturated (on the rail): both unused by the calibration, so the
exercise runs; the viewer gets ``emg_quality`` reports about twice a second of session time,
naming channel 2 flat and channel 5 saturated, and no other channel.
"""

from __future__ import annotations

import numpy as np

from device.emg.recording import RecordingWriter
from device.emg.stream import EmgChunk
from tests.app.test_emg_sources_service import _n, exercise_signal, service

DEAD, SATURATED = 2, 5  # not among the calibration's selected channels (0, 1, 3, 4, 6, 7)


def test_a_dead_and_a_saturated_channel_show_up_in_the_live_stream(tmp_path):
    x = exercise_signal()
    x[:, DEAD] = 0.0
    x[:, SATURATED] = np.clip(50.0 * x[:, SATURATED] + 60.0, -128.0, 127.0)
    path = tmp_path / "faulty.exoemg"
    writer = RecordingWriter(path, channels=8, nominal_rate_hz=200.0, source={"test": "faulty"})
    stamps = np.arange(len(x)) / 200.0
    for i in range(0, len(x), 20):
        writer.emg(EmgChunk(x[i : i + 20], stamps[i : i + 20], 8, 200.0))
    writer.close()
    with service(tmp_path, f"replay:{path}") as svc:
        sid = svc.session(svc.device(f"sim://emg-quality-{next(_n)}?rate=4"))
        token = svc.h["Authorization"].split()[1]
        with svc.client.websocket_connect(f"{svc.base}/sessions/{sid}/stream") as ws:
            ws.send_json({"token": token})
            assert ws.receive_json()["type"] == "hello"
            r = svc.start(sid)
            assert r.status_code == 200, r.text
            reports, telemetry = [], 0
            while len(reports) < 8:
                msg = ws.receive_json()
                if msg["type"] == "emg_quality":
                    reports.append(msg)
                elif msg["type"] == "telemetry":
                    telemetry += 1
        svc.wait_end(sid)
    assert telemetry > 5 * len(reports)  # a low-rate side channel of the telemetry stream
    emg_t = [m["source_t_s"] for m in reports]  # EMG time (the source's stamps)
    assert 0.4 < (emg_t[-1] - emg_t[0]) / (len(emg_t) - 1) < 0.6, emg_t  # 2 Hz of it
    # in session time too, but a loaded machine delays the runner, whose step then takes
    # the EMG that piled up in one go: only the order is certain there
    session_t = [m["t_s"] for m in reports]
    assert session_t == sorted(session_t), session_t
    for m in reports:
        flags = {c["channel"]: c["flags"] for c in m["channels"]}
        assert flags[DEAD] == ["flat"] and flags[SATURATED] == ["saturated"], flags
        assert all(flags[k] == [] for k in range(8) if k not in (DEAD, SATURATED)), flags
        assert m["channels"][DEAD]["rms"] == 0.0 and m["channels"][SATURATED]["ok"] is False
