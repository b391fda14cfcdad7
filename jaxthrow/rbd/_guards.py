"""Run-time checks of values, raised in the compiled program or returned from it as flags.

A public function checks its values with :func:`error_if` / :func:`branched_error_if`: an ``eqx.error_if``,
whose message the caller sees as a run-time error. Within :func:`collect` (the pipeline, while it traces one of
its compiled stages) the same checks are not raised in the program but collected: the stage returns them as
:class:`Flags` beside its results, and the host raises a flagged check's message (:meth:`Flags.raise_any`).
The reason: an ``eqx.error_if`` is a host callback, and JAX never writes a program that holds one to its
persistent compilation cache (:mod:`jaxthrow._cache`), so without this every run would compile the pipeline
afresh. Each check is written once, where the function it guards is; the two modes only decide who raises it.

A collected predicate is reduced over every ``vmap`` axis (``unvmap_any``, as ``eqx.error_if`` does): a flag
says that some trial of a vmapped chunk failed. A check inside a ``lax.scan`` or ``while_loop`` body, or inside
a nested ``jit``, cannot be collected (its value does not exist outside that body): tracing fails with JAX's
``UnexpectedTracerError``, never a missed check; such a function returns its own flags (as
:func:`jaxthrow.simulate.resimulate` does) and re-raises them outside with :func:`reraise`.
"""

from __future__ import annotations

import contextlib
import contextvars

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from equinox.internal import unvmap_any, unvmap_max

_FOUND = contextvars.ContextVar("found", default=None)


class Flags(eqx.Module):
    """The checks collected while a compiled stage was traced: ``bad[i] ()`` whether check ``i`` failed (in any
    trial of a vmapped chunk), ``index[i] ()`` which of its ``messages[i]`` applies."""

    bad: tuple
    index: tuple
    messages: tuple = eqx.field(static=True)

    def failed(self) -> str | None:
        """The message of the first failed check (concrete flags), or ``None``."""
        for bad, index, messages in zip(self.bad, self.index, self.messages):
            if bool(np.any(np.asarray(bad))):
                return messages[int(np.max(np.asarray(index)))]
        return None

    def raise_any(self, where: str | None = None, error: type[Exception] = ValueError):
        """Raise ``error(f"{where}: {message}")`` for the first failed check (concrete flags)."""
        msg = self.failed()
        if msg is not None:
            raise error(msg if where is None else f"{where}: {msg}")


def collecting() -> bool:
    """Whether checks are being collected (inside :func:`collect`), not raised."""
    return _FOUND.get() is not None


@contextlib.contextmanager
def collect():
    """Within, :func:`error_if` and :func:`branched_error_if` record their predicates instead of raising them in
    the program; yields a :class:`Flags` factory: call it, inside the traced function, for the flags to return."""
    found: list = []
    token = _FOUND.set(found)
    try:
        yield lambda: Flags(
            tuple(f[0] for f in found), tuple(f[1] for f in found), tuple(f[2] for f in found)
        )
    finally:
        _FOUND.reset(token)


@contextlib.contextmanager
def raised():
    """Within, checks are raised in the program (``eqx.error_if``) even inside :func:`collect`."""
    token = _FOUND.set(None)
    try:
        yield
    finally:
        _FOUND.reset(token)


def branched_error_if(x, pred, index, messages):
    """``x``, checked: ``messages[index]`` where ``pred`` (``eqx.branched_error_if``), or, within :func:`collect`,
    ``pred`` and ``index`` recorded for the host."""
    found = _FOUND.get()
    if found is None:
        return eqx.branched_error_if(x, pred, index, list(messages))
    if not isinstance(pred, jax.core.Tracer):  # concrete: decided now (eqx would still stage a callback)
        if not np.any(np.asarray(pred)):
            return x
        if not isinstance(index, jax.core.Tracer):
            raise ValueError(messages[int(np.max(np.asarray(index)))])  # a value's check
    found.append((unvmap_any(jnp.asarray(pred)), unvmap_max(jnp.asarray(index)), tuple(messages)))
    return x


def error_if(x, pred, message: str):
    """``x``, checked: ``message`` where ``pred`` (``eqx.error_if``), or, within :func:`collect`, ``pred``
    recorded for the host."""
    return branched_error_if(x, pred, 0, (message,))


def reraise(x, flags: Flags):
    """``x``, checked by ``flags`` returned from a nested compiled function (:func:`branched_error_if` each)."""
    for bad, index, messages in zip(flags.bad, flags.index, flags.messages):
        x = branched_error_if(x, bad, index, messages)
    return x


def raise_checks(checks, where: str | None = None, error: type[Exception] = ValueError):
    """Raise ``error(f"{where}: {message}")`` for the first of ``checks``, ``(failed, message)`` pairs on concrete
    arrays, that failed: a caller's own check of its NumPy inputs before a compiled call (the same pairs that the
    function it calls raises in its program, e.g. :func:`jaxthrow.ik.input_checks`)."""
    for bad, message in checks:
        if bool(np.any(np.asarray(bad))):
            raise error(message if where is None else f"{where}: {message}")
