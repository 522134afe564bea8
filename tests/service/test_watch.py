"""The watchdog verdict, on a made-up clock."""

from rovi.service.watch import ProgressWatch


def test_pings_only_while_ticking_and_framing():
    w = ProgressWatch(pipeline_stall_s=0.5, capture_stall_s=2.0, now=0.0)
    assert w.check(0.1, ticks=1, frames=1, camera_ok=True).alive
    assert not w.check(0.2, ticks=1, frames=1, camera_ok=True).alive  # no tick since the last check
    v = w.check(0.8, ticks=1, frames=1, camera_ok=True)
    assert not v.alive and v.events == ["pipeline_stalled"]
    v = w.check(0.9, ticks=2, frames=2, camera_ok=True)
    assert v.alive and v.events == ["pipeline_resumed"]


def test_a_lost_camera_being_reopened_keeps_the_watchdog_happy():
    w = ProgressWatch(0.5, 2.0, 0.0)
    for i in range(1, 20):
        assert w.check(i * 0.5, ticks=i, frames=1, camera_ok=False).alive


def test_a_silent_camera_that_claims_to_work_is_a_stall_until_a_frame_arrives():
    w = ProgressWatch(0.5, 2.0, 0.0)
    w.check(0.1, 1, 1, True)
    v = w.check(2.5, 2, 1, True)
    assert not v.alive and v.events == ["camera_stalled"]
    assert not w.check(3.0, 3, 1, False).alive  # marked lost by the daemon: still stalled
    v = w.check(3.5, 4, 2, True)
    assert v.alive and v.events == ["camera_resumed"]
