"""A stop request that a long loop can honour at a safe point: Ctrl-C (SIGINT) or SIGTERM as a flag.

Library code takes a ``stop`` object (anything with ``is_set()``, a :class:`threading.Event` for one)
and checks it where its state is consistent; only entry points (a command line, a Ray task) turn
signals into that flag, with :func:`stop_on_signals`, or into :class:`KeyboardInterrupt`, with
:func:`interrupt_on_signals`; both restore the previous handlers on exit.
A second signal while the first is being honoured raises :class:`KeyboardInterrupt` at once.
"""
from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator


class Interrupted(KeyboardInterrupt):
    """A loop stopped at a safe point on request; its state was saved (the message says where)."""


@contextlib.contextmanager
def stop_on_signals(signals: tuple[int, ...] = (signal.SIGINT, signal.SIGTERM)) -> Iterator[threading.Event]:
    """An event set by the first of ``signals`` (handlers installed for the block, restored after).

    Outside the main thread (where Python cannot install handlers) the event is returned unconnected."""
    event = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield event
        return
    previous = {s: signal.getsignal(s) for s in signals}

    def handler(signum, frame):
        if event.is_set():  # the second one: stop now
            raise KeyboardInterrupt
        event.set()

    try:
        for s in signals:
            signal.signal(s, handler)
        yield event
    finally:
        for s, h in previous.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)


@contextlib.contextmanager
def interrupt_on_signals(signals: tuple[int, ...] = (signal.SIGINT, signal.SIGTERM)) -> Iterator[None]:
    """Each of ``signals`` raises :class:`KeyboardInterrupt` in the main thread for the block, whatever
    disposition the process inherited: a shell without job control starts background commands with SIGINT
    ignored, and a scheduler or ``kill`` stops with SIGTERM; a command line that saves its work on Ctrl-C
    saves it on these too. Outside the main thread it changes nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.getsignal(s) for s in signals}

    def handler(signum, frame):
        raise KeyboardInterrupt(signal.Signals(signum).name)

    try:
        for s in signals:
            signal.signal(s, handler)
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)
