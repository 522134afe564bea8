"""The web console's sandbox drop-in (systemd/web-console.conf): it really applies, and the unit's
``systemd-analyze security`` exposure stays at or below 2.0 with it."""

import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def exposure(root: Path) -> tuple[float, str]:
    out = subprocess.run(["systemd-analyze", "security", "--offline=true", f"--root={root}", "rovi.service"],
                         capture_output=True, text=True, timeout=60)
    match = re.search(r"Overall exposure level for rovi.service: ([0-9.]+)", out.stdout)
    assert match, out.stdout + out.stderr
    return float(match.group(1)), out.stdout


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze is not installed")
def test_the_web_drop_in_opens_localhost_only_and_keeps_exposure_at_most_2(tmp_path):
    units = tmp_path / "etc/systemd/system"
    units.mkdir(parents=True)
    shutil.copy(ROOT / "systemd/rovi.service", units)
    assert "RuntimeDirectory=rovi" in (units / "rovi.service").read_text()  # where control.sock lives
    base, base_text = exposure(tmp_path)
    assert "✓ PrivateNetwork=" in base_text
    (units / "rovi.service.d").mkdir()
    shutil.copy(ROOT / "systemd/web-console.conf", units / "rovi.service.d")
    widened, text = exposure(tmp_path)
    assert "✗ PrivateNetwork=" in text  # the drop-in is in force...
    assert "only localhost entries" in text  # ...and IP traffic is for localhost alone
    assert base < widened <= 2.0
