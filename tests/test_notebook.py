"""The guided tour (notebooks/tour.py, paired with tour.ipynb) runs top to bottom and stays in sync.

The tour asserts its own results (IK converged, re-simulation error, the forearm-mass gradient against a
central finite difference to 1e-5 relative); here it runs as a script in a fresh interpreter, as a user
would run it, and the figures and numbers it saves are checked.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
FIGURES = ("residual_analysis", "residuals", "dof_elbow_EF", "joint_torques", "decomposition")


@pytest.mark.slow  # ~65 s: the whole tour notebook
def test_tour_runs(tmp_path):
    env = dict(os.environ, MPLBACKEND="Agg", TOUR_OUT=str(tmp_path))
    done = subprocess.run(
        [sys.executable, str(NOTEBOOKS / "tour.py")],
        check=False,
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-5000:]
    for name in FIGURES:
        assert (tmp_path / f"{name}.png").stat().st_size > 10_000, name
    out = json.loads((tmp_path / "tour.json").read_text())
    assert 15.0 < out["release_speed_m_s"] < 45.0
    assert abs(out["grad"] - out["fd"]) <= 1e-5 * abs(out["fd"])
    assert out["resimulation_error_max_mm"] < 1.0
    assert "relative difference" in done.stdout


def _script_cells(text: str) -> list[tuple[str, str]]:
    """The (kind, source) cells of a jupytext percent script, as jupytext writes them into the notebook."""
    cells, kind, lines = [], None, []
    for line in text.splitlines():
        if line.startswith("# %%"):
            if kind is not None:
                cells.append((kind, lines))
            kind, lines = ("markdown" if "[markdown]" in line else "code"), []
        elif kind is not None:
            lines.append(line)
    cells.append((kind, lines))
    out = []
    for kind, lines in cells:
        if kind == "markdown":
            lines = [ln[2:] if ln.startswith("# ") else ln.removeprefix("#") for ln in lines]
        out.append((kind, "\n".join(lines).strip()))
    return out


def test_tour_notebook_in_sync():
    nb = json.loads((NOTEBOOKS / "tour.ipynb").read_text())
    cells = [(c["cell_type"], "".join(c["source"]).strip()) for c in nb["cells"]]
    script = _script_cells((NOTEBOOKS / "tour.py").read_text())
    assert [k for k, _ in cells] == [k for k, _ in script]
    for (_, a), (_, b) in zip(cells, script):
        assert a == b, (
            f"tour.ipynb and tour.py differ (regenerate with jupytext --sync):\n{a[:300]}\n---\n{b[:300]}"
        )
