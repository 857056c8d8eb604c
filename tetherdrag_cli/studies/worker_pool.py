"""The worker processes of a batch (``ProcessPoolExecutor``): whether they are alive, and their
end when a run stops early. Apart from :mod:`.batch` because they lean on the pool's internals
(looked up softly, as ``getattr`` with a default)."""

from __future__ import annotations

from concurrent.futures import Executor


def require_workers(pool: Executor) -> None:
    """Raise ``BrokenProcessPool`` when a worker process of ``pool`` has ended.

    ``ProcessPoolExecutor`` finds a dead worker itself, except when it died while sending its
    result: the pool's reader then waits for the rest of the message and never marks the pool
    broken, and a run would wait for that chunk for ever (a worker killed, 1 run in 30 of a test
    with 2 workers). A worker never ends before the pool is shut down, so an ended one is dead.
    """
    processes = getattr(pool, "_processes", None)
    if not processes:
        return
    try:
        ended = any(process.exitcode is not None for process in list(processes.values()))
    except RuntimeError:  # the pool's own thread changed the dict: it has seen to it
        return
    if ended:
        from concurrent.futures.process import BrokenProcessPool

        raise BrokenProcessPool("a worker process ended")


def end_workers(pool: Executor) -> None:
    """Stop a pool at once: cancel what is queued and terminate worker processes; if the pool's
    thread is stuck reading a dead worker's half-sent result, close this process's end of the
    results pipe so that it reads the end of the file and stops (else the process could not exit:
    Python waits for that thread)."""
    processes = dict(getattr(pool, "_processes", None) or {})
    # The queue's feeder thread may be blocked on a pipe no worker will read again: do not
    # wait for it, at shutdown or at exit (ProcessPoolExecutor's internals, looked up softly).
    call_queue = getattr(pool, "_call_queue", None)
    if call_queue is not None:
        call_queue.cancel_join_thread()
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes.values():
        try:
            process.terminate()
        except (OSError, AttributeError):  # pragma: no cover - already gone
            pass
    for process in processes.values():
        process.join(timeout=1.0)
    thread = getattr(pool, "_executor_manager_thread", None)
    if thread is not None and thread.is_alive():
        thread.join(timeout=1.0)
        results = getattr(pool, "_result_queue", None)
        if thread.is_alive() and results is not None:
            try:
                results._writer.close()  # the last end a writer held: the reader sees EOF
            except (OSError, AttributeError):  # pragma: no cover - already closed
                pass
            thread.join(timeout=1.0)
