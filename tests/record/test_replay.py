"""rovi replay on fixture recordings (tests/record/replay_fixtures.py): diffing, -c, truncation, export, CLI."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import pytest

from mcap.writer import Writer

from rovi.cli import main
from rovi.record import channels
from rovi.record.replay import replay

from .replay_fixtures import config_text, record_run

TICKS = 40


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> tuple[Path, list[dict]]:
    path = tmp_path_factory.mktemp("rec") / "run.mcap"
    return path, record_run(path, TICKS, chunk_size=4 * 1024)  # small chunks: a cut file loses little


def first_turn(bodies: list[dict]) -> int:
    """The first tick whose recorded decision turns the wheels: where a changed heading gain shows first."""
    return next(i for i, b in enumerate(bodies) if any(b["decision"]["motors"]))


def test_own_config_replays_the_same_decisions(recorded, capsys):
    path, bodies = recorded
    assert main(["replay", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["ticks"] == TICKS and out["frames_rerun"] == TICKS
    assert out["differing"] == 0 and out["first_divergence"] is None and not out["diverged"]
    assert out["detections_differ"] == 0
    assert out["speed_x_realtime"] > 0 and out["truncated"] is None
    drove = {b["behaviour"]: b["won_replayed"] for b in out["behaviours"]}
    assert drove == {"sonar_stop": sum(b["decision"]["source"] == "sonar_stop" for b in bodies),
                     "color_track": sum(b["decision"]["source"] == "color_track" for b in bodies)}
    assert all(b["changed"] == 0 for b in out["behaviours"])


def test_changed_gain_diverges_where_the_robot_first_turns(recorded, tmp_path, capsys):
    path, bodies = recorded
    cfg = tmp_path / "stiffer.yaml"
    cfg.write_text(config_text(kp=3.0))
    assert main(["replay", str(path), "-c", str(cfg), "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    turn = first_turn(bodies)
    first = out["first_divergence"]
    assert first["index"] == turn
    assert first["recorded"]["motors"] == bodies[turn]["decision"]["motors"]
    assert abs(first["replayed"]["motors"][0]) > abs(first["recorded"]["motors"][0])  # twice the gain turns harder
    # every tick color_track drove while off-centre differs; sonar_stop's stops at the end do not
    track = [b for b in bodies if b["decision"]["source"] == "color_track" and any(b["decision"]["motors"])]
    assert out["differing"] == len(track)
    summary = {b["behaviour"]: b for b in out["behaviours"]}
    assert summary["color_track"]["changed"] >= len(track) and summary["color_track"]["first"]["index"] == turn
    assert summary["sonar_stop"]["changed"] == 0
    assert out["config"] == str(cfg)


def test_text_report_names_the_first_divergence(recorded, tmp_path, capsys):
    path, bodies = recorded
    cfg = tmp_path / "stiffer.yaml"
    cfg.write_text(config_text(kp=3.0))
    assert main(["replay", str(path), "-c", str(cfg)]) == 1
    text = capsys.readouterr().out
    assert f"(tick {first_turn(bodies)})" in text and "color_track: proposal changed on" in text


def test_truncated_file_replays_up_to_its_last_complete_chunk(recorded, tmp_path, capsys):
    path = tmp_path / "killed.mcap"
    data = recorded[0].read_bytes()
    path.write_bytes(data[: int(len(data) * 0.7)])  # no summary, the last chunk cut: what a SIGKILL leaves
    assert main(["replay", str(path), "--json"]) == 0
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert TICKS * 0.5 <= out["ticks"] < TICKS and out["differing"] == 0
    assert "ends early" in out["truncated"] and "last complete chunk" in out["truncated"]
    assert "warning:" in captured.err and "ends early" in captured.err


def test_frames_without_images_use_the_recorded_detections(tmp_path):
    path = tmp_path / "sparse.mcap"
    bodies = record_run(path, 30, frame_every=2, image_every=3)
    result = replay(str(path), detections="rerun")
    frames = sum(b["frame_seq"] is not None for b in bodies)
    with_image = sum(b["image_recorded"] for b in bodies)
    assert result.frames == frames and result.frames_rerun == with_image
    assert result.frames_recorded_detections == frames - with_image > 0
    assert result.differing == 0


def test_export_writes_frames_video_and_plot(recorded, tmp_path, capsys):
    path, _ = recorded
    out_dir = tmp_path / "export"
    assert main(["replay", str(path), "--export", str(out_dir), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    frames = sorted((out_dir / "frames").glob("*.jpg"))
    assert len(frames) == TICKS == out["export"]["frames"]
    frame = cv2.imread(str(frames[0]))
    assert frame.shape[:2] == (240, 320)
    plot = cv2.imread(out["export"]["plot"])
    assert plot is not None and plot.shape[0] > 600 and plot.shape[1] > 800
    assert (plot < 250).any(axis=2).mean() > 0.02  # lines and labels drawn, not a blank page
    video = out["export"]["video"]
    if video is not None:  # OpenCV's MP4 writer worked here
        cap = cv2.VideoCapture(video)
        assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == TICKS
        cap.release()
    else:
        assert "video_note" in out["export"]


def test_annotated_frame_shows_the_detection(recorded, tmp_path):
    """The exported frame carries the colour detector's own drawing where the raw frame has none."""
    from rovi.record.reader import Recording
    from rovi.record.replay import decode_image

    path, _ = recorded
    out_dir = tmp_path / "export"
    replay(str(path), exporter_factory=lambda dets: __import__("rovi.record.export", fromlist=["Exporter"]).Exporter(
        out_dir, dets, video=False))
    rec = next(iter(Recording(path).ticks()))
    raw = decode_image(rec.image)
    drawn = cv2.imread(str(out_dir / "frames" / "000000.jpg"))
    top = slice(0, raw.shape[0] * 3 // 4)  # above the caption strip: the detector's own marks
    assert (cv2.absdiff(raw[top], drawn[top]).max(axis=2) > 60).sum() > 50
    assert (cv2.absdiff(raw[-8:], drawn[-8:]).max(axis=2) > 60).sum() > 20  # the tick's caption


def test_unreadable_file_exits_1_with_one_line(tmp_path, capsys):
    bad = tmp_path / "notes.mcap"
    bad.write_text("not a recording\n")
    assert main(["replay", str(bad)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not an MCAP file" in err[0]
    assert main(["replay", str(tmp_path / "missing.mcap")]) == 1
    assert "No such file" in capsys.readouterr().err
    assert main(["replay", str(tmp_path)]) == 1
    assert "Is a directory" in capsys.readouterr().err
    foreign = tmp_path / "foreign.mcap"
    with open(foreign, "wb") as f:  # an MCAP file, but not rovi's
        w = Writer(f)
        w.start()
        w.add_message(w.register_channel("/chatter", "json", w.register_schema("x", "jsonschema", b"{}")), 1, b"{}", 1)
        w.finish()
    assert main(["replay", str(foreign)]) == 1
    assert "no /rovi/tick messages" in capsys.readouterr().err


def test_a_damaged_tick_is_one_line_and_exit_1(tmp_path, capsys):
    path = tmp_path / "odd.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("rovi.Tick", channels.SCHEMA_ENCODING, channels.schema_bytes("rovi.Tick"))
        w.add_metadata(channels.META_CONFIG, {channels.CONFIG_YAML: config_text(), channels.CONFIG_PATH: "x.yaml"})
        w.add_message(w.register_channel(channels.TICK, "json", sid), 1, channels.encode({"t": 1.0}), 1)
        w.finish()
    assert main(["replay", str(path)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "tick 0 (t 1.0) cannot be replayed: KeyError" in err[0]


def test_bad_config_is_a_usage_error(recorded, tmp_path, capsys):
    path, _ = recorded
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("pid:\n  heading: {kp: -1}\n")
    assert main(["replay", str(path), "-c", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert f"{cfg}:2" in err and "kp" in err


def test_recorded_detections_skip_the_detectors(recorded, capsys):
    path, _ = recorded
    assert main(["replay", str(path), "--detections", "recorded", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["frames_rerun"] == 0 and out["frames_recorded_detections"] == TICKS and out["differing"] == 0


def test_motor_tolerance_allows_small_differences_of_the_same_decision_only():
    from rovi.record.replay import same_decision

    rec = {"source": "color_track", "motors": [-547, 547, 0, 0], "stop": False}
    near = {"source": "color_track", "motors": [-549, 548, 0, 0], "stop": False}
    assert not same_decision(rec, near) and same_decision(rec, near, 2) and not same_decision(rec, near, 1)
    assert not same_decision(rec, {**near, "source": "avoid"}, 100)  # another behaviour won: never the same
    assert not same_decision(rec, {**near, "stop": True}, 100)


def test_progress_bar_only_on_a_terminal():
    import os

    from rovi.cli.replay import Progress

    master, slave = os.openpty()
    read_end, write_end = os.pipe()
    with os.fdopen(slave, "w") as tty, os.fdopen(write_end, "w") as pipe:
        on_tty, on_pipe = Progress(tty), Progress(pipe)
        for bar in (on_tty, on_pipe):
            bar(0.5, 20)
            bar.done()
    shown = os.read(master, 4096).decode()
    os.close(master)
    with os.fdopen(read_end) as f:
        assert f.read() == ""
    assert "replay [" in shown and "50%" in shown and "20 ticks" in shown


def test_control_gate_and_disabled_behaviours_replay_as_recorded(tmp_path):
    """An e-stop (the control core's gate) and a behaviour disabled for a while are inputs, not config."""
    path = tmp_path / "ctl.mcap"
    bodies = record_run(path, 30, estop=range(5, 9), disabled=range(12, 24))
    assert {bodies[k]["decision"]["source"] for k in range(5, 9)} == {"estop"}
    assert all("color_track" not in {p["behaviour"] for p in bodies[k]["proposals"]} for k in range(12, 24))
    result = replay(str(path))
    assert result.differing == 0, result.first
    gate = next(b for b in result.behaviours if b.name == "control")
    assert gate.changed == 0 and gate.won_replayed == 0  # it proposes as "estop"


def test_split_files_replay_as_one_run(tmp_path, capsys):
    """The second file alone starts the behaviours afresh mid-run; given in order, the run replays whole."""
    first = tmp_path / "run-0001.mcap"
    bodies = record_run(first, 30, split_at=15)
    second = tmp_path / "run-0002.mcap"
    assert main(["replay", str(first), str(second), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["ticks"] == 30 and out["differing"] == 0
    alone = replay(str(second))
    assert alone.ticks == 15
    assert alone.first is not None and alone.first.index == 0  # color_track's PID had no history: another turn
    assert bodies[15]["decision"] == alone.first.recorded
