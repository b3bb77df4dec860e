"""The signals that stop a real-time loop on a plant (aerojax.deploy.run_loop) with its 0 V.

    with stopsignals.raised():            # SIGTERM, SIGHUP: Stopped; Ctrl-C: KeyboardInterrupt
        deploy.run_loop(ctrl, io)         # its `finally` writes 0 V and disables the amplifier

Python's default ends the process on SIGTERM (what `kill`, systemd and a closing lab session
send) without running any `finally`, so the rotors would keep their last voltage. Inside `raised`
each of these signals raises once; later ones are ignored until the block ends, so a second
Ctrl-C cannot cut the 0 V and the disable short. The standard library alone (deploy imports it).
"""

from __future__ import annotations

import contextlib
import signal

SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))


class Stopped(KeyboardInterrupt):
    """The loop stopped by signal `signum` (SIGTERM, SIGHUP): exit status 128 + signum."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def exit_status(exc: KeyboardInterrupt) -> int:
    """128 + the signal that stopped the loop (130 for Ctrl-C)."""
    return 128 + getattr(exc, "signum", signal.SIGINT)


@contextlib.contextmanager
def raised():
    """For the block: the first SIGTERM or SIGHUP raises Stopped, the first Ctrl-C KeyboardInterrupt;
    after it all of SIGNALS are ignored; the previous handlers are restored on exit. In the main
    thread only (Python runs signal handlers there)."""

    def raise_once(signum, frame):
        for s in SIGNALS:
            signal.signal(s, signal.SIG_IGN)
        raise KeyboardInterrupt if signum == signal.SIGINT else Stopped(signum)

    old = {s: signal.signal(s, raise_once) for s in SIGNALS}
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
