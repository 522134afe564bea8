"""The pipeline benchmark produces its figures (values are reported, never asserted as speed)."""

from types import SimpleNamespace

from rovi.service import bench


def test_bench_reports_every_figure():
    figures = bench.run(SimpleNamespace(frames=1000, seconds=0.5))
    for key in ("latency_p50_ms", "latency_p99_ms", "overhead_ms", "fps", "rss_1k_mb", "rss_10k_mb"):
        assert isinstance(figures[key], float) and figures[key] >= 0, key
    assert figures["latency_p50_ms"] <= figures["latency_p99_ms"]
    assert figures["frames"] == 1000 and figures["detectors"] == ["color"]
