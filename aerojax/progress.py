"""A one-line progress display for the host loop (stderr; redrawn in place on a terminal,
otherwise one line at most every `every_s` seconds)."""

from __future__ import annotations

import sys
import time


def _fmt_time(s: float) -> str:
    s = int(max(s, 0))
    return f"{s // 3600}h{s // 60 % 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


class Progress:
    """Shows episodes done, active runs, episodes/s (all runs), best recent mean return, elapsed
    time and the ETA. The first chunk includes the compilation of the programs: `compiling` says so
    before it, and rates and the ETA are measured from the chunks after it (the first line says
    "ETA after the next chunk"). The first measured estimate of a whole training longer than
    `warn_s` (an hour) gets one warning line with it (every run trains the whole budget: an
    upper bound where early stopping ends runs sooner). `clock`: seconds (time.perf_counter)."""

    def __init__(self, total_episodes: int, runs: int, label: str = "train", every_s: float = 10.0,
                 stream=None, enabled: bool = True, warn_s: float = 3600.0, clock=time.perf_counter):
        self.total, self.runs, self.label = total_episodes, runs, label
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.every_s, self.enabled, self.warn_s, self.clock = every_s, enabled, warn_s, clock
        self.t0 = clock()
        self.last = -1e9
        self.first = None
        self.warned = False

    def compiling(self, what: str = "the training programs") -> None:
        """A line before the first chunk: the programs are being compiled (seconds to a minute)."""
        if self.enabled:
            print(f"[{self.label}] compiling {what} (the first chunk includes it; rates and ETA follow it)",
                  file=self.stream, flush=True)

    def update(self, episode: int, active: int, run_episodes: int, best_return: float, final: bool = False,
               note: str = "") -> str:
        """episode: episodes done by the longest-running run; run_episodes: episodes simulated in
        total by runs that were active; best_return: best mean return of the last 100 episodes;
        note: shown after it (the last periodic evaluation)."""
        now = self.clock()
        if self.first is None:  # the first chunk includes compilation: rates start after it
            self.first = (now, run_episodes)
        dt = now - self.t0
        t1, e1 = self.first
        measured = now > t1 and run_episodes > e1
        rate = (run_episodes - e1) / (now - t1) if measured else run_episodes / max(dt, 1e-9)
        remaining = (self.total - episode) * active
        eta = "ETA after the next chunk" if not measured else \
            "ETA <= " + (_fmt_time(remaining / rate) if rate > 0 else "n/a")
        best = "n/a" if best_return != best_return else f"{best_return:.1f}"
        speed = f"{rate:.0f} episodes/s" + ("" if measured else " (incl. compilation)")
        line = (f"[{self.label}] episode {episode}/{self.total} | active runs {active}/{self.runs} | "
                f"{speed} | best mean return {best} | " + (f"{note} | " if note else "") +
                f"{'done in ' + _fmt_time(dt) if final else 'elapsed ' + _fmt_time(dt) + ' | ' + eta}")
        if measured and rate > 0 and not final and not self.warned:
            self.warned = True
            whole = dt + remaining / rate
            if whole > self.warn_s and self.enabled:
                print(("\n" if self.tty else "") + f"[{self.label}] warning: at the measured {rate:.3g} episodes/s "
                      f"this budget takes up to {_fmt_time(whole)} ({self.total} episodes x {active} runs); "
                      "Ctrl-C saves the state (--resume continues), --episodes N shortens it", file=self.stream,
                      flush=True)
        if self.enabled and (final or self.tty or now - self.last >= self.every_s):
            end = "\n" if final or not self.tty else ""
            print(("\r" if self.tty else "") + line, end=end, file=self.stream, flush=True)
            self.last = now
        return line
