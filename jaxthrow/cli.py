"""The ``jaxthrow`` command. A user's mistake prints one line, ``jaxthrow: error: ...``, and exits 2.

- ``jaxthrow demo [--out DIR]``: the whole pipeline on the embedded synthetic pitch (``out/demo``).
- ``jaxthrow analyze FILE [--mapping M.toml] [--config C.toml] [--out DIR] [--body-mass KG] [--hand H]
  [--units U] [--static STATIC]``: one C3D / TRC / CSV trial (``out/<file stem>``); a trial that fails a
  plausibility check (:mod:`jaxthrow.checks`) is an error (exit 2). ``--static``: a static trial of the same
  subject (any format the readers take), from which the subject is calibrated (:func:`jaxthrow.pipeline.prepare`).
- ``jaxthrow batch DIR --out DIR [...]``: every trial file in a folder, with a progress bar; a trial that fails
  is reported in one line and the others go on; exit 1 listing the failures. ``--workers N`` runs it on a
  local Dask cluster, ``--scheduler ADDRESS`` on a running one (:mod:`jaxthrow.cluster`); ``--static STATIC``:
  one static trial for the whole folder (one subject), left out of the trials if it is in the folder; without it,
  each trial's from the metadata table's ``static_file`` column (:mod:`jaxthrow.metadata`), if it names one.
- ``jaxthrow report DIR``: redraw the figures and report of a saved results folder (its title kept).
- ``jaxthrow --version``; ``jaxthrow`` alone prints the usage.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from pathlib import Path

TRIAL_SUFFIXES = (".c3d", ".trc", ".csv")


class UsageError(Exception):
    """A mistake in the command line or its inputs (reported in one line, exit status 2)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(message)


def _common(p: argparse.ArgumentParser):
    p.add_argument(
        "--mapping",
        metavar="M.toml",
        help="marker mapping: a bundled name or a TOML file (default: the config's, driveline)",
    )
    p.add_argument(
        "--config",
        metavar="C.toml",
        help="analysis configuration: a TOML file (keys: see jaxthrow.config) or a bundled one's name "
        "(driveline: Driveline's processing)",
    )
    p.add_argument("--body-mass", type=float, metavar="KG", help="body mass, for files without metadata")
    p.add_argument("--hand", choices=("right", "left"), help="throwing hand (default: the faster wrist)")
    p.add_argument(
        "--metadata",
        metavar="TABLE.csv",
        help="per-trial metadata, one row per trial file (body mass, height, hand, release time, name; "
        "the OpenBiomechanics metadata.csv as it comes; other columns: [metadata] in the config)",
    )
    p.add_argument(
        "--cache-dir",
        metavar="DIR",
        help="JAX's compilation cache (default: $JAXTHROW_CACHE_DIR, else ~/.cache/jaxthrow/jax); off: none",
    )
    p.add_argument(
        "--static",
        metavar="STATIC",
        help="a static trial of the same subject (.c3d, .trc or .csv): the subject's lengths and lab-marker offsets "
        "are calibrated from it and held for the throws (needs lab markers; default: the metadata table's static_file "
        "column, else each throw's own frames)",
    )
    p.add_argument(
        "--units",
        choices=("m", "cm", "mm"),
        help="unit of CSV files and of TRC files without one in their header "
        "(default: the mapping's meta.units; a C3D's or TRC's own units win)",
    )


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("jaxthrow")
    except PackageNotFoundError:
        return "unknown (not installed)"


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="jaxthrow", description="Differentiable biomechanics of overarm throwing.")
    p.add_argument("--version", action="version", version=f"jaxthrow {_version()}")
    sub = p.add_subparsers(dest="command", parser_class=_Parser)
    d = sub.add_parser(
        "demo",
        help="the whole pipeline on the embedded synthetic pitch",
        description="Analyse the embedded synthetic fastball; write results, figures and a report.",
    )
    d.add_argument("--out", default="out/demo", metavar="DIR", help="output folder (default: out/demo)")
    a = sub.add_parser(
        "analyze",
        help="analyse one trial (C3D, TRC or CSV)",
        description="Analyse one trial and write results, figures and a report.",
    )
    a.add_argument("file", metavar="FILE", help="a .c3d, .trc or .csv marker file")
    a.add_argument("--out", metavar="DIR", help="output folder (default: out/<file name>)")
    a.add_argument("--no-figures", action="store_true", help="skip the figures")
    _common(a)
    b = sub.add_parser(
        "batch",
        help="analyse every trial in a folder",
        description="Analyse every .c3d/.trc/.csv file in a folder (vmapped, a chunk at a time).",
    )
    b.add_argument("folder", metavar="DIR", help="folder of trial files")
    b.add_argument("--out", required=True, metavar="DIR", help="output folder")
    b.add_argument("--no-figures", action="store_true", help="skip the per-trial figures")
    b.add_argument(
        "--chunk",
        type=int,
        default=8,
        metavar="N",
        help="trials vmapped per compiled call (default 8); "
        "a step (a task on a cluster) is one chunk, written when done",
    )
    on = b.add_mutually_exclusive_group()
    on.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="run on a local Dask cluster of N worker processes, one thread each "
        "(needs jaxthrow[cluster]; default: this process, one chunk at a time)",
    )
    on.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on the Dask cluster whose scheduler is at ADDRESS (tcp://host:port, or a scheduler file); "
        "its workers must see DIR and --out at the same paths",
    )
    b.add_argument(
        "--force",
        action="store_true",
        help="redo the trials already done in --out (default: skip them; a rerun resumes an interrupted batch)",
    )
    _common(b)
    r = sub.add_parser("report", help="redraw the figures and report of a results folder")
    r.add_argument("folder", metavar="DIR", help="a folder written by analyze, batch or demo")
    return p


def read_trial(path: str | os.PathLike, units: str | None = None):
    """A trial file by its suffix: C3D, TRC or CSV; ``units`` (m, cm, mm; default m) those of a CSV file and of
    a TRC file whose header has none (:func:`trial_units`)."""
    from .io import read_c3d, read_csv_markers, read_trc

    path = Path(path)
    readers = {
        ".c3d": read_c3d,
        ".trc": lambda p: read_trc(p, default_units=units),
        ".csv": lambda p: read_csv_markers(p, units=units or "m"),
    }
    if path.is_dir():
        raise UsageError(f"{path}: is a folder: use `jaxthrow batch {path} --out DIR` for a folder of trials")
    if path.suffix.lower() not in readers:
        raise UsageError(f"{path}: unknown file type {path.suffix!r}, expected {', '.join(TRIAL_SUFFIXES)}")
    if not path.is_file():
        raise UsageError(f"{path}: no such file")
    return readers[path.suffix.lower()](path)


def _config(args):
    from .analysis.config import load_config
    from .throwing.mapping import load_mapping

    overrides = {}
    if args.mapping:
        overrides["mapping"] = args.mapping
    if args.body_mass is not None:
        overrides["body_mass_kg"] = args.body_mass
    if args.hand:
        overrides["handedness"] = args.hand
    if getattr(args, "units", None):
        overrides["units"] = args.units
    if getattr(args, "metadata", None):
        overrides["metadata"] = str(Path(args.metadata).resolve())
    if getattr(args, "cache_dir", None) is not None:
        from .rbd import _cache

        _cache.configure(args.cache_dir)
    config = load_config(args.config, **overrides)
    load_mapping(config.mapping)  # a bad mapping is refused before any work
    if config.metadata is not None:  # a bad table too
        from .throwing import metadata

        metadata.read_table(config.metadata, metadata.columns(config))
    return config


def trial_units(config) -> str:
    """The unit of CSV files and header-less TRC files: ``markers.units`` (``--units``), else the mapping's."""
    from .throwing.mapping import load_mapping

    return config.units or load_mapping(config.mapping).units


class _Progress:
    """A one-line progress bar on stderr: ``prepare [#####.....] 12/40``."""

    def __call__(self, stage: str, done: int, total: int):
        n = 30 * done // max(total, 1)
        end = "\n" if done == total else ""
        print(
            f"\r{stage:<8} [{'#' * n}{'.' * (30 - n)}] {done}/{total}", end=end, file=sys.stderr, flush=True
        )


def _static(args, config):
    """The ``--static`` trial, read (``None`` without one); a missing or unreadable file is a one-line error."""
    if not args.static:
        return None
    try:
        return read_trial(args.static, trial_units(config))
    except (UsageError, ValueError, OSError) as e:
        raise UsageError(f"--static {' '.join(str(e).split())}") from None


def _analyze(args) -> int:
    from . import report
    from .analysis.pipeline import analyze
    from .analysis.results import read_as
    from .batch import static_trials

    config = _config(args)
    units = trial_units(config)
    trial = read_trial(args.file, units)
    static = _static(args, config)
    if static is None:  # the metadata table's, if its row names one
        (static,), unread = static_trials([trial], config, lambda p: read_trial(p, units))
        if unread:
            raise UsageError(next(iter(unread.values())))
    static_name = static.path if static is not None else None
    out = Path(args.out or Path("out") / Path(args.file).stem)
    print(f"analysing {args.file}{f' (static trial {static_name})' if static else ''} ...", flush=True)
    results = analyze(trial, config, static=static)
    paths = report.write(
        results, out, figures=not args.no_figures, title=f"jaxthrow analysis of {Path(args.file).name}"
    )
    s = results.summary[0]
    print(
        f"{s['trial']}: release hand speed {s['release_hand_speed_m_s']:.1f} m/s, shoulder IR velocity peak "
        f"{s['shoulder_ir_velocity_peak_deg_s']:.0f} deg/s, elbow varus moment peak "
        f"{s['elbow_varus_moment_peak_Nm']:.0f} N m, marker residual {s['marker_residual_mean_mm']:.1f} mm; "
        f"read as: {'; '.join(read_as(results[0]))}"
    )
    print(f"wrote {len(paths)} files to {out}/ ; read {out / 'report.md'}")
    return 0


@contextlib.contextmanager
def _client(args):
    """The batch's Dask client (:mod:`jaxthrow.cluster`): a local cluster for ``--workers``, the scheduler at
    ``--scheduler``, else ``None`` (this process)."""
    if args.workers is None and args.scheduler is None:
        yield None
        return
    from . import cluster

    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers {args.workers}: expected a positive number of worker processes")
    try:
        cluster.distributed()
    except ImportError as e:
        raise UsageError(f"--{'workers' if args.scheduler is None else 'scheduler'}: {e}") from None
    if args.scheduler is None:
        with cluster.local_cluster(args.workers) as client:
            yield client
        return
    try:
        client = cluster.connect(args.scheduler)
    except ConnectionError as e:
        raise UsageError(f"--scheduler {e}") from None
    with client:
        yield client


def _batch(args) -> int:
    from . import batch, report

    config = _config(args)
    folder = Path(args.folder)
    if not folder.is_dir():
        raise UsageError(f"{folder}: no such folder")
    static = _static(args, config)
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in TRIAL_SUFFIXES)
    statics = {Path(args.static).resolve()} if static is not None else set()
    if config.metadata is not None:  # and the metadata table's static trials
        from .throwing import metadata

        table = metadata.read_table(config.metadata, metadata.columns(config))
        statics |= {Path(s.static_file).resolve() for s in table.subjects if s.static_file}
    files = [p for p in files if p.resolve() not in statics]  # a static trial is not a throw
    if not files:
        raise UsageError(f"{folder}: no {', '.join(TRIAL_SUFFIXES)} files")
    units = trial_units(config)

    def read(p):
        try:
            return read_trial(p, units)
        except UsageError as e:
            raise ValueError(str(e)) from None

    bar, ended = _Progress(), [True]

    def progress(stage, done, total):
        bar(stage, done, total)
        ended[0] = done == total

    def log(line):
        print(("" if ended[0] else "\n") + line, file=sys.stderr)
        ended[0] = True

    if args.chunk < 1:
        raise UsageError(f"--chunk {args.chunk}: expected a positive number of trials")
    with _client(args) as client:
        results, skipped = batch.run(
            files,
            args.out,
            config,
            read,
            force=args.force,
            chunk=args.chunk,
            progress=progress,
            log=log,
            client=client,
            static=static,
        )
    if not ended[0]:
        print(file=sys.stderr)
    if skipped:
        print(
            f"{skipped} of {len(files)} trials were done before in {args.out}/: skipped (--force redoes them)"
        )
    title = f"jaxthrow batch of {folder}"
    if results.datasets:
        paths = report.write(results, args.out, figures=not args.no_figures, title=title)
    else:  # nothing to save: the report lists the failures
        paths = report.write(results, args.out, figures=False, title=title, save=False)
    print(f"{len(results.datasets)} of {len(files)} trials analysed; wrote {len(paths)} files to {args.out}/")
    if results.failures:
        print(
            f"{len(results.failures)} failed: " + ", ".join(Path(f).name for f in results.failures),
            file=sys.stderr,
        )
        return 1
    return 0


def main(argv=None) -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``); returns the exit status."""
    try:
        parser = _parser()
        args = parser.parse_args(argv)
        if args.command is None:  # bare `jaxthrow`
            parser.print_help()
            return 0
        if getattr(args, "body_mass", None) is not None and not args.body_mass > 0:
            raise UsageError(f"--body-mass {args.body_mass}: expected a positive mass in kg")
        if args.command == "demo":
            from . import demo

            demo.run(args.out)
        elif args.command == "analyze":
            return _analyze(args)
        elif args.command == "batch":
            return _batch(args)
        elif args.command == "report":
            from . import report

            paths = report.regenerate(args.folder)
            print(f"wrote {len(paths)} files to {args.folder}/")
    except (UsageError, ValueError) as e:
        print("jaxthrow: error: " + " ".join(str(e).split()), file=sys.stderr)
        return 2
    except SystemExit as e:  # --help
        return int(e.code or 0)
    except BrokenPipeError:  # stdout piped into e.g. head: stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
