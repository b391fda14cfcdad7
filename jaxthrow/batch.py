"""A resumable batch (``jaxthrow batch``): each trial's results are written as they complete, and a rerun of
the same command skips the trials already done.

An output folder holds ``trials/<file name>/`` for every trial analysed (a results folder of its own:
``results.nc``, ``summary.csv``, ``config.toml``; :func:`jaxthrow.results.load` reads it), ``summary.csv``
(one row per trial done so far, rewritten after every step), and at the end the combined ``results.nc``,
``config.toml``, figures and ``report.md`` (:func:`jaxthrow.report.write`). Every file is written to a
temporary name and moved into place (``os.replace``), so an interrupted run leaves no truncated file; it loses
at most the step in flight: ``chunk`` trials, prepared, then analysed vmapped at once (on a cluster,
:mod:`jaxthrow.cluster`, the chunks in flight: one per worker).

A rerun with another configuration is refused (``trials/config.toml`` reads differently), or with another static
trial (``trials/static.txt``: its path, empty for none), unless ``force``: then every trial is redone. Trials that
failed are tried again.
"""

from __future__ import annotations

import csv
import io
import os
import shutil
from collections.abc import Callable, Sequence
from pathlib import Path

from .analysis.config import Config, load_config
from .analysis.results import SUMMARY_COLUMNS, Results, load

TRIALS = "trials"


def trial_folder(out: str | os.PathLike, path: str | os.PathLike) -> Path:
    """The results folder of the trial file ``path`` in the batch folder ``out``."""
    return Path(out) / TRIALS / Path(path).name


def write_text(path: Path, text: str):
    """Write ``text`` to ``path`` atomically (a temporary file beside it, then ``os.replace``)."""
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text(text)
    os.replace(tmp, path)


def save_trial(results: Results, folder: Path):
    """Save one trial's ``results`` as the folder ``folder``, atomically (a temporary folder, then renamed)."""
    tmp = folder.with_name(f".{folder.name}.tmp{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    results.save(tmp)
    if folder.exists():
        shutil.rmtree(folder)
    os.replace(tmp, folder)


def write_summary(out: Path, folders: Sequence[Path]):
    """``out/summary.csv``: the rows of the trials' own ``summary.csv``, in the order of ``folders``."""
    rows, fields = [], None
    for f in folders:
        with open(f / "summary.csv", newline="") as fh:
            r = csv.DictReader(fh)
            fields = fields or r.fieldnames
            rows += list(r)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=fields or list(SUMMARY_COLUMNS), extrasaction="ignore")
    w.writeheader()
    w.writerows(rows)
    write_text(out / "summary.csv", buf.getvalue())


def _unique(datasets):
    seen: dict[str, int] = {}
    for ds in datasets:
        n = ds.attrs["trial"]
        seen[n] = seen.get(n, 0) + 1
        if seen[n] > 1:
            ds.attrs["trial"] = f"{n}_{seen[n]}"
    return datasets


def _saved_config(path: Path) -> Config | None:
    try:
        return load_config(path)
    except ValueError:  # written by another version of jaxthrow
        return None


def static_trials(
    trials: Sequence, config: Config, read: Callable, static=None
) -> tuple[list, dict[str, str]]:
    """The static trial of each of ``trials``' subjects: ``static`` (``--static``, one for all) where given, else
    the file its row of ``subject.metadata`` names (the ``metadata.static_file`` column; :mod:`jaxthrow.metadata`),
    read once each by ``read(path)``, else ``None``. Returns them and ``{file: why}`` of the trials whose static
    trial could not be read (a ``ValueError`` of ``read``)."""
    from .throwing import metadata

    if static is not None or config.metadata is None:
        return [static] * len(trials), {}
    read_before: dict[str, object] = {}
    out, failures = [], {}
    for t in trials:
        try:
            path = metadata.for_trial(t, config).metadata.get("static_file") or None
        except ValueError:  # no row: prepare says so
            path = None
        if path is not None and path not in read_before:
            try:
                read_before[path] = read(Path(path))
            except ValueError as e:
                read_before[path] = (
                    f"its static trial ({config.metadata_static_file} in {config.metadata}): {e}"
                )
        got = read_before.get(path) if path is not None else None
        if isinstance(got, str):
            failures[str(t.path)] = " ".join(got.split())
        out.append(got if not isinstance(got, str) else None)
    return out, failures


def run_step(
    paths: Sequence[Path],
    out: Path,
    config: Config,
    read: Callable,
    chunk: int,
    progress: Callable[[str, int, int], None] | None = None,
    *,
    static=None,
) -> tuple[list[str], dict[str, str]]:
    """One step of a batch: read the trial files ``paths`` (``read(path)``; a ``ValueError`` is that trial's
    failure), analyse them (one compiled call of ``chunk`` trials, padded; ``static``: the subject's static
    trial, :func:`jaxthrow.pipeline.prepare`, else each trial's from the metadata table, :func:`static_trials`)
    and save each trial's folder.
    Returns the files done and ``{file: why}`` of those that failed (their stale folders removed: a ``--force``
    rerun's). Run in the batch's process, or by a cluster's worker (:mod:`jaxthrow.cluster`)."""
    from .analysis.pipeline import analyze_many

    trials, failures = [], {}
    for p in paths:
        try:
            trials.append(read(p))
        except ValueError as e:
            failures[str(p)] = " ".join(str(e).split())

    def stepped(stage, n, total):  # the files that could not be read count as done
        if progress is not None:
            progress(stage, len(paths) - len(trials) + n, len(paths))

    statics, unread = static_trials(trials, config, read, static)
    failures.update(unread)
    kept = [k for k, t in enumerate(trials) if str(t.path) not in unread]
    trials, statics = [trials[k] for k in kept], [statics[k] for k in kept]
    r = analyze_many(trials, config, chunk, progress=stepped, pad=True, static=statics)
    failures.update(r.failures)
    for f in failures:
        shutil.rmtree(trial_folder(out, f), ignore_errors=True)
    for ds in r.datasets:
        save_trial(Results([ds], config), trial_folder(out, ds.attrs["source_file"]))
    return [str(p) for p in paths if str(p) not in failures], failures


def run(
    files: Sequence[Path],
    out: str | os.PathLike,
    config: Config,
    read: Callable,
    *,
    force: bool = False,
    chunk: int = 8,
    progress: Callable[[str, int, int], None] | None = None,
    log: Callable[[str], None] = print,
    client=None,
    static=None,
) -> tuple[Results, int]:
    """Analyse the trial ``files`` into ``out`` (module docstring); ``read(path)`` reads one (a
    ``ValueError`` is that trial's failure). Returns the combined :class:`Results` of every trial done (its
    ``failures``: this run's) and the number skipped as done before. ``log`` gets one line per failure.
    ``ValueError`` if ``out`` holds another configuration's results and not ``force``.

    A step is one chunk (:func:`run_step`), in this process, one after another; with ``client`` (a
    ``dask.distributed.Client``), each chunk is a task on its workers, which write the trials' folders into
    ``out`` themselves (a folder they share; ``read`` must be picklable), and ``summary.csv`` is written at the
    end (:func:`jaxthrow.cluster.run_batch`). ``static``: one static trial (a :class:`jaxthrow.io.Trial`) of
    the subject of every trial, which calibrates it (:func:`jaxthrow.pipeline.prepare`)."""
    out = Path(out)
    saved = out / TRIALS / "config.toml"  # the batch's own (save() rewrites the mapping's path in out/'s)
    if saved.is_file() and not force and _saved_config(saved) != config:
        raise ValueError(
            f"{out}: holds results made with another configuration (its trials/config.toml); rerun with that "
            "configuration, give --force to redo every trial with this one, or choose another --out"
        )
    # the static trial that calibrated the subject ("": each trial's own frames); not part of the configuration
    note, want = out / TRIALS / "static.txt", "" if static is None else str(static.path)
    made = note.read_text() if note.is_file() else ""
    if made != want and not force and any((trial_folder(out, p) / "results.nc").is_file() for p in files):
        how = f"from the static trial {made}" if made else "from each trial's own frames"
        rerun = f"--static {made}" if made else "no --static"
        raise ValueError(
            f"{out}: holds results of subjects calibrated {how}; rerun with {rerun}, give --force to redo every "
            "trial, or choose another --out"
        )
    saved.parent.mkdir(parents=True, exist_ok=True)
    write_text(saved, config.to_toml())
    write_text(note, want)
    done = [p for p in files if not force and (trial_folder(out, p) / "results.nc").is_file()]
    todo = [p for p in files if p not in set(done)]
    chunk = max(1, min(chunk, len(todo)))

    def finished():
        return [trial_folder(out, p) for p in files if (trial_folder(out, p) / "results.nc").is_file()]

    if client is not None:
        from .cluster import run_batch

        failures = run_batch(
            client, todo, out, config, read, chunk, progress=progress, log=log, static=static
        )
    else:
        failures = {}
        for i in range(0, len(todo), chunk):

            def overall(stage, n, total, i=i):
                if progress is not None:
                    progress(stage, i + n, len(todo))

            _, failed = run_step(
                todo[i : i + chunk], out, config, read, chunk, progress=overall, static=static
            )
            for f, why in failed.items():
                failures[f] = why
                log(f"FAILED {Path(f).name}: {why}")
            write_summary(out, finished())
    if client is not None or not todo:
        write_summary(out, finished())
    folders = [trial_folder(out, p) for p in files if str(p) not in failures]
    datasets = [ds for f in folders if (f / "results.nc").is_file() for ds in load(f).datasets]
    return Results(_unique(datasets), config, failures), len(done)
