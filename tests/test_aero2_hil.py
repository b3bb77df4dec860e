"""The AERO 2 adapter (aerojax.aero2_hil) against a fake `quanser.hardware`: channels, units, the
sign convention, the order of the HIL calls, the clip, and 0 V as the last write on every way a
loop ends (normal end, pitch limit, non-finite reading, an exception, Ctrl-C, SIGTERM).

The fake HIL implements exactly the calls the adapter makes and records them. Behind it sits a
simulated pitch axis (deploy.SimulatedPlant) seen through the device's channels as docs/aero2.md
describes them: encoder 2 counts 2880 per revolution, nose up positive, from an arbitrary count
until set; "other" 14002 is its velocity in counts/s; analog outputs 0 and 1 are the rotors, whose
pitch voltage is (V0 - V1) / 2; digital outputs 0 and 1 enable the amplifiers. This checks the
adapter against docs/aero2.md, not against a device: no AERO 2 was available.
"""

import json
import math
import os
import signal
import subprocess
import sys
import threading
import types

import numpy as np
import pytest
from test_deploy import TRUE, VirtualClock, _actor, _policy_file

from aerojax import aero2_hil, cli, deploy, stopsignals

K = 2880 / (2 * math.pi)  # counts per rad


class FakeAero2:
    """What the fake HIL talks to (see the module's docstring); `calls` records every HIL call as
    (name, channels, values), `on_call` lets a test act at a call (raise, send a signal)."""

    def __init__(self, x0=(0.0, 0.0), clock=lambda: 0.0, raw=1234):  # a frozen body unless a test sets .plant
        self.plant = deploy.SimulatedPlant(TRUE, x0, clock=clock)
        self.offset, self.calls, self.on_call, self.rate_override = raw, [], None, None
        self.open_error = None

    def _record(self, name, channels=(), values=()):
        self.calls.append((name, [int(c) for c in channels], [float(v) for v in values]))
        if self.on_call is not None:
            self.on_call(self, name, [float(v) for v in values])

    @staticmethod
    def _check(channels, n, buffer, dtype):
        assert channels.dtype == np.uint32 and n == len(channels) == len(buffer) and buffer.dtype == dtype

    # the HIL API the adapter uses
    def open(self, card_type, identifier):
        if self.open_error is not None:
            raise self.open_error
        self._record("open", values=())
        self.calls[-1] = ("open", [], [card_type, identifier])

    def close(self):
        self._record("close")

    def set_encoder_counts(self, channels, n, buffer):
        self._check(channels, n, buffer, np.int32)
        self.offset = int(buffer[0]) - round(self.plant.read()[0] * K)
        self._record("set_encoder_counts", channels, buffer)

    def read_encoder(self, channels, n, buffer):
        self._check(channels, n, buffer, np.int32)
        buffer[0] = round(self.plant.read()[0] * K) + self.offset
        self._record("read_encoder", channels, buffer)

    def read_other(self, channels, n, buffer):
        self._check(channels, n, buffer, np.float64)
        rate = self.plant.read()[1] * K
        buffer[0] = rate if self.rate_override is None else self.rate_override(rate)
        self._record("read_other", channels, buffer)

    def write_analog(self, channels, n, buffer):
        self._check(channels, n, buffer, np.float64)
        self._record("write_analog", channels, buffer)
        self.plant.write((buffer[0] - buffer[1]) / 2)

    def write_digital(self, channels, n, buffer):
        self._check(channels, n, buffer, np.int8)
        self._record("write_digital", channels, buffer)
        self.plant._advance()
        self.plant.enabled = bool(buffer.all())

    # what the tests look at
    def names(self):
        return [c[0] for c in self.calls]

    def analog(self):
        return [c[2] for c in self.calls if c[0] == "write_analog"]


@pytest.fixture
def device(monkeypatch):
    """A fake quanser.hardware in sys.modules whose HIL() is the FakeAero2 returned."""
    dev = FakeAero2()
    hardware = types.ModuleType("quanser.hardware")
    hardware.HIL = lambda: dev
    quanser = types.ModuleType("quanser")
    quanser.__path__, quanser.hardware = [], hardware
    monkeypatch.setitem(sys.modules, "quanser", quanser)
    monkeypatch.setitem(sys.modules, "quanser.hardware", hardware)
    return dev


@pytest.fixture(scope="module")
def policy(tmp_path_factory):
    return _policy_file(tmp_path_factory.mktemp("policy"), _actor())


def assert_safe_end(dev):
    """The run ended with 0 V on both rotors, then the amplifiers off, then the board closed, and
    nothing after; before, the amplifiers were on."""
    assert dev.names()[-3:] == ["write_analog", "write_digital", "close"], dev.names()[-6:]
    assert dev.calls[-3][1:] == ([0, 1], [0.0, 0.0]) and dev.calls[-2][1:] == ([0, 1], [0.0, 0.0])
    assert ("write_digital", [0, 1], [1.0, 1.0]) in dev.calls


def test_importing_deploy_does_not_import_quanser():
    code = ("import sys; import aerojax.deploy, aerojax.aero2_hil; "
            "bad = [m for m in sys.modules if m.split('.')[0] == 'quanser']; assert not bad, bad")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr


def test_without_quanser_a_device_is_one_line_saying_what_to_install(monkeypatch, policy, capsys):
    monkeypatch.setitem(sys.modules, "quanser", None)  # import quanser.hardware fails, installed or not
    monkeypatch.setitem(sys.modules, "quanser.hardware", None)
    with pytest.raises(ValueError, match="Quanser's Python HIL API .*--sim runs without it") as exc:
        deploy.open_device("aero2")
    assert "\n" not in str(exc.value) and isinstance(exc.value, aero2_hil.DeviceError)
    with pytest.raises(ValueError, match="--device: got 'aero3'; expected one of aero2") as exc:
        deploy.open_device("aero3")
    assert deploy.main(["--policy", str(policy), "--device", "aero2"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: --device aero2: got no module quanser.hardware")


def test_channels_units_zero_and_sign(device):
    io = aero2_hil.Aero2HIL()
    assert device.calls == []  # nothing opened before enable
    io.enable()
    assert device.calls[:4] == [("open", [], ["quanser_aero2_usb", "0"]),
                                ("set_encoder_counts", [2], [0.0]),
                                ("write_analog", [0, 1], [0.0, 0.0]),
                                ("write_digital", [0, 1], [1.0, 1.0])]
    assert io.read() == (0.0, 0.0)  # zeroed at rest, level, whatever the count was (1234)
    device.plant.x = np.array([0.3, -0.2])
    alpha, rate = io.read()
    assert device.calls[-2:] == [("read_encoder", [2], [round(0.3 * K) + 0.0]), ("read_other", [14002], [-0.2 * K])]
    assert alpha == pytest.approx(0.3, abs=0.5 / K) and alpha == round(0.3 * K) / K  # counts -> rad, 2880/rev
    assert rate == pytest.approx(-0.2, rel=1e-12)  # counts/s -> rad/s
    io.write(5.0)
    assert device.calls[-1] == ("write_analog", [0, 1], [5.0, -5.0]) and device.plant.v == 5.0
    io.disable()


def test_pitch_sign_flips_pitch_and_rate_and_nothing_else(device):
    io = aero2_hil.Aero2HIL(pitch_sign=-1)
    io.enable()
    device.plant.x = np.array([0.3, -0.2])
    alpha, rate = io.read()
    assert alpha == -round(0.3 * K) / K and rate == pytest.approx(0.2, rel=1e-12)
    io.write(5.0)
    assert device.analog()[-1] == [5.0, -5.0]
    io.disable()
    with pytest.raises(ValueError, match="pitch_sign: got 0; expected 1 or -1"):
        aero2_hil.Aero2HIL(pitch_sign=0)


def test_a_positive_voltage_pitches_the_nose_up_and_reads_positive(device):
    """The sign convention end to end (with the fake's: + counts nose up, V = (V0 - V1) / 2): a
    positive voltage moves the body as the model's alpha, and the adapter reads it positive."""
    clock = VirtualClock()
    device.plant = deploy.SimulatedPlant(TRUE, (0.0, 0.0), clock=clock)
    io = aero2_hil.Aero2HIL()
    io.enable()
    io.write(10.0)
    clock.sleep(0.5)
    alpha, rate = io.read()
    io.disable()
    assert alpha > 0.05 and rate > 0


def test_the_closed_loop_through_the_adapter_is_the_simulated_one(device, policy):
    """run_loop on the AERO 2 adapter (pitch quantised to 2880 counts/rev, rate from the velocity
    channel) follows run_loop on the simulated plant itself."""
    ctrl = deploy.Controller(deploy.load(policy), v_max=18.0)
    clock = VirtualClock()
    device.plant = deploy.SimulatedPlant(TRUE, (0.0, 0.0), clock=clock)
    res = deploy.run_loop(ctrl, aero2_hil.Aero2HIL(), 20.0, clock=clock, sleep=clock.sleep)
    clock2 = VirtualClock()
    ref = deploy.run_loop(ctrl, deploy.SimulatedPlant(TRUE, (0.0, 0.0), clock=clock2), 20.0, clock=clock2,
                          sleep=clock2.sleep)
    assert res["stopped"] == ref["stopped"] == "done" and res["periods"] == 200
    np.testing.assert_allclose(res["log"][:, 1], ref["log"][:, 1], atol=0.02)
    steady = res["log"][:, 0] >= 10
    assert np.sqrt(np.mean((res["log"][steady, 1] - ref["log"][steady, 1]) ** 2)) < 0.005
    assert [v[0] for v in device.analog()[1:-2]] == pytest.approx(list(res["log"][:, 4]))
    assert_safe_end(device)


def test_the_clip_is_the_limit_given_or_18_volts_and_never_above_24(device):
    io = aero2_hil.Aero2HIL()
    assert io.v_max == 18.0
    io.enable()
    for v, written in ((30.0, [18.0, -18.0]), (-30.0, [-18.0, 18.0]), (17.5, [17.5, -17.5])):
        io.write(v)
        assert device.analog()[-1] == written
    with pytest.raises(aero2_hil.DeviceError, match=r"volts: got nan; expected a finite voltage \(0 V written\)"):
        io.write(float("nan"))
    assert device.analog()[-1] == [0.0, 0.0]
    io.disable()
    assert aero2_hil.Aero2HIL(24.0).v_max == 24.0 and aero2_hil.Aero2HIL(5).v_max == 5.0
    for bad in (24.5, 0.0, -3.0, float("inf")):
        with pytest.raises(ValueError, match=r"--v-max: got .*; expected a voltage in \(0, 24\] V") as exc:
            aero2_hil.Aero2HIL(bad)
        assert "\n" not in str(exc.value)


def test_disable_is_idempotent_and_finishes_when_a_write_fails(device):
    io = aero2_hil.Aero2HIL()
    io.disable()  # never enabled: nothing to do
    assert device.calls == []
    io.enable()
    io.disable()
    n = len(device.calls)
    io.disable()
    assert len(device.calls) == n and device.names()[-1] == "close"

    def usb_gone(dev, name, values):
        if name == "write_analog":
            raise OSError("USB transfer failed")

    io.enable()
    device.on_call = usb_gone
    with pytest.raises(OSError, match="USB transfer"):
        io.disable()
    assert device.names()[-3:] == ["write_analog", "write_digital", "close"]  # amplifiers off, closed all the same
    assert device.calls[-2][2] == [0.0, 0.0]


def test_a_board_that_does_not_open_is_one_line_and_nothing_is_written(device, policy, capsys):
    class HILError(Exception):
        def get_error_message(self):
            return "the board could not be found"

    device.open_error = HILError()
    ctrl = deploy.Controller(deploy.load(policy))
    with pytest.raises(aero2_hil.DeviceError, match="got the board could not be found opening quanser_aero2_usb"):
        deploy.run_loop(ctrl, aero2_hil.Aero2HIL(), 1.0)
    assert device.calls == []
    assert deploy.main(["--policy", str(policy), "--device", "aero2", "--duration", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "the board could not be found" in err


def test_a_second_loop_opens_again_and_keeps_the_zero(device, policy):
    """online runs one loop per episode: each opens and closes the board; the encoder is zeroed at
    the first only (the body is not level between episodes)."""
    ctrl = deploy.Controller(deploy.load(policy))
    clock = VirtualClock()
    device.plant = deploy.SimulatedPlant(TRUE, (0.0, 0.0), clock=clock)
    io = aero2_hil.Aero2HIL()
    for _ in range(2):
        deploy.run_loop(ctrl, io, 1.0, clock=clock, sleep=clock.sleep)
        assert_safe_end(device)
    assert device.names().count("open") == device.names().count("close") == 2
    assert device.names().count("set_encoder_counts") == 1


class Raising(deploy.Controller):
    """A controller that does `act()` at its fourth step."""

    def __init__(self, policy, act):
        super().__init__(policy)
        self.act, self.k = act, 0

    def step(self, *a):
        self.k += 1
        if self.k == 4:
            self.act()
        return super().step(*a)


def _raise(exc):
    def act():
        raise exc
    return act


def _kill(sig):
    return lambda: os.kill(os.getpid(), sig)


@pytest.mark.parametrize("how, x0, raises", [
    ("done", (0.0, 0.0), None),
    ("pitch limit", (1.6, 0.0), None),
    ("non-finite reading", (0.0, 0.0), None),
    ("exception", (0.0, 0.0), RuntimeError),
    ("KeyboardInterrupt", (0.0, 0.0), KeyboardInterrupt),
    ("Ctrl-C", (0.0, 0.0), KeyboardInterrupt),
    ("SIGTERM", (0.0, 0.0), stopsignals.Stopped),
])
def test_zero_volts_is_the_last_write_however_the_loop_ends(device, policy, how, x0, raises):
    pol = deploy.load(policy)
    clock = VirtualClock()
    device.plant = deploy.SimulatedPlant(TRUE, x0, clock=clock)
    act = {"exception": _raise(RuntimeError("controller bug")), "KeyboardInterrupt": _raise(KeyboardInterrupt()),
           "Ctrl-C": _kill(signal.SIGINT), "SIGTERM": _kill(signal.SIGTERM)}.get(how, lambda: None)
    if how == "non-finite reading":
        device.rate_override = lambda r: float("nan") if len(device.analog()) > 4 else r
    old = signal.getsignal(signal.SIGTERM)
    acted = []

    def signal_again(dev, name, values):  # a second signal while the loop writes its 0 V: ignored
        if acted and name == "write_analog" and values == [0.0, 0.0] and how in ("Ctrl-C", "SIGTERM"):
            os.kill(os.getpid(), signal.SIGINT if how == "Ctrl-C" else signal.SIGTERM)

    def run():
        ctrl = Raising(pol, lambda: (acted.append(how), act()))
        with stopsignals.raised():
            return deploy.run_loop(ctrl, aero2_hil.Aero2HIL(), 3.0, clock=clock, sleep=clock.sleep)

    device.on_call = signal_again
    if raises is None:
        assert run()["stopped"] == how
    else:
        with pytest.raises(raises) as exc:
            run()
        if how == "SIGTERM":
            assert exc.value.signum == signal.SIGTERM and stopsignals.exit_status(exc.value) == 143
    assert_safe_end(device)
    assert signal.getsignal(signal.SIGTERM) is old  # the old handler is back


def test_deploy_cli_on_the_device(device, policy, tmp_path, capsys):
    device.plant = deploy.SimulatedPlant(TRUE, (0.2, 0.0))
    log = tmp_path / "log.csv"
    assert deploy.main(["--policy", str(policy), "--device", "aero2", "--duration", "0.5", "--v-max", "5",
                        "--log", str(log)]) == 0
    assert "periods, stopped: done" in capsys.readouterr().out
    assert device.calls[0] == ("open", [], ["quanser_aero2_usb", "0"])
    assert_safe_end(device)
    volts = np.loadtxt(log, delimiter=",", skiprows=1)[:, 4]
    assert len(volts) >= 1 and np.max(np.abs(volts)) <= 5.0
    assert [v[0] for v in device.analog()[1:-2]] == pytest.approx(list(volts))  # the log holds what was written


def test_deploy_cli_clips_at_18_volts_for_a_policy_without_a_limit(device, policy, tmp_path):
    device.plant = deploy.SimulatedPlant(TRUE, (1.2, 0.0))  # far from the reference: FL asks for a lot
    assert deploy.main(["--policy", str(policy), "--device", "aero2", "--duration", "0.3"]) == 0
    written = [abs(v[0]) for v in device.analog()]
    assert max(written) == 18.0


def test_deploy_cli_stops_at_zero_volts_on_sigterm(device, policy, capsys):
    device.plant = deploy.SimulatedPlant(TRUE, (0.0, 0.0))
    old = signal.getsignal(signal.SIGTERM)
    timer = threading.Timer(0.35, os.kill, (os.getpid(), signal.SIGTERM))
    timer.start()
    try:
        assert deploy.main(["--policy", str(policy), "--device", "aero2", "--duration", "5"]) == 143
    finally:
        timer.cancel()
    err = capsys.readouterr().err
    assert err == "stopped by SIGTERM: 0 V written, amplifier disabled\n"
    assert_safe_end(device)
    assert signal.getsignal(signal.SIGTERM) is old


def test_deploy_needs_exactly_one_plant(policy, capsys):
    for argv in ([], ["--sim", "--device", "aero2"]):
        with pytest.raises(SystemExit) as exc:
            deploy.main(["--policy", str(policy), *argv])
        assert exc.value.code == 2
    assert "--sim" in capsys.readouterr().err
    assert deploy.main(["--policy", str(policy), "--device", "aero3"]) == 2
    assert capsys.readouterr().err == "error: --device: got 'aero3'; expected one of aero2 (or --sim)\n"
    assert deploy.main(["--policy", str(policy), "--sim", "--v-max", "-1"]) == 2
    assert capsys.readouterr().err.startswith("error: --v-max: got -1.0; expected a positive number of volts")


def test_online_cli_refuses_a_virtual_clock_on_a_device_and_a_missing_hil(monkeypatch, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.online_main(["--checkpoint", str(tmp_path), "--device", "aero2", "--fast"])
    assert exc.value.code == 2
    assert capsys.readouterr().err.startswith("error: --fast: got True; expected real time with --device")
    monkeypatch.setitem(sys.modules, "quanser", None)
    monkeypatch.setitem(sys.modules, "quanser.hardware", None)
    with pytest.raises(SystemExit) as exc:
        cli.online_main(["--checkpoint", str(tmp_path / "none"), "--device", "aero2"])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.count("\n") == 1 and "Quanser's Python HIL API" in err
    assert not (tmp_path / "none").exists()


@pytest.mark.slow
def test_online_cli_learns_on_the_device(sac_run, device, tmp_path):
    """online --device aero2: one loop per episode on the adapter (opened and closed each time, the
    encoder zeroed once), at 0 V after each, clipped at the run's limit or 18 V; the report says so."""
    device.plant = deploy.SimulatedPlant(TRUE, (0.0, 0.0))  # in real time
    out = tmp_path / "o"
    assert cli.online_main(["--checkpoint", str(sac_run), "--device", "aero2", "--episodes", "2", "--duration",
                            "10.5", "--out", str(out)]) == 0  # past steady_after (10 s): online's figure needs it
    assert device.names().count("open") == device.names().count("close") == 2
    assert device.names().count("set_encoder_counts") == 1
    assert_safe_end(device)
    report = json.loads((out / "online.json").read_text())
    assert report["device"] == "Aero2HIL" and len(report["episodes"]) == 3
    limit = report["source"].get("v_max") or 18.0
    assert max(abs(v[0]) for v in device.analog()) <= limit
