"""A logged experiment: read and check the CSV that `python -m aerojax.deploy --log` (and
`python -m aerojax.identify --excite`) writes, and write one.

The log is a CSV file with a header row; the columns used are

    t          time of the control instant (s), strictly increasing
    alpha      the measured pitch at t (rad, 0 = level)
    alpha_dot  the measured pitch rate at t (rad/s); optional: absent (or every cell empty or nan)
               when the rate is not measured
    voltage    the voltage applied from t to the next row's t (V): a zero-order hold

and any other column (d_hat, lateness, ...) is ignored. `check` refuses, with one line
(IdentifyError: `--log: got ...; expected ...`), a log from which the pitch model cannot be
identified: missing columns, non-finite values, times that do not increase, too short, no
excitation (a constant voltage or pitch) or saturated throughout.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math

import numpy as np

from aerojax import atomic

COLUMNS = ("t", "alpha", "voltage")
"""The columns a log must have (alpha_dot is optional)."""
DEPLOY_COLUMNS = ("t", "alpha", "alpha_dot", "d_hat", "voltage", "lateness")
"""The columns aerojax.deploy.run_loop logs, in its order (what `write` writes)."""
MIN_SAMPLES = 50
MIN_DURATION = 10.0
"""The shortest log fitted: 50 samples over 10 s (two segments of the default 5 s)."""
MIN_PITCH_RANGE = 0.05
"""The smallest pitch range (max - min, rad) that counts as excited: about 23 encoder counts of
the AERO 2 (2880 per revolution); omega0_sq is seen through the variation of sin(alpha)."""


class IdentifyError(ValueError):
    """A log (or an option) that cannot identify the model: one line, `--log: got ...; expected ...`."""


@dataclasses.dataclass(frozen=True)
class Log:
    """A logged experiment: t (N,) s, alpha (N,) rad, alpha_dot (N,) rad/s or None (not
    measured), voltage (N,) V held from t[k] to t[k+1]; `path` where it was read."""

    t: np.ndarray
    alpha: np.ndarray
    alpha_dot: np.ndarray | None
    voltage: np.ndarray
    path: str = ""

    @property
    def samples(self) -> int:
        """The number of rows N."""
        return int(self.t.size)

    @property
    def duration(self) -> float:
        """t[-1] - t[0] (s)."""
        return float(self.t[-1] - self.t[0]) if self.t.size else 0.0

    def without_rate(self) -> Log:
        """The same log with the rate unmeasured."""
        return dataclasses.replace(self, alpha_dot=None)


def _fail(got: str, expected: str) -> IdentifyError:
    return IdentifyError(f"--log: got {got}; expected {expected}")


def read(path) -> Log:
    """The Log in the CSV file at `path` (IdentifyError when unreadable or columns are missing;
    `check` for the rest)."""
    try:
        with open(path, newline="") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise _fail(f"{str(path)!r} ({exc.strerror or exc})", "a CSV log written by python -m aerojax.deploy --log "
                    "or python -m aerojax.identify --excite") from None
    except (UnicodeDecodeError, csv.Error):
        raise _fail(f"{str(path)!r} (not a text CSV file)", "a CSV log with a header row") from None
    header = [h.strip() for h in rows[0]] if rows else []
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise _fail(f"columns {', '.join(header) or '(none)'} in {str(path)!r}",
                    f"{', '.join(COLUMNS)} (alpha_dot optional); missing {', '.join(missing)}")
    body = [r for r in rows[1:] if r]
    cols = {}
    for name in (*COLUMNS, "alpha_dot"):
        if name not in header:
            continue
        j = header.index(name)
        try:  # an empty alpha_dot cell is an unmeasured rate
            cols[name] = np.array([float(r[j]) if r[j].strip() or name != "alpha_dot" else math.nan for r in body],
                                  np.float64)
        except (ValueError, IndexError):
            raise _fail(f"a row without a number for {name} in {str(path)!r}", "one number per column in every "
                        "row") from None
    rate = cols.get("alpha_dot")
    if rate is not None and rate.size and np.all(np.isnan(rate)):
        rate = None  # a column of empty or nan cells: the rate was not measured
    return Log(t=cols["t"], alpha=cols["alpha"], alpha_dot=rate, voltage=cols["voltage"], path=str(path))


def check(log: Log, v_max: float | None = None) -> Log:
    """`log` itself when it can identify the model; else IdentifyError (one line). `v_max` (V):
    the amplifier limit (None: the largest |V| of the log counts as the limit)."""
    for name in ("t", "alpha", "alpha_dot", "voltage"):
        x = getattr(log, name)
        if x is not None and not np.all(np.isfinite(x)):
            k = int(np.argmin(np.isfinite(x)))
            raise _fail(f"{name} = {x[k]:.6g} at row {k + 1}", "finite numbers in every row")
    steps = np.diff(log.t)
    if np.any(steps <= 0):
        k = int(np.argmax(steps <= 0)) + 1
        raise _fail(f"t = {log.t[k]:.6g} s at row {k + 1} after t = {log.t[k - 1]:.6g} s", "strictly increasing times")
    if log.samples < MIN_SAMPLES or log.duration < MIN_DURATION:
        raise _fail(f"{log.samples} samples over {log.duration:.3g} s",
                    f"at least {MIN_SAMPLES} samples over at least {MIN_DURATION:g} s")
    v = log.voltage
    if np.ptp(v) == 0.0:
        raise _fail(f"a constant voltage ({v[0]:g} V throughout)", "a varying voltage: an excitation "
                    "(python -m aerojax.identify --excite)")
    limit = float(np.max(np.abs(v))) if v_max is None else float(v_max)
    if np.all(np.abs(v) >= limit * (1.0 - 1e-9)):
        raise _fail(f"|V| at the limit {limit:g} V in every sample (saturated throughout)", "samples inside the "
                    "voltage limit")
    spread = float(np.ptp(log.alpha))
    if spread < MIN_PITCH_RANGE:
        raise _fail(f"a pitch range of {spread:.3g} rad", f"a pitch that varies by at least {MIN_PITCH_RANGE:g} rad "
                    "(an excitation over the operating range: python -m aerojax.identify --excite)")
    return log


def load(path, v_max: float | None = None) -> Log:
    """read(path) checked (`check`)."""
    return check(read(path), v_max)


def write(path, result: dict) -> None:
    """Write the log of aerojax.deploy.run_loop's `result` (its "columns" and "log") as CSV, in the
    format `python -m aerojax.deploy --log` writes (atomically)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(result["columns"])
    w.writerows(np.asarray(result["log"]).tolist())
    atomic.write_text(path, buf.getvalue())

