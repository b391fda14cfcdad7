"""The ``jaxthrow`` command. A user's mistake prints one line, ``jaxthrow: error: ...``, and exits 2.

- ``jaxthrow demo [--out DIR]``: the whole pipeline on the embedded synthetic pitch (``out/demo``).
- ``jaxthrow analyze FILE [--mapping M.toml] [--config C.toml] [--out DIR] [--body-mass KG] [--hand H]``:
  one C3D / TRC / CSV trial (``out/<file stem>``).
- ``jaxthrow batch DIR --out DIR [...]``: every trial file in a folder, with a progress bar; a trial that fails
  is reported in one line and the others go on; exit 1 listing the failures.
- ``jaxthrow report DIR``: redraw the figures and report of a saved results folder.
- ``jaxthrow preview [FILE.c3d ...]``: a one-frame look at real pitches (13-DOF model and 7-DOF arm).
"""

from __future__ import annotations

import argparse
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
    p.add_argument("--mapping", metavar="M.toml", help="marker mapping: a bundled name or a TOML file "
                   "(default: the config's, driveline)")  # fmt: skip
    p.add_argument("--config", metavar="C.toml",
                   help="analysis configuration: a TOML file (keys: see jaxthrow.config) or a bundled one's name "
                   "(driveline: Driveline's processing)")  # fmt: skip
    p.add_argument("--body-mass", type=float, metavar="KG", help="body mass, for files without metadata")
    p.add_argument("--hand", choices=("right", "left"), help="throwing hand (default: the faster wrist)")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="jaxthrow", description="Differentiable biomechanics of overarm throwing.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    d = sub.add_parser("demo", help="the whole pipeline on the embedded synthetic pitch",
                       description="Analyse the embedded synthetic fastball; write results, figures and a report.")
    d.add_argument("--out", default="out/demo", metavar="DIR", help="output folder (default: out/demo)")
    a = sub.add_parser("analyze", help="analyse one trial (C3D, TRC or CSV)",
                       description="Analyse one trial and write results, figures and a report.")
    a.add_argument("file", metavar="FILE", help="a .c3d, .trc or .csv marker file")
    a.add_argument("--out", metavar="DIR", help="output folder (default: out/<file name>)")
    a.add_argument("--no-figures", action="store_true", help="skip the figures")
    _common(a)
    b = sub.add_parser("batch", help="analyse every trial in a folder",
                       description="Analyse every .c3d/.trc/.csv file in a folder (vmapped, a chunk at a time).")
    b.add_argument("folder", metavar="DIR", help="folder of trial files")
    b.add_argument("--out", required=True, metavar="DIR", help="output folder")
    b.add_argument("--no-figures", action="store_true", help="skip the per-trial figures")
    _common(b)
    r = sub.add_parser("report", help="redraw the figures and report of a results folder")
    r.add_argument("folder", metavar="DIR", help="a folder written by analyze, batch or demo")
    v = sub.add_parser("preview", help="one-frame preview on real pitches (13-DOF and 7-DOF models)",
                       description="A one-frame preview (joint angles, torques of the 13-DOF model and the 7-DOF "
                       "arm) on the bundled Driveline pitches, or on the given C3D files (Driveline markers).")
    v.add_argument("files", nargs="*", metavar="FILE.c3d", help="C3D files (default: the bundled pitches)")
    v.add_argument("--body-mass", type=float, metavar="KG", help="body mass, for files without bundled metadata")
    v.add_argument("--hand", choices=("right", "left"), help="throwing hand (default: the faster wrist)")
    return p  # fmt: skip


def read_trial(path: str | os.PathLike):
    """A trial file by its suffix: C3D, TRC or CSV."""
    from .io import read_c3d, read_csv_markers, read_trc

    path = Path(path)
    readers = {".c3d": read_c3d, ".trc": read_trc, ".csv": read_csv_markers}
    if path.suffix.lower() not in readers:
        raise UsageError(f"{path}: unknown file type {path.suffix!r}, expected {', '.join(TRIAL_SUFFIXES)}")
    if not path.is_file():
        raise UsageError(f"{path}: no such file")
    return readers[path.suffix.lower()](path)


def _config(args):
    from .config import load_config
    from .mapping import load_mapping

    overrides = {}
    if args.mapping:
        overrides["mapping"] = args.mapping
    if args.body_mass is not None:
        overrides["body_mass_kg"] = args.body_mass
    if args.hand:
        overrides["handedness"] = args.hand
    config = load_config(args.config, **overrides)
    load_mapping(config.mapping)  # a bad mapping is refused before any work
    return config


class _Progress:
    """A one-line progress bar on stderr: ``prepare [#####.....] 12/40``."""

    def __call__(self, stage: str, done: int, total: int):
        n = 30 * done // max(total, 1)
        end = "\n" if done == total else ""
        print(f"\r{stage:<8} [{'#' * n}{'.' * (30 - n)}] {done}/{total}", end=end, file=sys.stderr, flush=True)


def _analyze(args) -> int:
    from . import report
    from .pipeline import analyze

    config = _config(args)
    trial = read_trial(args.file)
    out = Path(args.out or Path("out") / Path(args.file).stem)
    print(f"analysing {args.file} ...", flush=True)
    results = analyze(trial, config)
    paths = report.write(results, out, figures=not args.no_figures, title=f"jaxthrow analysis of {Path(args.file).name}")
    s = results.summary[0]
    print(f"{s['trial']}: release hand speed {s['release_hand_speed_m_s']:.1f} m/s, shoulder IR velocity peak "
          f"{s['shoulder_ir_velocity_peak_deg_s']:.0f} deg/s, elbow varus moment peak "
          f"{s['elbow_varus_moment_peak_Nm']:.0f} N m, marker residual {s['marker_residual_mean_mm']:.1f} mm")  # fmt: skip
    print(f"wrote {len(paths)} files to {out}/ ; read {out / 'report.md'}")
    return 0


def _batch(args) -> int:
    from . import report
    from .pipeline import analyze_many

    config = _config(args)
    folder = Path(args.folder)
    if not folder.is_dir():
        raise UsageError(f"{folder}: no such folder")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in TRIAL_SUFFIXES)
    if not files:
        raise UsageError(f"{folder}: no {', '.join(TRIAL_SUFFIXES)} files")
    trials, failures = [], {}
    for p in files:
        try:
            trials.append(read_trial(p))
        except (UsageError, ValueError) as e:
            failures[str(p)] = " ".join(str(e).split())
            print(f"FAILED {p.name}: {failures[str(p)]}", file=sys.stderr)
    progress = _Progress()
    results = analyze_many(trials, config, progress=progress)
    for f, why in results.failures.items():
        print(f"FAILED {Path(f).name}: {why}", file=sys.stderr)
    results.failures = {**failures, **results.failures}
    paths = report.write(results, args.out, figures=not args.no_figures, title=f"jaxthrow batch of {folder}")
    print(f"{len(results.datasets)} of {len(files)} trials analysed; wrote {len(paths)} files to {args.out}/")
    if results.failures:
        print(f"{len(results.failures)} failed: " + ", ".join(Path(f).name for f in results.failures), file=sys.stderr)
        return 1
    return 0


def main(argv=None) -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``); returns the exit status."""
    try:
        args = _parser().parse_args(argv)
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
        else:
            from . import preview

            preview.run(args.files, handedness=args.hand, body_mass=args.body_mass)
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
