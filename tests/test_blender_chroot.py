""".ci/blender_chroot.sh: it says why when it cannot run (exit 77), and it leaves no
mount behind whatever the command does (fails, or is killed).

The mount tests need a chroot (LOCOSTYLE_CHROOTS=trixie,sid, root, debootstrap)."""
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / ".ci" / "blender_chroot.sh"
SUITES = [s for s in os.environ.get("LOCOSTYLE_CHROOTS", "").replace(",", " ").split() if s]
CACHE = Path(os.environ.get("LOCOSTYLE_CHROOT_CACHE", "/var/cache/locostyle/chroots"))



def _default_sigint():
    """In the child, SIGINT back to its default: a test run started in the background (a
    shell without job control, nohup) hands its children SIGINT ignored, and a shell
    cannot undo that; a user's Ctrl-C in a terminal is what these tests stand for."""
    import signal
    signal.signal(signal.SIGINT, signal.SIG_DFL)

def _mounts_under(path: Path) -> list[str]:
    with open("/proc/self/mounts") as f:
        return [line.split()[1] for line in f if line.split()[1].startswith(str(path) + "/")]


def _run(*args, env=None, **kwargs):
    kwargs.setdefault("preexec_fn", _default_sigint)
    return subprocess.run(["bash", str(SCRIPT), *args], capture_output=True, text=True, env=env, timeout=600,
                          **kwargs)


def test_unknown_suite_is_refused_with_status_77():
    proc = _run("bookworm-backports", "test")
    assert proc.returncode == 77 and "unknown suite 'bookworm-backports'" in proc.stderr, proc.stderr


def test_without_debootstrap_it_says_so():
    if os.geteuid() != 0:
        pytest.skip("run as root to reach the debootstrap check")
    env = dict(os.environ, PATH="/usr/bin:/bin")  # debootstrap lives in /usr/sbin
    if shutil.which("debootstrap", path=env["PATH"]):
        pytest.skip("debootstrap is on the reduced PATH too")
    proc = _run("trixie", "prepare", env=env)
    assert proc.returncode == 77 and "debootstrap is not installed" in proc.stderr, proc.stderr


def test_as_a_normal_user_it_says_root_is_needed():
    if os.geteuid() != 0:
        proc = _run("trixie", "prepare")
    elif shutil.which("setpriv"):
        proc = subprocess.run(["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups", "bash", str(SCRIPT),
                               "trixie", "prepare"], capture_output=True, text=True, timeout=60)
    else:
        pytest.skip("no setpriv to drop root")
    assert proc.returncode == 77 and "chroots need root" in proc.stderr, proc.stderr


def _need_chroot():
    if os.geteuid() != 0 or not SUITES:
        pytest.skip("needs a chroot: LOCOSTYLE_CHROOTS=trixie,sid as root with debootstrap (.ci/run sets it)")
    return SUITES[0]


def test_a_failing_command_leaves_no_mount():
    suite = _need_chroot()
    proc = _run(suite, "run", "/bin/bash", "-c", "test -d /proc/self && test -e /dev/null && exit 3")
    assert proc.returncode == 3, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert _mounts_under(CACHE / suite) == []


def test_a_killed_run_leaves_no_mount():
    suite = _need_chroot()
    proc = subprocess.Popen(["bash", str(SCRIPT), suite, "run", "/bin/bash", "-c", "echo started; sleep 60"],
                            preexec_fn=_default_sigint,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert "started" in proc.stdout.readline() or "started" in proc.stdout.readline()
        assert _mounts_under(CACHE / suite), "the command ran without its mounts"
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    deadline = time.time() + 10
    while _mounts_under(CACHE / suite) and time.time() < deadline:
        time.sleep(0.2)
    assert _mounts_under(CACHE / suite) == []


def test_commands_inside_can_be_interrupted():
    """Ctrl-C reaches a command inside: it does not start with SIGINT ignored (what a
    background job of a shell without job control gets, and passes on to all it runs)."""
    suite = _need_chroot()
    proc = _run(suite, "run", "/bin/bash", "-c", "grep SigIgn /proc/self/status")
    assert proc.returncode == 0, proc.stderr[-2000:]
    ignored = int(proc.stdout.split()[-1], 16)
    assert not ignored & (1 << (signal.SIGINT - 1)), f"SIGINT ignored inside (mask {ignored:#x})"


def test_mounts_left_by_a_kill_9_are_cleared_by_the_next_run():
    """kill -9 gives the trap no chance: the next run unmounts the leftovers (and so never
    deletes through a bind mount)."""
    suite = _need_chroot()
    proc = subprocess.Popen(["bash", str(SCRIPT), suite, "run", "/bin/bash", "-c", "echo started $$; exec sleep 60"],
                            preexec_fn=_default_sigint,
                            stdout=subprocess.PIPE, text=True)
    leftover = None
    try:
        line = proc.stdout.readline()
        assert line.startswith("started "), line
        leftover = int(line.split()[1])  # the command (a chroot shares the host's process ids)
        proc.kill()
        proc.wait(timeout=30)
        assert _mounts_under(CACHE / suite), "kill -9 left nothing to clear (the test proves nothing)"
    finally:
        if proc.poll() is None:
            proc.kill()
        if leftover:
            os.kill(leftover, signal.SIGKILL)  # the command itself, in its own process group
    after = _run(suite, "run", "/bin/true")
    assert after.returncode == 0 and "left by an interrupted run" in after.stderr, after.stderr[-2000:]
    assert _mounts_under(CACHE / suite) == []
