"""The pipeline benchmark measures what it says (values are reported, never asserted as speed)."""

from types import SimpleNamespace

from rovi.service import bench


def test_bench_measures_frames_that_reached_the_wire():
    figures = bench.run(SimpleNamespace(frames=1200, seconds=0.5))
    assert figures["frames"] == 1200 and figures["detectors"] == ["color"]
    # the latency is of frames whose motor command was written, and most frames give one
    assert 0.5 * figures["frames"] <= figures["latency_frames"] <= figures["frames"]
    # overhead is each frame's latency minus its detector time, so it can never exceed the latency
    assert 0 <= figures["overhead_ms"] <= figures["latency_p50_ms"] <= figures["latency_p99_ms"]
    assert 0 < figures["detect_ms"] < figures["latency_p99_ms"]
    assert figures["fps"] > 0  # the free-running threads moved frames through
    assert figures["rss_growth_mb"] == round(figures["rss_10k_mb"] - figures["rss_1k_mb"], 2)
