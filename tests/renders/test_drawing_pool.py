"""The DrawingPool a run draws its figures in while it computes (renders/jobs.py)."""
import fcntl
import os
import sys

import pytest

from taichi_shear.renders.jobs import DrawingPool, Job

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                reason="the pool's workers are forked (Linux)")


def _pid(selection, out_dir):
    return [os.getpid(), os.nice(0)]


def _slow_pid(selection, out_dir):
    import time

    time.sleep(0.2)            # long enough that the other worker takes the next job
    return [os.getpid()]


def _raise(selection, out_dir):
    raise ValueError("this figure cannot be drawn")


def _relock(path) -> bool:
    fd = os.open(path, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return True
    except OSError:
        return False
    finally:
        os.close(fd)


def test_the_workers_hold_no_lock_of_the_run(tmp_path):
    """Workers started while the run holds its directory's lock hold no copy of it (they are
    forked from the fork server, a fresh interpreter, not from the run): once the run lets
    go, the directory can be locked again at once, while the workers live on."""
    fd = os.open(tmp_path, os.O_RDONLY)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    pool = DrawingPool(2)
    try:
        # both workers started
        seen = set()
        for attempt in range(20):
            done = pool.run([Job("x", _slow_pid, None, key=("x", attempt, i)) for i in range(4)],
                            tmp_path)
            seen |= {pids[0] for pids, err in done if err is None}
            if len(seen) == 2:
                break
        assert len(seen) == 2 and os.getpid() not in seen
        os.close(fd)
        assert _relock(tmp_path)
        assert all(os.path.exists(f"/proc/{pid}") for pid in seen)    # while they live
    finally:
        pool.close(kill=True)


def test_jobs_run_at_low_priority_and_a_failing_one_is_returned(tmp_path):
    """The workers draw at nice 19 (the engine's threads keep their cores); a job that
    raises comes back as its exception, and the others are drawn; a job given early is
    not drawn again by run (by key)."""
    pool = DrawingPool(2)
    try:
        early = Job("cases", _pid, None, key=("cases", "000"))
        pool.submit(early, tmp_path)
        out = pool.run([Job("cases", _pid, None, key=("cases", "000")),
                        Job("fig2", _raise, None), Job("fig3", _pid, None)], tmp_path)
    finally:
        pool.close()
    (a, ea), (b, eb), (c, ec) = out
    assert ea is None and ec is None and a[1] == 19 and c[1] == 19
    assert b is None and isinstance(eb, ValueError) and "cannot be drawn" in str(eb)
    assert a[0] != os.getpid()


def test_without_a_fork_server_the_jobs_are_drawn_here(tmp_path, monkeypatch, capsys):
    """Where the fork server cannot be started, nothing breaks and nothing is printed: the
    jobs given early and at the end are drawn by `run`, in this process, and a failing one
    still comes back as its exception."""
    import threading

    from taichi_shear.renders import jobs

    raised = []
    monkeypatch.setattr(threading, "excepthook", raised.append)   # a thread's uncaught error

    def no_server(method):
        raise OSError("no fork server here")
    monkeypatch.setattr(jobs.multiprocessing, "get_context", no_server)
    pool = DrawingPool(2, narrow_keys=[(0.5, 1.0, ())])
    try:
        pool.submit(Job("cases", _pid, None, key=("cases", "000")), tmp_path)
        assert pool.has_room()
        out = pool.run([Job("cases", _pid, None, key=("cases", "000")),
                        Job("fig2", _raise, None)], tmp_path)
    finally:
        pool.close(kill=True)
    assert capsys.readouterr().err == "" and raised == []
    (a, ea), (b, eb) = out
    assert ea is None and a[0] == os.getpid()
    assert b is None and isinstance(eb, ValueError)
