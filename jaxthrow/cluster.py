"""Batches on a Dask cluster (``dask.distributed``), when one machine is not enough.

- ``jaxthrow batch DIR --out OUT --workers N``: a local cluster of ``N`` worker processes, one thread each
  (:func:`local_cluster`); ``--scheduler ADDRESS``: an existing one (:func:`connect`; a ``tcp://host:port``
  address, or a scheduler file as ``dask scheduler --scheduler-file`` and dask-jobqueue write it).
- ``jt.analyze_many(trials, config, client=client)`` (:func:`analyze_many`): the same results as in one process.

A task is one chunk of trials: read (each worker reads the files itself: the trial folder and the output folder
must be on a file system that the workers share), prepared, analysed in one compiled call and, in a batch,
written by the worker into the output folder (:func:`jaxthrow.batch.run_step`: the same atomic writes; the
client skips the trials done before, checks the configuration, and writes ``summary.csv`` at the end). The first
chunk runs alone, until one has analysed a trial: it compiles the programs and writes them into the
compilation cache (:mod:`jaxthrow._cache`), which the workers share, so that the others read them instead of
compiling them again. A worker of a local cluster is given this process's cache folder; workers of an existing
cluster use their own ``JAXTHROW_CACHE_DIR`` (set it to a shared folder).

Failures are per trial: a trial that fails (``FAILED name: why``) is not tried again; a file that a worker cannot
find names the worker and the path. A task whose worker died (killed, out of memory) is rerun on another
worker by the scheduler, at most ``distributed.scheduler.allowed-failures`` times (Dask's default 3), then its
trials fail, naming the cause. One chunk runs at a time in a worker process, whatever its threads
(:data:`_ONE`): two executions at once in one process can deadlock jax 0.10.2's CPU runtime.

Dask is an optional dependency (``pip install 'jaxthrow[cluster]'``); this module imports it only when used.
"""

from __future__ import annotations

import contextlib
import logging
import os
import socket
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import NamedTuple

INSTALL = "pip install 'jaxthrow[cluster]'"
CONNECT_TIMEOUT_S = 10.0  # s: how long connect() tries to reach a scheduler
_ONE = threading.Lock()  # one chunk at a time in a process (module docstring)


def distributed():
    """The ``distributed`` module, or ``ImportError`` saying how to install it."""
    try:
        import distributed
    except ImportError as e:
        raise ImportError(f"a batch on a Dask cluster needs dask.distributed ({e}): {INSTALL}") from None
    return distributed


@contextlib.contextmanager
def local_cluster(workers: int, **kwargs) -> Iterator:
    """A ``Client`` of a local cluster of ``workers`` processes with one thread each, closed on exit; the workers
    use this process's compilation cache folder (or none, as here). ``kwargs``: ``LocalCluster``'s."""
    import jax

    from .rbd import _cache

    if workers < 1:
        raise ValueError(f"workers = {workers}: expected a positive number of worker processes")
    d = distributed()
    folder = jax.config.jax_compilation_cache_dir if jax.config.jax_enable_compilation_cache else None
    env = {_cache.ENV: str(folder) if folder else "off"}
    for k in ("XLA_FLAGS", "EQX_ON_ERROR"):  # the programs' keys (jaxthrow._cache): the same in every worker
        if k in os.environ:
            env[k] = os.environ[k]
    options = {
        "n_workers": workers,
        "threads_per_worker": 1,
        "processes": True,
        "dashboard_address": "127.0.0.1:0",
        "silence_logs": logging.ERROR,  # not the nannies' warnings of a worker restarted, or slow to stop
        "env": env,
        **kwargs,
    }
    with d.LocalCluster(**options) as c, d.Client(c) as client:
        yield client


def connect(address: str, timeout: float | None = None):
    """A ``Client`` (a context manager: ``with connect(...) as client``) of the running scheduler at ``address``
    (``tcp://host:port``, ``host:port``, or the path of a scheduler file). ``ConnectionError`` in one line if it
    cannot be reached within ``timeout`` (default :data:`CONNECT_TIMEOUT_S`) s."""
    d = distributed()
    timeout = CONNECT_TIMEOUT_S if timeout is None else timeout
    where = {"scheduler_file": address} if Path(address).is_file() else {"address": address}
    try:
        return d.Client(**where, timeout=timeout)
    except (OSError, TimeoutError, ValueError) as e:
        why = " ".join(str(e).split()) or type(e).__name__
        raise ConnectionError(
            f"{address}: cannot reach a Dask scheduler there in {timeout:g} s ({why}); is it running "
            "(`dask scheduler`), and is the address right?"
        ) from None


def worker_name() -> str:
    """The Dask worker running this code: its name, address and host (or this process's, outside a worker)."""
    try:
        w = distributed().get_worker()
    except (ImportError, ValueError):
        return f"process {os.getpid()} on {socket.gethostname()}"
    return f"{w.name} ({w.address}, host {socket.gethostname()})"


class Task(NamedTuple):
    """What a worker's batch task did: the ``files`` it did, ``{file: why}`` of those that failed, the ``worker``
    (:func:`worker_name`), its process id and the task's ``seconds`` (wall)."""

    done: list[str]
    failures: dict[str, str]
    worker: str
    pid: int
    seconds: float


def batch_task(paths: Sequence[str], out: str, config, read: Callable, chunk: int, static=None) -> Task:
    """On a worker: one chunk of a batch (:func:`jaxthrow.batch.run_step`; ``static``: the subject's static
    trial), the files that are missing on this machine failed, naming the worker and the path."""
    from .batch import run_step

    t = time.perf_counter()
    with _ONE:
        missing = {
            str(p): f"{p}: no such file on worker {worker_name()} (the workers must share the trial folder)"
            for p in paths
            if not Path(p).is_file()
        }
        done, failures = run_step(
            [Path(p) for p in paths if str(p) not in missing], Path(out), config, read, chunk, static=static
        )
    return Task(done, {**missing, **failures}, worker_name(), os.getpid(), time.perf_counter() - t)


def analyze_task(trials: Sequence, config, chunk: int, static=None):
    """On a worker: stages 1-8 of one chunk of trials, ``(prepared, analyses, failures)`` (``static``: the
    subject's static trial, :func:`jaxthrow.analysis.pipeline.prepare`)."""
    from .analysis.pipeline import prepare_many, run_prepared

    with _ONE:
        prepared, failures = prepare_many(trials, config, static=static)
        analyses = run_prepared(prepared, config, chunk, pad=True) if prepared else []
    return prepared, analyses, failures


def _analyze_part(part: tuple, config, chunk: int):
    """:func:`analyze_task` of one chunk's ``(trials, static)``."""
    trials, static = part
    return analyze_task(trials, config, chunk, static)


def _why(e: BaseException) -> str:
    """A task's exception as a trial's failure."""
    name = type(e).__name__
    if name == "KilledWorker":
        return f"its worker died while running it, {e.args[2] + 1} times (killed, or out of memory?): not tried again"
    return f"{name} on a worker: " + " ".join(str(e).split())


def _tasks(client, fn: Callable, parts: Sequence, args: tuple, done: Callable[[int, object], None]):
    """Run ``fn(part, *args)`` for every part on ``client``'s workers, the first ones one at a time until one
    has analysed a trial (``analysed(result)``: it compiled and filled the shared cache), then all at once;
    ``done(k, result)`` as each part completes (in completion order), the result an exception if it raised."""
    d = distributed()
    k = 0
    while k < len(parts):
        future = client.submit(fn, parts[k], *args, pure=False)
        try:
            result = future.result()
        except Exception as e:  # the chunk's trials fail, the batch goes on
            result = e
        done(k, result)
        k += 1
        if not isinstance(result, Exception) and _analysed(result):
            break
    futures = {client.submit(fn, parts[j], *args, pure=False): j for j in range(k, len(parts))}
    for future in d.as_completed(futures):
        try:
            result = future.result()
        except Exception as e:
            result = e
        done(futures[future], result)
        future.release()


def _analysed(result) -> bool:
    return bool(result.done) if isinstance(result, Task) else bool(result[0])


def run_batch(
    client,
    todo: Sequence[Path],
    out: Path,
    config,
    read: Callable,
    chunk: int,
    progress: Callable[[str, int, int], None] | None = None,
    log: Callable[[str], None] = print,
    static=None,
) -> dict[str, str]:
    """The trial files ``todo`` of a batch into ``out`` on ``client``'s workers, ``chunk`` a task
    (:func:`batch_task`); ``progress("analyze", done, total)`` as tasks complete, ``log`` one line per failed
    trial. Returns ``{file: why}`` of the trials that failed (:func:`jaxthrow.batch.run`)."""
    parts = [[str(p) for p in todo[i : i + chunk]] for i in range(0, len(todo), chunk)]
    failures: dict[str, str] = {}
    n = [0]

    def done(k, result):
        failed = {p: _why(result) for p in parts[k]} if isinstance(result, Exception) else result.failures
        for f, why in failed.items():
            failures[f] = why
            log(f"FAILED {Path(f).name}: {why}")
        n[0] += len(parts[k])
        if progress is not None:
            progress("analyze", n[0], len(todo))

    _tasks(client, batch_task, parts, (str(out), config, read, chunk, static), done)
    return {str(p): failures[str(p)] for p in todo if str(p) in failures}


def analyze_many(
    trials: Sequence,
    config,
    client,
    chunk: int = 8,
    progress: Callable[[str, int, int], None] | None = None,
    *,
    static=None,
):
    """:func:`jaxthrow.pipeline.analyze_many` with each chunk of ``chunk`` trials a task on ``client``'s workers
    (:func:`analyze_task`); the trials are sent to the workers, the results come back (nothing is written).
    The same :class:`jaxthrow.results.Results`, bit for bit, as in one process with the same chunks."""
    from .analysis.pipeline import trial_datasets
    from .analysis.results import Results

    parts = [list(trials[i : i + chunk]) for i in range(0, len(trials), chunk)]
    each = isinstance(static, (list, tuple))  # one static trial per trial: each chunk its own
    statics = [list(static[i : i + chunk]) if each else static for i in range(0, len(trials), chunk)]
    results: dict[int, tuple] = {}
    n = [0]

    def done(k, result):
        if isinstance(result, Exception):
            result = ([], [], {str(t.path): _why(result) for t in parts[k]})
        results[k] = result
        n[0] += len(parts[k])
        if progress is not None:
            progress("analyze", n[0], len(trials))

    # each chunk's trials and static trials once, not in the task graph
    scattered = [client.scatter((p, s), hash=False) for p, s in zip(parts, statics)]
    _tasks(client, _analyze_part, scattered, (config, chunk), done)
    prepared, analyses, failed = [], [], {}
    for k in range(len(parts)):
        p, a, f = results[k]
        prepared += p
        analyses += a
        failed.update(f)
    failures = {str(t.path): failed[str(t.path)] for t in trials if str(t.path) in failed}
    return Results(trial_datasets(prepared, analyses, config), config, failures)
