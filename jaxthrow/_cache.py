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

import os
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
