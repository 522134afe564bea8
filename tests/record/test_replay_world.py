"""rovi replay on a real recording: `rovi world run avoid --record` (the daemon, the emulator, REC's writer)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from rovi.cli import main
from rovi.record.reader import Recording
from rovi.resources import data_path

WORLD_S = 4
EXAMPLES = data_path("examples", "sim/avoid.yaml").parent.parent


def avoid_config(tmp: Path, name: str, extra: str = "") -> Path:
    """examples/sim/avoid.yaml turning at 600 mm, so that the first box (670 mm ahead at the start) is met
    within a second even when a busy machine slows the pipeline; ``extra``: more avoid parameters."""
    text = (EXAMPLES / "sim" / "avoid.yaml").read_text()
    text = text.replace("../worlds/avoid_room.yaml", str((EXAMPLES / "worlds" / "avoid_room.yaml").resolve()))
    text = text.replace("    turn_below_mm: 300\n", "    turn_below_mm: 600\n    clear_mm: 650\n" + extra)
    path = tmp / name
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def avoid_run(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("world")
    config = avoid_config(tmp, "avoid.yaml")
    scenario = tmp / "scenario.yaml"
    scenario.write_text(f"description: avoid, recorded for replay\nworld: {EXAMPLES / 'worlds' / 'avoid_room.yaml'}\n"
                        f"config: {config}\nduration_s: {WORLD_S}\nbackends: [emulator]\n"
                        "criteria:\n  - {metric: collisions, max: 0}\n")
    path = tmp / "avoid.mcap"
    for attempt in range(2):  # a run starved by a busy machine (no frames for seconds) may not reach the box
        run = subprocess.run([sys.executable, "-m", "rovi", "world", "run", str(scenario), "--record", str(path)],
                             capture_output=True, text=True, timeout=120)
        assert path.exists(), run.stderr
        if any(p and p["reason"].startswith("turning") for p in avoid_proposals(path)):
            return path
    pytest.fail(f"avoid never turned in two {WORLD_S} s runs: {run.stdout}")


def avoid_proposals(path: Path) -> list[dict | None]:
    out = []
    for rec in Recording(path).ticks():
        props = {p["behaviour"]: p["proposal"] for p in rec.body["proposals"]}
        out.append(props.get("avoid"))
    return out


def test_scenario_recording_replays_with_no_divergence(avoid_run, capsys):
    assert main(["replay", str(avoid_run), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["ticks"] > 10 * WORLD_S  # tick_hz 50; fewer when the machine is busy
    assert out["differing"] == 0 and out["truncated"] is None
    assert out["config"].startswith("recorded (") and out["config"].endswith("avoid.yaml)")
    avoid = next(b for b in out["behaviours"] if b["behaviour"] == "avoid")
    assert avoid["changed"] == 0 and avoid["won_replayed"] == avoid["won_recorded"] > 20
    assert out["speed_x_realtime"] > 1.0


def test_changed_turn_speed_diverges_from_the_first_turn(avoid_run, tmp_path, capsys):
    proposals = avoid_proposals(avoid_run)
    first_turn = next(i for i, p in enumerate(proposals) if p and p["reason"].startswith("turning"))
    cfg = avoid_config(tmp_path, "faster_turns.yaml", "    turn_speed: 0.6\n")
    assert main(["replay", str(avoid_run), "-c", str(cfg), "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    avoid = next(b for b in out["behaviours"] if b["behaviour"] == "avoid")
    assert avoid["first"]["index"] == first_turn  # nothing changes while it only drives forward
    # the decision follows once the turn rate outgrows the arbiter's acceleration ramp (8 rad/s^2)
    assert first_turn <= out["first_divergence"]["index"] <= first_turn + 25
    turned = out["first_divergence"]
    assert abs(turned["replayed"]["twist"]["omega"]) > abs(turned["recorded"]["twist"]["omega"])


def test_killed_recording_replays_to_its_last_chunk(avoid_run, tmp_path, capsys):
    cut = tmp_path / "cut.mcap"
    data = avoid_run.read_bytes()
    cut.write_bytes(data[: len(data) * 2 // 3])
    total = sum(1 for _ in Recording(avoid_run).ticks())
    assert main(["replay", str(cut), "--json"]) == 0
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert 0 < out["ticks"] < total and out["differing"] == 0
    assert "last complete chunk" in out["truncated"] and "warning:" in captured.err


def test_every_recorded_image_finds_its_tick(avoid_run, tmp_path, capsys):
    """REC's writer and replay's reader agree on the pairing: each image is re-run and exported with its tick."""
    from rovi.record import channels

    images = sum(1 for _ in Recording(avoid_run).messages((channels.IMAGE,)))
    flagged = sum(1 for r in Recording(avoid_run).ticks() if r.body["image_recorded"])
    assert images > 5 and flagged == images
    out_dir = tmp_path / "export"
    assert main(["replay", str(avoid_run), "--detections", "rerun", "--export", str(out_dir), "--no-video",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["frames_rerun"] == images and out["export"]["frames"] == images
    assert len(list((out_dir / "frames").glob("*.jpg"))) == images


def test_reader_gives_the_link_traffic(avoid_run):
    """Commands sent, their acks and the telemetry received come back in file order."""
    link = list(Recording(avoid_run).link())
    sent = [r for r in link if r.topic == "/rovi/link/tx" and r.body["type"] == "SET_MOTORS"]
    acked = {r.body["seq"] for r in link if r.topic == "/rovi/link/ack" and r.body["result"] == "ok"}
    assert len(sent) > 20 and {r.body["seq"] for r in sent} <= acked | {sent[-1].body["seq"]}
    assert {"ENCODERS", "SONAR"} <= {r.body["type"] for r in link if r.topic == "/rovi/link/rx"}


@pytest.fixture(scope="module")
def color_run(tmp_path_factory) -> Path:
    """color_track recorded with every frame at JPEG quality 95: the detectors re-run on what was recorded."""
    tmp = tmp_path_factory.mktemp("color")
    text = (EXAMPLES / "sim" / "color_track.yaml").read_text()
    config = tmp / "color_track.yaml"
    config.write_text(text.replace("../worlds/", f"{EXAMPLES / 'worlds'}/")
                      + "\nrecord:\n  image_fps: 240\n  jpeg_quality: 95\n")
    scenario = tmp / "scenario.yaml"
    scenario.write_text(f"description: color_track, every frame recorded\nworld: {EXAMPLES / 'worlds' / 'ball_still.yaml'}\n"
                        f"config: {config}\nduration_s: 3\nbackends: [emulator]\n"
                        "criteria:\n  - {metric: collisions, max: 0}\n")
    path = tmp / "color.mcap"
    for attempt in range(2):  # a busy machine can starve the renderer for seconds: then run again once
        run = subprocess.run([sys.executable, "-m", "rovi", "world", "run", str(scenario), "--record", str(path)],
                             capture_output=True, text=True, timeout=120)
        assert path.exists(), run.stderr
        if sum(1 for r in Recording(path).ticks(images=False) if r.body["image_recorded"]) > 20:
            return path
    pytest.fail(f"fewer than 20 frames in two 3 s runs: {run.stdout}")


def test_jpeg_frames_rerun_to_within_a_few_ticks_per_second(color_run, capsys):
    assert main(["replay", str(color_run), "--motor-tolerance", "5", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["detections"] == "rerun" and out["frames_rerun"] == out["frames"] > 20
    track = next(b for b in out["behaviours"] if b["behaviour"] == "color_track")
    assert track["won_recorded"] == track["won_replayed"] > 20  # the ball is found on every re-run frame it was live
    assert out["motor_diff_max"] <= 5
