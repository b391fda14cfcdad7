"""The direction of the package's imports (issue 17): the modules form layers, each importing only from its own
layer and the ones below, and no two modules import each other (at the top or inside a function).

The layers are the package's folders, so a module's place is its layer:

    jaxthrow/rbd/        the rigid-body library (and the machinery every layer uses: _guards, _cache)
    jaxthrow/throwing/   the throwing models, BSIP tables, marker mappings, trials, metadata, synthetic pitches
    jaxthrow/analysis/   signal, IK, calibration, IAA, re-simulation, the pipeline, its config and results
    jaxthrow/            the edges: io/, plots, report, batch, cluster, cli, demo

The imports read from the source (``ast``), so nothing is imported to check them. ``KNOWN`` lists the imports
that break the rule today, each with why; a new one fails the test, and one that goes away must leave the list.
"""

import ast
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "jaxthrow"
ORDER = ("rbd", "throwing", "analysis", "edges")  # bottom to top; the edges are the package's top level
EDGE_PACKAGES = ("io",)  # folders at the top level that are edges, not layers
KNOWN = {
    # kane.liu_gao_speeds builds the Liu & Gao arm's pseudo-velocities (the 7-DOF model's own speeds).
    ("kane", "_liu_gao"),
    # jt.analyze_many(trials, config, client=...) (DESIGN.md's name) hands a cluster's work to jaxthrow.cluster,
    # an edge; cluster and batch then call back into the pipeline and into each other (imports inside functions).
    ("pipeline", "cluster"),
    ("cluster", "pipeline"),
    ("batch", "cluster"),
    ("cluster", "batch"),
}


def _module(parts: list[str]) -> str | None:
    """The module that the package path ``parts`` names (``["rbd", "dynamics"]`` -> ``dynamics``,
    ``["io", "c3d"]`` -> ``io``; a layer's ``__init__`` is the layer's name), or None for a layer's folder
    itself (``from ..rbd import spatial``: the names are its modules)."""
    if not parts:
        return None
    if parts[0] in ORDER:
        return None if len(parts) == 1 else parts[0] if parts[1] == "__init__" else parts[1]
    return parts[0]


def _layers() -> dict[str, str]:
    """``{module: layer}`` from the folders: ``rbd/dynamics.py`` is ``dynamics`` of ``rbd``; a file or an edge
    package (``io/``) at the top level is an edge."""
    layers = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE).with_suffix("").parts
        if parts == ("__init__",):  # the package's namespace (jt.*): it imports every layer
            continue
        layers[_module(list(parts))] = parts[0] if parts[0] in ORDER else "edges"
    return layers


def _imports() -> dict[str, set[str]]:
    """``{module: {modules of the package it imports}}``, by module (``io.c3d`` -> ``io``)."""
    graph = {}
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(PACKAGE).with_suffix("").parts
        if rel == ("__init__",):
            continue
        name = _module(list(rel))
        package = list(rel[:-1])
        deps = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level:
                base = package[: len(package) - (node.level - 1)]
                target = base + (node.module.split(".") if node.module else [])
            elif isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == "jaxthrow":
                target = node.module.split(".")[1:]
            elif isinstance(node, ast.Import):
                deps |= {_module(a.name.split(".")[1:]) for a in node.names if a.name.startswith("jaxthrow.")}
                continue
            else:
                continue
            found = _module(target)
            deps |= {found} if found else {_module([*target, a.name]) for a in node.names}
        graph.setdefault(name, set()).update(d for d in deps if d and d != name)
    return graph


def test_every_module_has_a_layer():
    """Every folder of the package is a layer or an edge package, and each module is named once."""
    folders = {p.parent.relative_to(PACKAGE).parts[0] for p in PACKAGE.rglob("*.py") if p.parent != PACKAGE}
    assert folders == {*ORDER[:-1], *EDGE_PACKAGES}, folders
    names = [p.stem for layer in ORDER[:-1] for p in (PACKAGE / layer).glob("*.py") if p.stem != "__init__"]
    names += [p.stem for p in PACKAGE.glob("*.py") if p.stem != "__init__"] + list(EDGE_PACKAGES)
    assert len(names) == len(set(names)), sorted(n for n in names if names.count(n) > 1)
    assert set(_imports()) <= set(_layers()), set(_imports()) - set(_layers())


def test_nothing_imports_upward_or_in_a_cycle():
    layer = _layers()
    rank = {m: ORDER.index(lay) for m, lay in layer.items()}
    graph = _imports()
    assert {d for deps in graph.values() for d in deps} <= set(rank), (
        "an import names no module of the package"
    )
    found = {(a, b) for a, deps in graph.items() for b in deps if rank[b] > rank[a] or a in graph.get(b, ())}
    assert found - KNOWN == set(), f"new imports against the layers or in a cycle: {sorted(found - KNOWN)}"
    assert KNOWN - found == set(), f"gone, remove from KNOWN: {sorted(KNOWN - found)}"


def test_the_rigid_body_library_loads_no_edge():
    """``import jaxthrow.rbd`` (which runs ``jaxthrow/__init__.py`` first) loads neither the C3D reader, nor
    xarray, nor matplotlib: the package's edges load when first used (``jt.read_c3d``, ``jt.analyze``)."""
    heavy = ("ezc3d", "xarray", "matplotlib")
    code = f"import jaxthrow.rbd, sys; print([m for m in {heavy!r} if m in sys.modules])"
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=False, timeout=300
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.strip() == "[]", done.stdout


def test_the_old_module_paths_are_the_new_modules(tmp_path):
    """``jaxthrow.pipeline`` (before issue 17) is ``jaxthrow.analysis.pipeline``, as ``jt.<name>`` and to import;
    each module keeps its own ``__spec__``, so the relative imports inside its functions still resolve."""
    import importlib
    import warnings

    import jaxthrow as jt

    for old, layer in jt._MOVED.items():
        new = importlib.import_module(f"jaxthrow.{layer}.{old}")
        assert importlib.import_module(f"jaxthrow.{old}") is new, old
        assert getattr(jt, old) is new, old
        assert new.__spec__.name == f"jaxthrow.{layer}.{old}", old
    from jaxthrow.dynamics import rnea

    assert rnea is jt.rnea
    assert all(getattr(jt, n) is not None for n in jt.__all__)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # ImportWarning: __package__ != __spec__.parent, before the fix
        assert jt.synthetic.lab_mapping(tmp_path / "m.toml").is_file()  # its `from .mapping import` inside
