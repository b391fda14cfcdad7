"""Batches on a Dask cluster (issue 16): a 2-worker local cluster, one thread each, on two bundled pitches (chunk
1), one of its workers killed in the middle of the batch; the results bit-identical to a batch in this process; a
file missing on the workers names the worker and the path; the Python API; the CLI's --workers and --scheduler;
an unreachable scheduler and a missing Dask are one line, exit 2."""

import contextlib
import dataclasses
import io
import os
import shutil
import signal
import socket
import sys
import threading
import time

import numpy as np
import pytest

import jaxthrow as jt
from jaxthrow import batch, cluster
from jaxthrow.analysis import pipeline
from jaxthrow.analysis.config import Config
from jaxthrow.analysis.results import load
from jaxthrow.cli import main, read_trial
from jaxthrow.io import bundled_trials, read_c3d
from jaxthrow.rbd import _cache

distributed = pytest.importorskip("distributed")


def _run(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue()


def _read(path):
    return read_trial(path)


def _same(a, b):
    """The data variables of two datasets equal bit for bit (NaN where NaN), and their attributes equal."""
    equal = [np.array_equal(a[k].values, b[k].values, equal_nan=a[k].dtype.kind == "f") for k in a.data_vars]
    return (
        all(equal)
        and a.attrs.keys() == b.attrs.keys()
        and all(np.array_equal(a.attrs[k], b.attrs[k]) for k in a.attrs)
    )


@pytest.fixture(scope="module")
def pitches(tmp_path_factory):
    """Two bundled pitches in a folder, and their batch in this process (chunk 1): it compiles, or reads the
    suite's compilation cache, and fills it for the workers."""
    root = tmp_path_factory.mktemp("cluster")
    folder = root / "in"
    folder.mkdir()
    for p in bundled_trials()[:2]:
        shutil.copy(p, folder)
    files = sorted(folder.iterdir())
    local, _ = batch.run(files, root / "local", Config(), _read, chunk=1, log=lambda line: None)
    assert not local.failures
    return root, files


@pytest.fixture(scope="module")
def client():
    with cluster.local_cluster(2) as c:
        yield c


@pytest.mark.slow  # ~50 s: a 2-worker cluster, each worker compiling, one killed
def test_a_killed_worker_and_a_file_missing_on_the_workers(pitches, client, tmp_path):
    root, files = pitches
    gone = root / "in" / "zz_gone.c3d"  # listed, but no worker can find it
    out = tmp_path / "out"
    events, lines, killed = [], [], []
    warm = threading.Event()

    def progress(stage, n, total):
        events.append((stage, n, total))
        warm.set()  # the first chunk has run alone: the others are submitted now

    def kill():
        """SIGKILL the worker processing a trial once the first chunk is done (its nanny starts another)."""
        warm.wait(600)
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            busy = {w: keys for w, keys in client.processing().items() if keys}
            for w in busy:
                pid = client.run(os.getpid, workers=[w])[w]
                if client.processing().get(w):  # still running it
                    killed.append(pid)
                    os.kill(pid, signal.SIGKILL)
                    return
            time.sleep(0.02)

    pids = set(client.run(os.getpid).values())
    killer = threading.Thread(target=kill)
    killer.start()
    results, skipped = batch.run(
        files + [gone], out, Config(), _read, chunk=1, progress=progress, log=lines.append, client=client
    )
    killer.join()
    assert killed and killed[0] in pids, "no worker was killed in the middle of a task"
    assert skipped == 0 and [e[1] for e in events] == [1, 2, 3] and events[-1] == ("analyze", 3, 3)
    assert list(results.failures) == [str(gone)]
    assert len(lines) == 1 and lines[0].startswith(f"FAILED zz_gone.c3d: {gone}: no such file on worker ")
    assert "tcp://127.0.0.1:" in lines[0] and socket.gethostname() in lines[0]
    for f in files:  # bit-identical to the batch in this process
        assert _same(load(root / "local" / "trials" / f.name)[0], load(batch.trial_folder(out, f))[0]), f.name
    assert (out / "summary.csv").read_text() == (root / "local" / "summary.csv").read_text()

    # the CLI on the same cluster (--scheduler): the trials done are skipped, the missing one tried again
    gone.write_bytes(b"")  # now there, and unreadable: a failure of that trial, exit 1
    address = client.scheduler.address
    rc, stdout, err = _run(
        ["batch", root / "in", "--out", out, "--chunk", "1", "--no-figures", "--scheduler", address]
    )
    assert rc == 1, err
    assert "2 of 3 trials were done before" in stdout and "FAILED zz_gone.c3d: " in err
    gone.unlink()
    rc, stdout, err = _run(
        ["batch", root / "in", "--out", out, "--no-figures", "--chunk", "1", "--workers", "1"]
    )
    assert rc == 0 and "2 of 2 trials were done before" in stdout, err


def test_analyze_many_on_a_cluster(pitches, client):
    """The Python API: the trials sent to the workers, the results back; a trial that fails comes first (its chunk
    analyses nothing: the next one still runs alone)."""
    root, files = pitches
    trials = [read_c3d(p) for p in files]
    short = dataclasses.replace(trials[0], path=root / "short.c3d", markers=trials[0].markers[:10])
    r = jt.analyze_many([short] + trials, Config(), chunk=1, client=client)
    assert r.failures == pipeline.prepare_many([short], Config())[1]
    for ds, f in zip(r.datasets, files, strict=True):
        assert _same(ds, load(root / "local" / "trials" / f.name)[0]), f.name


def test_one_program_whichever_subject_comes_first(pitches, monkeypatch):
    """Stages 6-8 of chunks of the same subjects share one compiled program (one key), whichever comes first: the
    first bundled pitch's calibrated model holds -0.0 where the others hold 0.0, and the subjects' common structure
    took its zeros from the first model; each order traced and compiled a program of its own, in every worker."""
    _, files = pitches
    prepared, _ = pipeline.prepare_many([read_c3d(p) for p in files], Config())
    keys = []

    class Stop(Exception):
        pass

    def capture(name, fn, args, key=()):
        keys.append(_cache.exported_key(name, args, key))
        raise Stop

    monkeypatch.setattr(_cache, "exported", capture)
    for part in (prepared, prepared[::-1]):
        with pytest.raises(Stop):
            pipeline.run_prepared(part, Config(), 1)
    assert len(keys) == 2 and keys[0] == keys[1]


def test_an_unreachable_scheduler_is_one_line(tmp_path, monkeypatch):
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT_S", 1.0)
    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    folder = tmp_path / "in"
    folder.mkdir()
    shutil.copy(bundled_trials()[0], folder)
    address = f"tcp://127.0.0.1:{port}"
    rc, stdout, err = _run(["batch", folder, "--out", tmp_path / "out", "--scheduler", address])
    assert rc == 2 and stdout == "" and err.count("\n") == 1, err
    assert err.startswith(
        f"jaxthrow: error: --scheduler {address}: cannot reach a Dask scheduler there in 1 s ("
    )
    assert "Traceback" not in err
    rc, _, err = _run(["batch", folder, "--out", tmp_path / "out", "--workers", "0"])
    assert rc == 2 and err == "jaxthrow: error: --workers 0: expected a positive number of worker processes\n"
    rc, _, err = _run(["batch", folder, "--out", tmp_path / "out", "--workers", "2", "--scheduler", address])
    assert rc == 2 and "not allowed with argument" in err


def test_without_dask(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed: ImportError
    with pytest.raises(ImportError, match=r"pip install 'jaxthrow\[cluster\]'"):
        cluster.distributed()
    folder = tmp_path / "in"
    folder.mkdir()
    shutil.copy(bundled_trials()[0], folder)
    rc, _, err = _run(["batch", folder, "--out", tmp_path / "out", "--workers", "2"])
    assert rc == 2 and err.startswith(
        "jaxthrow: error: --workers: a batch on a Dask cluster needs dask.distributed"
    )
    assert err.count("\n") == 1 and "jaxthrow[cluster]" in err
