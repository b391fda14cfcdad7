"""``docs/api.md`` against the code: every name it documents exists, every documented call signature names the
parameters the function takes (in order), and every name in ``jaxthrow.__all__`` is documented. The page is
written by hand (it groups, explains and cross-references); this test keeps it from drifting."""

import importlib
import inspect
import re
from pathlib import Path

import pytest

import jaxthrow as jt

API = Path(__file__).resolve().parents[1] / "docs" / "api.md"


def _split_top(text: str, sep: str) -> list[str]:
    """``text`` split at ``sep`` outside brackets and quotes."""
    out, depth, cur, quote = [], 0, "", None
    for i, ch in enumerate(text):
        if quote:
            quote = None if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch in "([{":
            depth += 1
        elif ch in ")]}":
            depth -= 1
        elif depth == 0 and text.startswith(sep, i):
            out.append(cur)
            cur = ""
            continue
        cur += ch
    return [s for s in (x.strip() for x in [*out, cur]) if s]


def _params(signature: str) -> list[str] | None:
    """The parameter names of a documented call ``(a, b=1, *, c=None) -> ...``; None if it is not one."""
    if not signature.startswith("("):
        return None
    depth = 0
    for end, ch in enumerate(signature):  # noqa: B007  (end is the loop's result, used after it)
        depth += ch == "("
        depth -= ch == ")"
        if depth == 0:
            break
    names = []
    for p in _split_top(signature[1:end], ","):
        if p in ("*", "/", "...") or p.startswith("**") or p.startswith("*"):
            continue
        m = re.match(r"[A-Za-z_][A-Za-z_0-9]*", p)
        names.append(m.group(0) if m else None)  # a placeholder such as {name: (3,)}: any name
    return names


def _rows():
    """(line, [names], [signature per name]) of each table row of the page whose first cell names code: the
    signature cell holds one call for all names, or one per name separated by ``;`` (None: not a call)."""
    rows = []
    for n, line in enumerate(API.read_text().splitlines(), 1):
        if not line.startswith("| `"):
            continue
        cells = _split_top(line.replace("\\|", "/").strip().strip("|"), "|")
        names = re.findall(r"`([^`]+)`", cells[0])
        parts = [re.match(r"`(\([^`]*)`", p) for p in _split_top(cells[1], ";")]
        sigs = [m.group(1) if m else None for m in parts]
        if len(sigs) == 1:
            sigs = sigs * len(names)
        assert len(sigs) == len(names), f"docs/api.md:{n}: {len(names)} names, {len(sigs)} signatures"
        rows.append((n, names, sigs))
    return rows


def _resolve(name: str, prefix: str | None):
    """The object ``name`` documents: ``jt.<name>``, else ``jaxthrow.<module>.<attr>``, else under the row's first
    name's module (``calibration.parameters, with_parameters``)."""
    parts = name.split(".")
    candidates = [(jt, parts)]
    if len(parts) > 1:
        try:
            candidates.append((importlib.import_module(f"jaxthrow.{parts[0]}"), parts[1:]))
        except ImportError:
            pass
    if prefix is not None and len(parts) == 1:
        candidates.append((importlib.import_module(f"jaxthrow.{prefix}"), parts))
    for obj, rest in candidates:
        try:
            for p in rest:
                obj = getattr(obj, p)
            return obj
        except AttributeError:
            continue
    raise AttributeError(name)


ROWS = _rows()


def test_the_page_has_rows():
    assert len(ROWS) > 60, len(ROWS)


@pytest.mark.parametrize("line,names,sigs", ROWS, ids=[f"api.md:{r[0]}" for r in ROWS])
def test_documented_names_exist_with_their_signatures(line, names, sigs):
    prefix = names[0].split(".")[0] if "." in names[0] and not names[0][0].isupper() else None
    for name, signature in zip(names, sigs):
        obj = _resolve(name, prefix)  # AttributeError: documented, but not in the code
        if signature is None or not callable(obj):
            continue
        documented = _params(signature)
        sig = inspect.signature(obj)
        actual = [p.name for p in sig.parameters.values() if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]
        if inspect.isclass(obj) or (actual and actual[0] == "self"):
            actual = [a for a in actual if a != "self"]
        ours = [a if d is None else d for d, a in zip(documented, actual)]
        assert ours == actual[: len(documented)], (f"docs/api.md:{line}: {name}", documented, actual)
        required = [
            p.name
            for p in sig.parameters.values()
            if p.default is p.empty
            and p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)
            and p.name != "self"
        ]
        missing = [r for r in required if r not in ours]
        assert not missing, (
            f"docs/api.md:{line}: {name} takes required {missing}, not documented",
            documented,
        )


def test_every_public_name_is_documented():
    """Each name of ``jt.__all__`` is on the page (a type may appear only as a documented return); each
    module has rows of its own (``sensitivity.release_speed``)."""
    text = API.read_text()
    missing = []
    for n in jt.__all__:
        pattern = rf"`{n}\.\w+" if inspect.ismodule(getattr(jt, n)) else rf"\b{re.escape(n)}\b"
        if not re.search(pattern, text):
            missing.append(n)
    assert not missing, missing
