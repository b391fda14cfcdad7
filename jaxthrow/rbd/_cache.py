"""JAX's persistent compilation cache, in the user's cache folder, so that a second run does not compile.

Where (first that applies): ``$JAXTHROW_CACHE_DIR`` (``off``, ``0``, ``false``, ``none`` or empty: no cache);
else ``$XDG_CACHE_HOME/jaxthrow/jax``; else ``~/.cache/jaxthrow/jax``. The command line's ``--cache-dir DIR``
(``off``) sets ``JAXTHROW_CACHE_DIR`` for its own run. Set on import of :mod:`jaxthrow`, before any JAX
computation, unless the process has already chosen a cache (``jax_compilation_cache_dir`` set).

An entry is keyed by JAX's hash of the lowered program (the traced computation, its shapes and dtypes and the
constants folded into it, e.g. the subjects' common structure), the jax and jaxlib versions, the XLA flags
(``XLA_FLAGS``, the two this package sets included) and the device; any change to one of those misses the
cache and compiles afresh (old entries stay until deleted: the folder may be removed at any time).
"""

from __future__ import annotations

import hashlib
import json
import os
import threading
from pathlib import Path

OFF = ("", "off", "0", "false", "none", "no")
ENV = "JAXTHROW_CACHE_DIR"


def cache_dir(environ=None) -> Path | None:
    """The cache folder the environment asks for (module docstring), or ``None`` where it is off."""
    env = os.environ if environ is None else environ
    if ENV in env:
        value = env[ENV].strip()
        return None if value.lower() in OFF else Path(value).expanduser()
    base = env.get("XDG_CACHE_HOME", "").strip()
    root = Path(base).expanduser() if base else Path("~").expanduser() / ".cache"
    return root / "jaxthrow" / "jax"


def enable(path: str | os.PathLike | None = None) -> Path | None:
    """Point JAX's persistent compilation cache at ``path`` (default :func:`cache_dir`); returns the folder,
    or ``None`` where it is off or the folder cannot be created. Every compilation is cached (no minimum
    compile time): the pipeline's many small programs add up."""
    import jax

    folder = cache_dir() if path is None else Path(path)
    if folder is None:
        return None
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return folder


def disable():
    """No persistent compilation cache for this process (before its first compilation)."""
    import jax

    jax.config.update("jax_enable_compilation_cache", False)
    jax.config.update("jax_compilation_cache_dir", None)


def configure(value: str) -> Path | None:
    """The command line's ``--cache-dir``: a folder, or ``off`` (and the like, :data:`OFF`) for none."""
    folder = cache_dir({ENV: value})
    if folder is None:
        disable()
        return None
    return enable(folder)


# Exported programs (jax.export): the pipeline's stages 6-8 traced once, kept serialized beside JAX's cache.
EXPORTED = "exported"  # the subfolder of the cache folder
_SOURCE: list[str] = []
_LOCK = threading.Lock()
_PROGRAMS: dict = {}


def source_hash() -> str:
    """SHA-256 of the package's Python source: every ``*.py`` file under ``jaxthrow/``, by path and content."""
    if not _SOURCE:
        h = hashlib.sha256()
        root = Path(__file__).parents[1]  # jaxthrow/, above this module's jaxthrow/rbd/
        for p in sorted(root.rglob("*.py")):
            h.update(p.relative_to(root).as_posix().encode() + b"\0" + p.read_bytes() + b"\0")
        _SOURCE.append(h.hexdigest())
    return _SOURCE[0]


def exported_key(name: str, args, key) -> str:
    """The file key of an exported program (:func:`exported`): a hash of everything that changes what is traced --
    the jax, jaxlib and equinox versions, the package's source (:func:`source_hash`), float64, ``EQX_ON_ERROR``,
    the shapes and dtypes of ``args``, and ``key`` (the caller's static arguments, by ``repr``)."""
    import equinox
    import jax
    import jaxlib

    parts = (
        name,
        jax.__version__,
        jaxlib.__version__,
        equinox.__version__,
        source_hash(),
        bool(jax.config.jax_enable_x64),
        os.environ.get("EQX_ON_ERROR", ""),
        tuple((tuple(a.shape), str(a.dtype)) for a in args),
        key,
    )
    return hashlib.sha256(repr(parts).encode()).hexdigest()[:40]


def exported(name: str, fn, args, key=()):
    """``fn`` as a compiled function of the arrays ``args``, traced at most once per :func:`exported_key` and
    kept: ``call(*args) -> (out, meta)``.

    ``fn(*args)`` returns ``(out, meta)``: ``out`` a tuple of arrays, ``meta`` JSON-able facts known once it is
    traced (e.g. the messages of the checks whose flags ``out`` holds). With a cache folder (JAX's,
    :func:`enable`), the traced and lowered program is serialized (``jax.export``) into its ``exported/``
    subfolder, so that a later process neither traces it nor (JAX's cache) compiles it; a file that cannot be read
    (written by a process that was killed, or by another version) is traced afresh and replaced. Without one,
    without the ``flatbuffers`` package (which serialization needs), or for a program that holds a host callback
    (an ``eqx.error_if``; JAX cannot serialize it), ``jax.jit(fn)``, traced in every process."""
    k = exported_key(name, args, key)
    with _LOCK:
        if k not in _PROGRAMS:
            _PROGRAMS[k] = _load_or_export(name, k, fn, args)
    program, meta = _PROGRAMS[k]
    return lambda *a: (program(*a), meta)


def _load_or_export(name, k, fn, args):
    import jax

    folder = jax.config.jax_compilation_cache_dir if jax.config.jax_enable_compilation_cache else None
    path = Path(folder) / EXPORTED / f"{name}-{k}.bin" if folder and _serializable() else None
    if path is not None and path.is_file():
        try:
            blob = path.read_bytes()
            n = int.from_bytes(blob[:8], "little")
            meta = json.loads(blob[8 : 8 + n])
            return jax.jit(jax.export.deserialize(bytearray(blob[8 + n :])).call), meta
        except Exception:  # any unreadable file: traced afresh and replaced below
            pass
    found = []

    def traced(*a):
        out, meta = fn(*a)
        found.append(meta)
        return tuple(out)

    if path is None:
        call = jax.jit(traced)
        call.trace(*args)  # fills found
        return call, found[0]
    specs = [jax.ShapeDtypeStruct(a.shape, a.dtype) for a in args]
    jitted = jax.jit(traced)
    try:
        program = jax.export.export(jitted)(*specs)
        blob = bytes(program.serialize())
    except NotImplementedError:  # a host callback (eqx.error_if) in it: not kept, traced every run
        return jitted, found[0]
    meta = json.loads(json.dumps(found[0]))  # as a later process will read it
    head = json.dumps(found[0]).encode()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
        tmp.write_bytes(len(head).to_bytes(8, "little") + head + blob)
        os.replace(tmp, path)
    except OSError:
        pass
    return jax.jit(program.call), meta


def _serializable() -> bool:
    """Whether ``jax.export`` can serialize here (it needs the ``flatbuffers`` package)."""
    try:
        import flatbuffers  # noqa: F401  (imported only to learn whether it is installed)
    except ImportError:
        return False
    return True
