"""Supervised children are always stopped, and a child that never gets ready is reported."""

import os
import sys
import textwrap

import pytest

from mintraj.supervise import Child, ChildError, supervised

pytestmark = pytest.mark.offline

SLEEPER = textwrap.dedent("""
    import signal, sys, time
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # a stubborn child: SIGTERM is needed
    print("child: ready", file=sys.stderr, flush=True)
    time.sleep(60)
""")


def _gone(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def test_children_are_stopped_when_the_block_raises():
    child = Child("sleeper", [sys.executable, "-c", SLEEPER])
    with pytest.raises(RuntimeError, match="boom"), supervised(child):
        child.wait_ready("child: ready", timeout_s=20)
        raise RuntimeError("boom")
    assert not child.alive
    assert _gone(child.proc.pid)


def test_a_child_that_dies_before_ready_says_so_with_its_last_words():
    child = Child("crasher", [sys.executable, "-c",
                              "import sys; print('bad flag --x', file=sys.stderr); sys.exit(2)"])
    with pytest.raises(ChildError, match=r"exited with code 2.*bad flag"), supervised(child):
        child.wait_ready("ready", timeout_s=20)


def test_a_child_that_never_gets_ready_times_out_naming_the_marker():
    child = Child("mute", [sys.executable, "-c", "import time; time.sleep(30)"])
    with pytest.raises(ChildError, match="printed no 'sitl: ready'"), supervised(child):
        child.wait_ready("sitl: ready", timeout_s=0.5)
    assert not child.alive


def test_a_child_started_dying_with_its_parent_dies_when_the_parent_is_sigkilled(tmp_path):
    import signal
    import subprocess
    import time

    pid_file = tmp_path / "grandchild.pid"
    parent = textwrap.dedent(f"""
        import sys, time
        from mintraj.supervise import dying_with_parent
        import subprocess
        child = subprocess.Popen(dying_with_parent([sys.executable, "-c",
                                 "import time; time.sleep(60)"]))
        open({str(pid_file)!r}, "w").write(str(child.pid))
        time.sleep(60)
    """)
    proc = subprocess.Popen([sys.executable, "-c", parent])
    end = time.monotonic() + 20
    while not (pid_file.exists() and pid_file.read_text()) and time.monotonic() < end:
        time.sleep(0.05)
    grandchild = int(pid_file.read_text())
    time.sleep(0.3)  # the trampoline has exec'd the sleeper by now
    assert not _gone(grandchild)
    proc.send_signal(signal.SIGKILL)
    proc.wait(5)
    end = time.monotonic() + 5
    while not _gone(grandchild) and time.monotonic() < end:
        time.sleep(0.05)
    assert _gone(grandchild), "the grandchild outlived its SIGKILLed parent"
