"""Interruption of a training: the signals it saves on (Ctrl-C, SIGTERM, SIGHUP: `InterruptGuard`),
the exit status it ends with (`exit_status`), an evaluation's signals (`RaiseOnSignal`), and the test hook that interrupts it at a chosen
chunk ($AEROJAX_TEST_SIGNAL: `SelfSignal`)."""

from __future__ import annotations

import os
import signal
import sys

from aerojax import callbacks

SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name))
"""The signals a training saves on: Ctrl-C, and what Slurm, systemd, Kubernetes and `timeout` send first."""


class Interrupted(KeyboardInterrupt):
    """A training stopped by signal `signum` after saving its state (exit status 128 + signum)."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def exit_status(exc: BaseException) -> int:
    """The conventional exit status of an interrupted training: 128 + the signal (130 for Ctrl-C)."""
    return 128 + getattr(exc, "signum", signal.SIGINT)


def signal_name(signum: int) -> str:
    """How a signal is named to the user: "Ctrl-C" for SIGINT, else its name (SIGTERM, SIGHUP)."""
    return "Ctrl-C" if signum == signal.SIGINT else signal.Signals(signum).name


class _Handling:
    """Context manager: `_handler` handles SIGNALS for the block; the previous handlers are
    restored on exit."""

    _old: dict = {}

    def _handler(self, signum, frame):  # pragma: no cover (each subclass has its own)
        raise NotImplementedError

    def __enter__(self):
        self._old = {sig: signal.signal(sig, self._handler) for sig in SIGNALS}
        return self

    def __exit__(self, *exc) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


class InterruptGuard(_Handling):
    """Context manager: the first SIGINT, SIGTERM or SIGHUP sets `requested` and `signum` (the loop
    finishes its chunk, saves and stops); a second one raises KeyboardInterrupt at once. The
    previous handlers are restored on exit."""

    def __init__(self, label: str):
        self.label, self.requested, self.signum = label, False, None

    def _handler(self, signum, frame):
        if self.requested:
            raise KeyboardInterrupt
        self.requested, self.signum = True, signum
        print(f"\n[{self.label}] {signal_name(signum)}: saving after this chunk (again to abort without saving)",
              file=sys.stderr)


class RaiseOnSignal(_Handling):
    """Context manager for work with nothing to save part way (an evaluation): SIGINT, SIGTERM and
    SIGHUP raise Interrupted(signum) at once, where Python's default would only do so for SIGINT
    (SIGTERM would end the process without a word). The previous handlers are restored on exit."""

    def _handler(self, signum, frame):
        raise Interrupted(signum)


TEST_SIGNAL_ENV = "AEROJAX_TEST_SIGNAL"
"""For tests of interruption: "K:NAME" (e.g. "15:SIGKILL") makes a training send itself signal NAME
right after chunk K's recorders ran (its checkpoint, when one is due, written), so a test kills or
interrupts it at a chunk of its choosing instead of polling for one."""


class SelfSignal(callbacks.Callback):
    """The recorder of $AEROJAX_TEST_SIGNAL (TEST_SIGNAL_ENV): after chunk `at` (1-based, counted
    over the whole training) it sends this process `signum`."""

    def __init__(self, at: int, signum: int):
        self.at, self.signum = at, signum

    @staticmethod
    def from_env(value: str | None) -> "SelfSignal | None":
        """The recorder that $AEROJAX_TEST_SIGNAL asks for; None when unset; ValueError when malformed."""
        if not value:
            return None
        chunk, _, name = value.partition(":")
        if not chunk.isdigit() or int(chunk) < 1 or not hasattr(signal, name):
            raise ValueError(f"${TEST_SIGNAL_ENV}: got {value!r}; expected CHUNK:SIGNAL, e.g. 15:SIGKILL")
        return SelfSignal(int(chunk), int(getattr(signal, name)))

    def chunk(self, e0, outs, state, prog) -> None:
        """Send the signal after chunk `at`."""
        if prog.next_chunk == self.at:
            os.kill(os.getpid(), self.signum)
