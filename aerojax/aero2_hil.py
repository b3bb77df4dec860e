"""The AERO 2 behind deploy.PlantIO, through Quanser's HIL API (`quanser.hardware.HIL`, board type
"quanser_aero2_usb"): NumPy and that API alone, imported only when an Aero2HIL is made.

    io = Aero2HIL(v_max=18.0)      # DeviceError (one line) when quanser.hardware is missing
    deploy.run_loop(ctrl, io)      # enable ... read/write every period ... 0 V, disable

NOT RUN ON A DEVICE HERE: the channel map, units and signs are those of docs/aero2.md (from
Quanser's `pal.products.aero2` driver and its half-quadrotor example), checked against a fake
HIL in tests/test_aero2_hil.py only. docs/aero2.md "The AERO 2 adapter" says what to check first.

Channels and units:
- pitch: encoder input 2, 2880 counts/rev, alpha = pitch_sign 2 pi counts / 2880 (rad), zeroed at
  the first enable(), when the body must hang at rest (level: the model's alpha = 0);
- pitch rate: "other" input 14002, the encoder's velocity in counts/s, alpha_dot = pitch_sign
  2 pi value / 2880 (rad/s), as the driver reads it (no difference of the 10 Hz pitch);
- voltage: the pitch voltage V of (4) (torque 2 K_v D_t V) as equal and opposite voltages on
  the two rotors, analog outputs 0 and 1: rotor_signs (V0, V1) = (+V, -V) by default, clipped to
  +-v_max first (V);
- amplifiers: digital outputs 0 and 1 (1 = enabled).

The limit: v_max (V) as given, default V_RECOMMENDED = 18 V (Quanser's recommended, User Manual
Table 2.2), at most V_HARDWARE = 24 V (the amplifier's maximum; more is refused). deploy passes
the policy's v_max, so a policy trained at +-24 V runs at +-24 V and one trained without a limit
at +-18 V.
"""

from __future__ import annotations

import math

import numpy as np

BOARD = "quanser_aero2_usb"
PITCH_ENCODER = 2
PITCH_RATE = 14002
"""The "other" input channel of the pitch encoder's velocity (counts/s)."""
COUNTS_PER_REV = 2880
MOTORS = (0, 1)
"""The analog outputs of the two rotors' voltages (V)."""
ENABLES = (0, 1)
"""The digital outputs of the two amplifier enables."""
V_HARDWARE = 24.0
V_RECOMMENDED = 18.0


class DeviceError(ValueError):
    """The device cannot be used: no HIL API, no board, a bad setting (one line)."""


def _hil_class():
    """quanser.hardware.HIL, or DeviceError saying how to get it."""
    try:
        from quanser.hardware import HIL
    except ImportError:
        raise DeviceError("--device aero2: got no module quanser.hardware; expected Quanser's Python HIL API "
                          "(installed with QUARC or the Quanser SDK); --sim runs without it") from None
    return HIL


def _limit(v_max: float | None) -> float:
    """The clip (V): v_max, or V_RECOMMENDED for None; DeviceError outside (0, V_HARDWARE]."""
    v = V_RECOMMENDED if v_max is None else float(v_max)
    if not (math.isfinite(v) and 0 < v <= V_HARDWARE):
        raise DeviceError(f"--v-max: got {v_max!r}; expected a voltage in (0, {V_HARDWARE:g}] V (the AERO 2 "
                          "amplifier's maximum)")
    return v


def _channels(*ch: int) -> np.ndarray:
    return np.array(ch, dtype=np.uint32)


class Aero2HIL:
    """deploy.PlantIO of an AERO 2 on USB (see the module's docstring for channels, units, signs).

    The board is opened by enable() and closed by disable(), so a loop that runs several times
    (online's episodes) opens it each time; the encoder is zeroed at the first open only (a later
    one keeps the board's counts). `hil`: the HIL class (default quanser.hardware.HIL)."""

    def __init__(self, v_max: float | None = None, identifier: str = "0", pitch_sign: float = 1.0,
                 rotor_signs: tuple[float, float] = (1.0, -1.0), hil=None):
        self.v_max = _limit(v_max)
        self.hil = hil if hil is not None else _hil_class()
        if pitch_sign not in (1, -1):
            raise DeviceError(f"pitch_sign: got {pitch_sign!r}; expected 1 or -1")
        self.identifier, self.pitch_sign, self.rotor_signs = str(identifier), float(pitch_sign), rotor_signs
        self.card, self.zeroed = None, False
        self._counts, self._rate = np.zeros(1, np.int32), np.zeros(1, np.float64)

    def enable(self) -> None:
        """Open the board (zero the pitch encoder the first time), write 0 V, enable the amplifiers."""
        if self.card is None:
            try:
                card = self.hil()
                card.open(BOARD, self.identifier)
            except Exception as exc:  # quanser.hardware.HILError: no board, QUARC not running, ...
                message = exc.get_error_message() if hasattr(exc, "get_error_message") else exc
                raise DeviceError(f"--device aero2: got {message!s} opening {BOARD} {self.identifier!r}; "
                                  "expected an AERO 2 connected by USB") from None
            self.card = card
        if not self.zeroed:
            self.card.set_encoder_counts(_channels(PITCH_ENCODER), 1, np.zeros(1, np.int32))
            self.zeroed = True
        self._analog(0.0)
        self.card.write_digital(_channels(*ENABLES), len(ENABLES), np.ones(len(ENABLES), np.int8))

    def read(self) -> tuple[float, float]:
        """The pitch (rad, 0 = level, positive as the model's alpha) and its rate (rad/s)."""
        self.card.read_encoder(_channels(PITCH_ENCODER), 1, self._counts)
        self.card.read_other(_channels(PITCH_RATE), 1, self._rate)
        scale = self.pitch_sign * 2.0 * math.pi / COUNTS_PER_REV
        return scale * float(self._counts[0]), scale * float(self._rate[0])

    def write(self, volts: float) -> None:
        """Command the pitch voltage (V), clipped to +-v_max; a non-finite one writes 0 V and raises."""
        v = float(volts)
        if not math.isfinite(v):
            self._analog(0.0)
            raise DeviceError(f"volts: got {v!r}; expected a finite voltage (0 V written)")
        self._analog(min(max(v, -self.v_max), self.v_max))

    def disable(self) -> None:
        """Write 0 V, disable the amplifiers and close the board (each step even if one before it
        fails); nothing when the board is not open (idempotent)."""
        card, self.card = self.card, None
        if card is None:
            return
        try:
            card.write_analog(_channels(*MOTORS), len(MOTORS), np.zeros(len(MOTORS), np.float64))
        finally:
            try:
                card.write_digital(_channels(*ENABLES), len(ENABLES), np.zeros(len(ENABLES), np.int8))
            finally:
                card.close()

    def _analog(self, v: float) -> None:
        """The rotors' voltages (V) for the pitch voltage v (already within +-v_max); nothing when
        the board is closed (its amplifiers are off: run_loop's final 0 V after a failed open)."""
        if self.card is None:
            return
        volts = np.array([s * v for s in self.rotor_signs], np.float64)
        self.card.write_analog(_channels(*MOTORS), len(MOTORS), volts)
