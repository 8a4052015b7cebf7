"""SIGTERM and SIGINT as exceptions in the main thread, so that cleanup (``finally``) runs.

:func:`stop_signals_raise` installs the handler; :func:`hold_signals` and
:func:`release_signals` bracket a region where a stop waits (numba's
compiler, see :mod:`.jit_cache`).  The state below is the process's own: a
signal handler and the unraisable hook are process-wide, so is what they
share.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading


class Terminated(BaseException):
    """SIGTERM arrived; raised in the main thread so that cleanup (``finally``) runs.

    A BaseException, as KeyboardInterrupt is, so that ``except Exception`` does not swallow it.
    """


# SIGTERM raises Terminated, SIGINT KeyboardInterrupt (as Python's own handler does).  Raised
# where Python cannot pass it on (a ctypes callback, such as llvmlite's object cache while numba
# compiles; a __del__), the exception is reported to sys.unraisablehook and dropped: ours prints
# nothing and has the signal sent again this long after, when the main thread is elsewhere.
# Raised halfway through making an object (llvmlite's, inside numba's compiler), it leaves one
# whose __del__ fails later: once a stop has begun, the process is ending, and such reports
# are dropped too, to the end of the process.
#
# Where raising is safe but leaves a library unusable, the signal is held instead: numba's
# compiler (the listener in runtime.jit_cache) is not safe against an exception
# from anywhere, and one dropped in llvmlite's object-cache callback leaves a compiled module
# without its object code, which numba's cache then fails on ("no compiled object yet").  A
# signal held while the main thread compiles raises when the outermost compile ends (seconds,
# on a cold cache); the same signal a second time raises at once.
REDELIVER_AFTER_S = 0.01
_RAISES = {signal.SIGTERM: Terminated, signal.SIGINT: KeyboardInterrupt}
_in_unraisable_hook = False
_stopping = False
_held_depth = 0  # the main thread's nesting in held regions
_held: list[int] = []  # the signals that arrived there, first first


def raise_for_signal(signum, frame):
    """The handler of SIGTERM and SIGINT: raise Terminated or KeyboardInterrupt in the main
    thread (within our unraisable hook, where a raise would be dropped, send the signal again;
    in a held region, keep it for the region's end)."""
    if _in_unraisable_hook:
        _redeliver(signum)
        return
    if _held_depth and signum not in _held:  # the same signal again: at once, as asked twice
        _held.append(signum)
        return
    _raise(signum)


def _raise(signum: int) -> None:
    global _stopping
    _stopping = True
    raise _RAISES[signum]()


def hold_signals() -> None:
    """Enter a region where the stop signals wait (main thread only; elsewhere nothing)."""
    global _held_depth
    if threading.current_thread() is threading.main_thread():
        _held_depth += 1


def release_signals() -> None:
    """Leave a region entered by :func:`hold_signals`; leaving the outermost one raises for the
    first signal held in it, if any."""
    global _held_depth
    if threading.current_thread() is not threading.main_thread() or _held_depth == 0:
        return
    _held_depth -= 1
    if _held_depth == 0 and _held:
        signum = _held[0]
        _held.clear()
        if signal.getsignal(signum) is raise_for_signal:
            _raise(signum)


def _redeliver(signum: int) -> None:
    timer = threading.Timer(REDELIVER_AFTER_S, os.kill, (os.getpid(), signum))
    timer.daemon = True
    timer.start()


def _hook_for(previous):
    def hook(unraisable):
        global _in_unraisable_hook
        signum = next((s for s, kind in _RAISES.items() if isinstance(unraisable.exc_value, kind)), None)
        if signum is not None and signal.getsignal(signum) is raise_for_signal:
            _in_unraisable_hook = True
            try:
                _redeliver(signum)
            finally:
                _in_unraisable_hook = False
        elif not _stopping:
            previous(unraisable)
    return hook


@contextlib.contextmanager
def stop_signals_raise():
    """While inside, SIGTERM raises Terminated and SIGINT KeyboardInterrupt in the main thread
    (elsewhere: no change), so that ``finally`` blocks run.

    SIGINT is taken over only where Python's own handler has it (not where it is ignored).  A
    signal that arrives where its exception cannot propagate is not lost: it is sent again a
    moment later; one that arrives while numba compiles waits for the compile to end, unless
    it comes twice (see :func:`raise_for_signal`).  Once a signal has raised, the process is
    ending, and the errors of destructors it interrupted are not reported."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous_hook = sys.unraisablehook
    sys.unraisablehook = _hook_for(previous_hook)
    previous = {signal.SIGTERM: signal.signal(signal.SIGTERM, raise_for_signal)}
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        previous[signal.SIGINT] = signal.signal(signal.SIGINT, raise_for_signal)
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        if not _stopping:  # else the destructors the stop interrupted run at the process's end
            sys.unraisablehook = previous_hook
