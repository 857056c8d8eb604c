"""The worker processes of a batch (studies/worker_pool.py): a dead worker is found while a
chunk is awaited, and a pool whose reader is stuck on a dead worker's half-sent result still
ends (the process could not exit otherwise)."""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from types import SimpleNamespace

import pytest

from tetherdrag_cli.studies.worker_pool import end_workers, require_workers


def _sleep(seconds: float) -> float:
    time.sleep(seconds)
    return seconds


def test_a_killed_worker_is_found_while_waiting() -> None:
    """A real pool of one forked worker: killed, ``require_workers`` raises BrokenProcessPool
    (what the batch turns into its one-line WorkerDied), and the pool ends at once."""
    pool = ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("fork"))
    try:
        pool.submit(_sleep, 0.0).result(timeout=30)  # the worker is up
        require_workers(pool)  # alive: nothing said
        (pid,) = list(pool._processes)
        os.kill(pid, signal.SIGKILL)
        deadline = time.monotonic() + 10
        while pool._processes and all(p.exitcode is None for p in pool._processes.values()):
            assert time.monotonic() < deadline
            time.sleep(0.01)
        if pool._processes:  # the pool's own thread may have seen to it first (then it is broken)
            with pytest.raises(BrokenProcessPool):
                require_workers(pool)
    finally:
        started = time.monotonic()
        end_workers(pool)
        assert time.monotonic() - started < 5


def test_a_reader_stuck_on_a_half_sent_result_is_released() -> None:
    """The pool's thread blocked reading a pipe no writer will finish (a worker died while
    sending its result): ``end_workers`` closes this process's write end, the read ends, the
    thread stops, and the pool ends within seconds."""
    reader, writer = multiprocessing.Pipe(duplex=False)
    ended = threading.Event()

    def stuck() -> None:
        try:
            reader.recv()
        except EOFError:
            ended.set()

    thread = threading.Thread(target=stuck, daemon=True)
    thread.start()
    pool = SimpleNamespace(
        _processes={},
        _call_queue=None,
        _executor_manager_thread=thread,
        _result_queue=SimpleNamespace(_writer=writer),
        shutdown=lambda **_: None,
    )
    started = time.monotonic()
    end_workers(pool)  # type: ignore[arg-type]
    assert ended.is_set() and not thread.is_alive()
    assert time.monotonic() - started < 5
    require_workers(pool)  # type: ignore[arg-type]  # no processes: nothing to say
