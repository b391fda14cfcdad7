"""The direction of the package's imports (issue 17): the modules form layers, each importing only from its own
layer and the ones below, and no two modules import each other (at the top or inside a function).

    rbd        spatial, model, kinematics, dynamics, _scalar, _world, _guards, _cache, kane, export
    throwing   bsip, models, _liu_gao, mapping, synthetic, trial, metadata, config
    analysis   signal, ik, _trajectory, calibration, iaa, simulate, isb, gaps, checks, pipeline, sensitivity,
               results (the pipeline's output: labelled arrays, saved and loaded)
    edges      io, plots, report, batch, cluster, cli, demo

The imports read from the source (``ast``), so nothing is imported to check them. ``KNOWN`` lists the imports
that break the rule today, each with why; a new one fails the test, and one that goes away must leave the list.
"""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "jaxthrow"
LAYERS = {
    "rbd": (
        "spatial",
        "model",
        "kinematics",
        "dynamics",
        "_scalar",
        "_world",
        "_guards",
        "_cache",
        "kane",
        "export",
    ),
    "throwing": ("bsip", "models", "_liu_gao", "mapping", "synthetic", "trial", "metadata", "config"),
    "analysis": (
        "signal",
        "ik",
        "_trajectory",
        "calibration",
        "iaa",
        "simulate",
        "isb",
        "gaps",
        "checks",
        "pipeline",
        "sensitivity",
        "results",
    ),
    "edges": ("io", "plots", "report", "batch", "cluster", "cli", "demo"),
}
RANK = {m: i for i, layer in enumerate(LAYERS.values()) for m in layer}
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


def _imports() -> dict[str, set[str]]:
    """``{module: {modules of the package it imports}}``, by first-level name (``io.c3d`` -> ``io``)."""
    graph = {}
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(PACKAGE).with_suffix("").parts
        name = rel[0]
        package = list(rel[:-1]) if rel[-1] != "__init__" else list(rel[:-1])
        deps = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level:
                base = package[: len(package) - (node.level - 1)] if node.level > 1 else package
                target = base + (node.module.split(".") if node.module else [])
                if target:
                    deps.add(target[0])
                else:  # from . import x
                    deps |= {a.name for a in node.names}
            elif isinstance(node, (ast.Import, ast.ImportFrom)):
                names = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
                deps |= {n.split(".")[1] for n in names if n.startswith("jaxthrow.")}
        if name != "__init__":
            graph.setdefault(name, set()).update(d for d in deps if d != name)
    return graph


def test_every_module_has_a_layer():
    assert set(_imports()) == set(RANK), set(_imports()) ^ set(RANK)


def test_nothing_imports_upward_or_in_a_cycle():
    graph = _imports()
    found = {
        (a, b)
        for a, deps in graph.items()
        for b in deps
        if b in RANK and (RANK[b] > RANK[a] or a in graph[b])
    }
    assert found - KNOWN == set(), f"new imports against the layers or in a cycle: {sorted(found - KNOWN)}"
    assert KNOWN - found == set(), f"gone, remove from KNOWN: {sorted(KNOWN - found)}"
