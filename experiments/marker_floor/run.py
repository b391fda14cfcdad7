"""How well can any rigid segment fit each lab marker of the bundled real pitches? The floor of issue 14's
marker-fit bars (arm markers <= 8 mm, thorax markers <= 15 mm RMS), from the markers alone, beside the default
pipeline's residuals.

    .venv/bin/python experiments/marker_floor/run.py

Over the pipeline's window before release (-250 .. 0 ms, release where the pipeline puts it), with no model:

* **Thorax.** The rigid shape that fits C7, CLAV, STRN and T10 best over all frames (generalized Procrustes:
  each frame's best rotation and translation, by Kabsch, to a template that is the mean of the aligned frames),
  and each marker's RMS distance from it. No single rigid thorax, whatever its pose in each frame, fits these
  four better than this.
* **Acromions** (``{S}SHO``, ``{O}SHO``): each one's RMS distance from its mean place in that best rigid thorax:
  the least misfit of a marker fixed to the thorax, given the thorax's pose from the four.
* **Arm markers on soft tissue**: the upper-arm marker (``{S}UPA``) in the humerus's frame and the forearm
  marker (``{S}FRM``) in the forearm's frame, as Driveline's Visual3D model draws them from the bony landmarks
  (:mod:`jaxthrow.isb`: the shoulder centre from the acromions, the epicondyles, the styloids): each one's RMS
  distance from its mean place in that frame.

Then the default configuration's fitted residuals (RMS over the same window) beside them. Writes ``RESULTS.md``
beside this file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import jaxthrow as jt
from jaxthrow.analysis import isb
from jaxthrow.analysis.results import trial_name
from jaxthrow.io import bundled_trials

HERE = Path(__file__).parent
THORAX = ("C7", "CLAV", "STRN", "T10")
WINDOW_S = 0.25


def kabsch(A, B):
    """``(R, t)``: the rotation and translation with ``A ~ B R^T + t`` (rows are points), least squares."""
    ca, cb = A.mean(0), B.mean(0)
    U, _, Vt = np.linalg.svd((A - ca).T @ (B - cb))
    R = U @ np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))]) @ Vt
    return R, ca - R @ cb


def rms_about_mean(local):
    """RMS distance (mm) of points ``(T, 3)`` from their mean."""
    return 1e3 * float(np.sqrt((np.linalg.norm(local - local.mean(0), axis=1) ** 2).mean()))


def floors(trial, hand: str, release_s: float) -> dict:
    """Each marker's rigid-body floor (mm RMS) over the window before release (``release_s`` from the trial's
    first frame; module docstring)."""
    s, o = ("R", "L") if hand == "right" else ("L", "R")
    X, labels = np.asarray(trial.markers), list(trial.labels)
    release = int(np.floor(release_s * trial.rate))
    frames = np.arange(release - round(WINDOW_S * trial.rate), release + 1)
    mirror = np.array([1.0, 1.0, 1.0]) if hand == "right" else np.array([1.0, -1.0, 1.0])

    def m(name):
        return X[frames, labels.index(name)] * mirror

    shapes = np.stack([m(n) for n in THORAX], axis=1)
    template = shapes[0]
    for _ in range(50):  # generalized Procrustes
        aligned = np.array([(f - t) @ R for f, (R, t) in ((f, kabsch(f, template)) for f in shapes)])
        template, old = aligned.mean(0), template
        if np.abs(template - old).max() < 1e-9:
            break
    poses = [kabsch(f, template) for f in shapes]
    fit = np.array([template @ R.T + t for R, t in poses])
    out = {
        n: 1e3 * float(np.sqrt((np.linalg.norm(shapes[:, k] - fit[:, k], axis=1) ** 2).mean()))
        for k, n in enumerate(THORAX)
    }
    for n in (s + "SHO", o + "SHO"):
        out[n] = rms_about_mean(np.array([(x - t) @ R for x, (R, t) in zip(m(n), poses)]))
    Th = np.asarray(isb.thorax_frame(*(m(n) for n in THORAX)))
    width = np.linalg.norm(m(s + "SHO") - m(o + "SHO"), axis=-1, keepdims=True)
    sjc = m(s + "SHO") - 0.17 * width * Th[..., 1]
    ejc = (m(s + "ELB") + m(s + "MELB")) / 2
    for n, R in (
        (s + "UPA", np.asarray(isb.humerus_frame(sjc, m(s + "ELB"), m(s + "MELB")))),
        (s + "FRM", np.asarray(isb.forearm_frame(ejc, m(s + "WRA"), m(s + "WRB")))),
    ):
        out[n] = rms_about_mean(np.einsum("tji,tj->ti", R, m(n) - ejc))
    return out


def main():
    trials = [jt.read_c3d(p) for p in bundled_trials()]
    results = jt.analyze_many(trials, jt.Config(), chunk=1)
    thorax, other = [], []
    for trial, ds in zip(trials, results.datasets):
        hand = str(ds.attrs["handedness"])
        floor = floors(trial, hand, float(ds.attrs["release_time_s"]))
        res = ds.marker_residual_mm.values[ds.time.values <= 1e-9]
        fitted = dict(zip(map(str, ds.marker.values), np.sqrt((res**2).mean(0))))
        s, o = ("R", "L") if hand == "right" else ("L", "R")
        # the results carry a right-hander's names (a left-hander's LSHO is RSHO there)
        name = {s: ("{S}", "R"), o: ("{O}", "L")}
        both = [(floor[n], fitted[n]) for n in THORAX]
        total = [float(np.sqrt(np.mean(np.square(x)))) for x in zip(*both)]
        thorax.append(
            f"| {trial_name(trial)} | {total[0]:.1f} | {total[1]:.1f} | "
            + " | ".join(f"{f:.1f} / {r:.1f}" for f, r in both)
            + " |"
        )
        for n in (s + "SHO", o + "SHO", s + "UPA", s + "FRM"):
            shown, prefix = name[n[0]]
            other.append(
                f"| {trial_name(trial)} | {shown}{n[1:]} | {floor[n]:.1f} | {fitted[prefix + n[1:]]:.1f} |"
            )
    lines = [
        "# How well a rigid segment can fit the bundled real pitches' lab markers",
        "",
        "Written by `run.py` (its docstring gives the method). RMS over -250 .. 0 ms, mm; *fitted*: the default",
        "pipeline's residual (its markers low-passed, so about 1 mm of noise less than the raw markers here).",
        "",
        "## Thorax: the best rigid body through C7, CLAV, STRN, T10 alone, and the fit",
        "",
        "RMS over the four together: the rigid optimum is a floor for it (no rigid thorax fits the four better);",
        "per marker (optimum / fitted), one marker can come out below its optimum value where another pays.",
        "",
        "| pitch | rigid optimum, four together | fitted, four together | " + " | ".join(THORAX) + " |",
        "|---|---|---|" + "---|" * len(THORAX),
        *thorax,
        "",
        "## Markers that move against the bony frame of their segment",
        "",
        "Each marker's RMS distance from its mean place in the frame of its segment, drawn from the bony",
        "landmarks (the acromions in the best rigid thorax above; the upper-arm marker in Visual3D's humerus,",
        "the forearm marker in its forearm, `jaxthrow.isb`): what a marker fixed in that frame misses by. A",
        "fitted segment is posed from all its markers, so it can miss by less.",
        "",
        "| pitch | marker | motion in the bony frame | fitted |",
        "|---|---|---|---|",
        *other,
    ]
    (HERE / "RESULTS.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
