"""The session's I/O-free cores on a fake clock: the send window with its retransmit timer, and the
HELLO schedule that keeps the host silent while a board boots through its bootloader."""

import pytest

from rovi.link import messages as m
from rovi.link.handshake import (BOOT_QUIET_S, BOOTLOADER_EXIT_S, HELLO_BURST, NOTHING, SEND, SILENT, TIMEOUT,
                                 Handshake)
from rovi.link.window import FAILED, NOTHING as IDLE, RETRANSMIT, SendWindow, seq_before

RETRY_S = m.HELLO_RETRY_MS / 1000


def run(hs: Handshake, t0: float, t1: float, step: float = 0.01) -> list[float]:
    """Poll from t0 to t1; the times a HELLO went out."""
    sent, t = [], t0
    while t < t1:
        if hs.poll(t) == SEND:
            sent.append(round(t, 3))
        t += step
    return sent


# ---------------------------------------------------------------- handshake

def test_immediate_mode_says_hello_at_once_and_every_retry_period():
    hs = Handshake(wait_for_boot=False)
    assert hs.begin(0.0, deadline=None, after_open=True)
    sent = run(hs, 0.0, 2.0)
    assert len(sent) == 7  # at 0.25, 0.5, ... 1.75 s after the first at 0
    assert all(abs((b - a) - RETRY_S) < 0.02 for a, b in zip(sent, sent[1:]))


def test_wait_mode_is_silent_after_opening_until_the_quiet_period():
    hs = Handshake(wait_for_boot=True)
    assert not hs.begin(0.0, deadline=None, after_open=True)
    assert hs.phase == SILENT
    sent = run(hs, 0.0, BOOT_QUIET_S + 0.05)
    assert sent == [pytest.approx(BOOT_QUIET_S, abs=0.011)]


def test_wait_mode_answers_the_boot_announcement_at_once():
    hs = Handshake(wait_for_boot=True)
    hs.begin(0.0, deadline=None, after_open=True)
    assert run(hs, 0.0, 0.9) == []  # the bootloader's wait: not one byte
    assert hs.heard(0.9)  # the sketch said IDENTIFY
    assert hs.hellos == 1


def test_wait_mode_goes_quiet_after_an_unanswered_burst():
    hs = Handshake(wait_for_boot=True)
    hs.begin(0.0, deadline=None, after_open=True)
    t_first = BOOT_QUIET_S
    sent = run(hs, 0.0, t_first + HELLO_BURST * RETRY_S + BOOTLOADER_EXIT_S + 0.05)
    burst = sent[:HELLO_BURST]
    assert len(burst) == HELLO_BURST and burst[-1] - burst[0] == pytest.approx((HELLO_BURST - 1) * RETRY_S, abs=0.03)
    # Then silence long enough for a bootloader in programming mode to give up, then a new burst.
    assert sent[HELLO_BURST] - burst[-1] >= BOOTLOADER_EXIT_S
    assert hs.silences == 1
    # Still unanswered: the next silence is twice as long (a slower bootloader).
    t = sent[-1]
    later = run(hs, t + 0.01, t + 2 * BOOTLOADER_EXIT_S + 1.0)
    # (the first HELLO of the second burst was the last of `sent`; two more follow, then silence)
    assert later[1] - later[0] < 1 and later[2] - later[1] >= 2 * BOOTLOADER_EXIT_S - 0.02
    assert hs.silences == 2


def test_a_rebooting_mcu_gets_the_long_silence_first():
    hs = Handshake(wait_for_boot=True)
    assert not hs.begin(10.0, deadline=None, rebooting=True)
    assert run(hs, 10.0, 10.0 + BOOTLOADER_EXIT_S - 0.02) == []
    assert hs.heard(12.0)  # unless the sketch announces itself first


def test_rehandshake_on_an_open_port_is_immediate_even_in_wait_mode():
    hs = Handshake(wait_for_boot=True)
    assert hs.begin(0.0, deadline=1.0)


def test_deadline_ends_the_handshake_once():
    hs = Handshake(wait_for_boot=True)
    hs.begin(0.0, deadline=1.0, after_open=True)
    assert run(hs, 0.0, 1.0) == []
    assert hs.poll(1.01) == TIMEOUT
    assert not hs.active and hs.poll(1.02) == NOTHING
    assert not hs.heard(1.03)


# ---------------------------------------------------------------- send window

def fill(win: SendWindow, n: int, now: float, size: int = 10) -> list[int]:
    seqs = []
    for _ in range(n):
        seq = win.next_seq()
        win.sent(seq, "msg", bytes(size), now)
        seqs.append(seq)
    return seqs


def test_seq_before_wraps_modulo_256():
    assert seq_before(255, 0) and seq_before(0, 1) and not seq_before(1, 0) and not seq_before(5, 5)
    assert seq_before(0, 128) and not seq_before(0, 129)


def test_window_bounded_by_frames_and_by_the_mcu_buffer():
    win = SendWindow(window=4, rx_buffer=40)
    fill(win, 3, 0.0, size=10)
    assert win.has_room(10) and not win.has_room(11)
    fill(win, 1, 0.0, size=10)
    assert not win.has_room(1)


def test_cumulative_ack_removes_acked_frames_and_samples_rtt():
    win = SendWindow()
    seqs = fill(win, 3, 0.0)
    assert win.on_ack((seqs[1] + 1) & 0xFF, 0.030) == 2
    assert [p.seq for p in win.pending] == [seqs[2]]
    assert win.rto.srtt == pytest.approx(0.030)


def test_retransmit_after_rto_with_backoff_then_failure():
    win = SendWindow(max_retries=2)
    fill(win, 2, 0.0)
    rto = win.rto.rto
    assert win.timer(rto * 0.9) == IDLE
    assert win.timer(rto + 0.001) == RETRANSMIT and win.rto.rto == pytest.approx(2 * rto)
    assert len(win.retransmit_all(rto + 0.001)) == 2 and win.retransmits == 2
    t = rto + 0.001 + win.rto.rto + 0.001
    assert win.timer(t) == RETRANSMIT
    win.retransmit_all(t)
    assert win.timer(t + win.rto.rto + 0.001) == FAILED


def test_karn_retransmitted_frames_give_no_rtt_sample():
    win = SendWindow()
    fill(win, 1, 0.0)
    win.retransmit_all(0.1)
    win.on_ack(1, 0.15)
    assert win.rto.srtt is None


def test_fast_retransmit_at_most_once_per_half_rto():
    win = SendWindow()
    fill(win, 2, 0.0)
    assert len(win.fast_retransmit(0.001)) == 2
    assert win.fast_retransmit(0.002) == []
    assert len(win.fast_retransmit(0.001 + win.rto.rto)) == 2


def test_rto_is_clamped_to_the_protocol_limits():
    win = SendWindow()
    for _ in range(20):
        win.rto.sample(0.0001)
    assert win.rto.rto == pytest.approx(m.RTO_MIN_MS / 1000)
    for _ in range(10):
        win.rto.backoff()
    assert win.rto.rto == pytest.approx(m.RTO_MAX_MS / 1000)
