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


def test_a_camera_lost_longer_than_gone_s_stops_the_pings_until_it_delivers_again():
    w = ProgressWatch(0.5, 2.0, 0.0, gone_s=3.0)
    assert w.check(0.5, 1, 1, True).alive
    verdicts = [w.check(0.5 + i * 0.5, 1 + i, 1, False) for i in range(1, 10)]  # lost from t = 1.0 to 5.0
    assert [v.alive for v in verdicts] == [True] * 7 + [False] * 2  # more than 3 s after it was first seen lost
    assert verdicts[7].events == ["camera_gone"] and verdicts[8].events == []
    back = w.check(5.5, 11, 2, True)
    assert back.alive and back.events == ["camera_resumed"]


def test_gone_s_zero_never_gives_up_on_a_lost_camera():
    w = ProgressWatch(0.5, 2.0, 0.0, gone_s=0.0)
    assert all(w.check(i * 0.5, i, 1, False).alive for i in range(1, 400))
