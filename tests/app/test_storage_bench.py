"""``bench/service.py``'s storage measurement runs on the service's own write path."""

from __future__ import annotations

import importlib.util
from pathlib import Path

BENCH = Path(__file__).resolve().parents[2] / "bench" / "service.py"


def test_the_storage_figure_is_measured_through_the_recorder_and_writer(tmp_path: Path):
    spec = importlib.util.spec_from_file_location("bench_service", BENCH)
    assert spec is not None and spec.loader is not None
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    out = bench.measure_storage(str(tmp_path), minutes=0.5)  # 600 samples, 60 chunks
    assert out["chunks"] == 60 and out["failures"] == 0
    assert 1 <= out["transactions"] <= 60
    assert out["payload_bytes"] > 0 and out["file_bytes"] >= out["payload_bytes"] / 2
