"""``--link PATH`` (rovi emulate, the simavr harness) never deletes what it did not make."""

import json
import os
import shutil
import subprocess
import sys

import pytest

ROVI = [sys.executable, "-m", "rovi"]


def _harness_argv(link):
    from rovi.link import simavr

    if shutil.which("avr-gcc") is None or not os.path.isdir("/usr/include/simavr"):
        pytest.skip("no avr-gcc or simavr headers (tools/install-deps.sh installs them)")
    paths = simavr.ensure_built()  # with the toolchain, a build failure is a failure, not a skip
    return simavr.harness_argv(paths, json_line=True, link=str(link))


def _emulate_argv(link):
    return ROVI + ["emulate", "--json", "--link", str(link)]


def _refused(argv_for, link, capfd):
    """returncode and stderr: the emulator refuses in-process, before it starts; the harness is its own program."""
    if argv_for is _emulate_argv:
        from concurrent.futures import ThreadPoolExecutor

        from rovi.cli import main

        # In a worker thread: were the refusal gone, the emulator would start and could not install its
        # signal handlers there (ValueError), so a regression fails here instead of hanging the test.
        with ThreadPoolExecutor(1) as pool:
            code = pool.submit(main, ["emulate", "--json", "--link", str(link)]).result(timeout=20)
        return code, capfd.readouterr().err
    result = subprocess.run(argv_for(link), capture_output=True, text=True, timeout=30, stdin=subprocess.DEVNULL)
    return result.returncode, result.stderr


@pytest.mark.parametrize("argv_for", [_emulate_argv, _harness_argv], ids=["emulate", "simavr"])
def test_regular_file_at_link_path_is_refused_and_kept(tmp_path, argv_for, capfd):
    victim = tmp_path / "precious.txt"
    victim.write_text("keep me")
    code, err = _refused(argv_for, victim, capfd)
    assert code == 2, err
    assert victim.read_text() == "keep me" and not victim.is_symlink()
    assert len(err.strip().splitlines()) == 1 and "not replacing" in err


@pytest.mark.parametrize("argv_for", [_emulate_argv, _harness_argv], ids=["emulate", "simavr"])
def test_someone_elses_symlink_is_refused_and_kept(tmp_path, argv_for, capfd):
    link = tmp_path / "port"
    link.symlink_to(tmp_path / "elsewhere")
    code, err = _refused(argv_for, link, capfd)
    assert code == 2, err
    assert os.readlink(link) == str(tmp_path / "elsewhere")


@pytest.mark.parametrize("argv_for", [_emulate_argv, _harness_argv], ids=["emulate", "simavr"])
def test_stale_pty_symlink_is_replaced_and_removed_on_exit(tmp_path, argv_for):
    link = tmp_path / "port"
    link.symlink_to("/dev/pts/999")  # what an earlier, killed run leaves behind
    proc = subprocess.Popen(argv_for(link), stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        first = json.loads(proc.stdout.readline())
        assert os.readlink(link) == first["pty"]
        proc.stdin.write('{"cmd": "quit"}\n')
        proc.stdin.flush()
        assert proc.wait(timeout=10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=5)
    assert not os.path.lexists(link)


def test_link_in_missing_folder_is_one_line_exit_two(tmp_path, capfd):
    code, err = _refused(_emulate_argv, tmp_path / "no" / "x", capfd)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "does not exist" in err
