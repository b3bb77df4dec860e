"""System identification (aerojax.identify, issue 35): the fit recovers a known plant, its
uncertainty is honest, every unusable log gets one line, the command line end to end, and the
excitation stays inside its limits. Logs are 60 s at 10 Hz (one compiled fit for all tests)."""

import math

import jax
import numpy as np
import pytest

from aerojax import deploy, export, identify, networks, plant, plantfile, run
from aerojax.identify import __main__ as cli
from aerojax.identify import excite, fit, logs

TRUE = {"I_p": 0.02, "M_b": 1.1, "D_m": 3.0e-3, "K_v": 6.0e-3, "D_t": 0.16, "g": 9.81}
"""A plant unlike every preset and the nominal model: omega0_sq = 1.6187 1/s^2, b = 0.096 rad/s^2/V."""
OMEGA0_SQ, B = TRUE["M_b"] * TRUE["g"] * TRUE["D_m"] / TRUE["I_p"], 2 * TRUE["K_v"] * TRUE["D_t"] / TRUE["I_p"]
NOMINAL = {f: float(getattr(plant.aero2_plant(), f)) for f in plantfile.FIELDS}
DESIGN = excite.Excitation(duration=60.0)


def _log(sensor: bool, seed: int = 0, rate: bool = True) -> logs.Log:
    res = excite.simulate(excite.Excitation(duration=60.0, seed=seed), TRUE, NOMINAL, 24.0, sensor=sensor, seed=seed)
    assert res["stopped"] == "done" and res["periods"] == 600
    a = res["log"]
    return logs.check(logs.Log(t=a[:, 0], alpha=a[:, 1], alpha_dot=a[:, 2] if rate else None, voltage=a[:, 4]), 24.0)


def _rel(result: fit.Fit) -> np.ndarray:
    return np.abs(result.value[:2] / np.array([OMEGA0_SQ, B]) - 1.0)


def _z(result: fit.Fit) -> np.ndarray:
    return (result.value[:2] - np.array([OMEGA0_SQ, B])) / result.std[:2]


@pytest.fixture(scope="module")
def clean():
    log = _log(sensor=False)
    return log, fit.fit(log)


@pytest.fixture(scope="module")
def noisy():
    log = _log(sensor=True, seed=0)
    return log, fit.fit(log)


def test_the_test_plant_is_no_preset():
    for p in (*(pr.params() for pr in plant.PRESETS.values()), plant.nominal_plant()):
        m = plant.model(p)
        assert abs(float(m.omega0_sq) / OMEGA0_SQ - 1) > 0.1 and abs(float(m.b) / B - 1) > 0.1


def test_a_noise_free_log_gives_the_plant_back(clean):
    """Measured: relative errors 2.5e-7 (omega0_sq) and 3.4e-7 (b), float32 rounding, far inside 1e-3."""
    log, result = clean
    assert result.converged and result.segments == 12 and result.segment_samples == 50 and result.substeps == 10
    assert np.all(_rel(result) < 1e-3), _rel(result)
    assert abs(result.term("c")[0]) < 1e-3 and abs(result.term("V_0")[0]) < 1e-2  # neither is in the simulator
    assert result.rms_alpha < 1e-5


def test_with_sensor_noise_the_truth_is_within_three_sigma(noisy):
    """2880 counts/rev and 0.02 rad/s rate noise: measured relative errors 3.4e-4 (omega0_sq) and
    2.3e-4 (b), relative std 2.1e-4 and 2.9e-4, z = -1.6 and -0.8; asserted: |z| < 3, error < 2e-3."""
    log, result = noisy
    assert np.all(np.abs(_z(result)) < 3.0), _z(result)
    assert np.all(_rel(result) < 2e-3), _rel(result)
    assert np.all(result.std[:2] / np.array([OMEGA0_SQ, B]) < 1e-3)
    q = 2 * math.pi / 2880
    assert result.sigma_alpha == pytest.approx(q / math.sqrt(12), rel=0.15)  # the quantisation's level
    assert result.sigma_rate == pytest.approx(0.02, rel=0.15)
    assert np.abs(result.term("c")[0]) < 3 * result.term("c")[1]
    assert np.abs(result.term("V_0")[0]) < 3 * result.term("V_0")[1]


def test_the_covariance_is_honest_over_noise_seeds():
    """z = (estimate - truth) / std over 6 seeds: measured RMS 0.77 (omega0_sq) and 0.65 (b); over
    20 further seeds 0.97 and 0.81."""
    z = np.array([_z(fit.fit(_log(sensor=True, seed=s))) for s in range(1, 7)])
    rms = np.sqrt(np.mean(z ** 2, 0))
    assert np.all((rms > 0.3) & (rms < 2.0)), z
    assert np.all(np.abs(z) < 4.0), z


def test_a_log_without_the_rate(clean, noisy):
    r = fit.fit(clean[0].without_rate())
    assert r.sigma_rate is None and r.rms_rate is None and np.all(_rel(r) < 1e-3)
    r = fit.fit(noisy[0].without_rate())
    assert np.all(np.abs(_z(r)) < 3.0) and np.all(_rel(r) < 2e-3), (_z(r), _rel(r))


def test_eq1_alone_fits_omega0_sq_and_b_only(noisy):
    result = fit.fit(noisy[0], fit.FitConfig(friction=False, offset=False))
    assert result.value[2] == result.value[3] == 0.0 and np.all(result.std[2:] == 0.0)
    assert np.all(np.abs(_z(result)) < 3.0)
    assert set(identify.identified(result)) == {"omega0_sq", "b"}


def test_the_plant_file_fixes_the_base_and_derives_d_m_and_k_v(noisy, tmp_path):
    log, result = noisy
    pf = identify.plant_file(log, result, base="aero2")
    base = plant.aero2_plant()
    assert (pf.params.I_p, pf.params.M_b, pf.params.D_t) == (base.I_p, base.M_b, base.D_t) and pf.v_max == 24.0
    assert float(plant.model(pf.params).omega0_sq) == pytest.approx(result.value[0], rel=1e-12)
    assert float(plant.model(pf.params).b) == pytest.approx(result.value[1], rel=1e-12)
    assert pf.rel_std["D_m"] == pytest.approx(result.std[0] / result.value[0])
    assert pf.identified["c"]["simulated"] is False and pf.identified["b"]["unit"] == "rad/s^2/V"
    assert set(pf.fixed) == {"I_p", "M_b", "D_t", "g"} and "Quanser" in pf.fixed["I_p"]
    back = plantfile.load(plantfile.save(tmp_path / "p.json", pf))
    assert back.params == pf.params and back.identified == pf.identified
    paper = identify.plant_file(log, result, base="paper", v_max=10.0)
    assert paper.params.I_p == plant.true_plant().I_p and paper.v_max == 10.0


class Damped:
    """A PlantIO of the fitted model with friction c and offset V_0 (theta = TERMS), RK4 at 0.01 s."""

    def __init__(self, theta, clock):
        self.theta, self.clock, self.x, self.t, self.v = theta, clock, np.zeros(2), None, 0.0

    def _f(self, x):
        w0, b, c, v0 = self.theta
        return np.array([x[1], -w0 * math.sin(x[0]) - c * x[1] + b * (self.v - v0)])

    def _advance(self):
        now = self.clock()
        n = 0 if self.t is None else int(round((now - self.t) / 0.01))
        for _ in range(n):
            h, x = (now - self.t) / n, self.x
            k1 = self._f(x)
            k2 = self._f(x + h / 2 * k1)
            k3 = self._f(x + h / 2 * k2)
            self.x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + self._f(x + h * k3))
        self.t = now

    def enable(self):
        self._advance()

    def read(self):
        self._advance()
        return float(self.x[0]), float(self.x[1])

    def write(self, v):
        self._advance()
        self.v = float(v)

    def disable(self):
        self.write(0.0)


def test_friction_and_offset_are_recovered_and_eq1_alone_is_flagged():
    """A plant with c = 0.3 1/s and V_0 = 0.5 V: the full model recovers all four terms (measured
    |z| <= 1); Eq. (1) alone is biased (b by -8 %, z = -12) and its residuals are coloured (lag-1
    autocorrelation 0.95 against -0.09), which the plant file records."""
    theta = np.array([1.3, 0.08, 0.3, 0.5])
    clock = excite.VirtualClock()
    res = excite.run(DESIGN, excite.MeasuredPlant(Damped(theta, clock)), NOMINAL, 24.0, clock=clock,
                     sleep=clock.sleep)
    a = res["log"]
    log = logs.check(logs.Log(t=a[:, 0], alpha=a[:, 1], alpha_dot=a[:, 2], voltage=a[:, 4]))
    full = fit.fit(log)
    assert np.all(np.abs(full.value - theta) < 3 * full.std), (full.value, full.std)
    assert abs(full.lag1) < 0.3
    eq1 = fit.fit(log, fit.FitConfig(friction=False, offset=False))
    assert abs(eq1.value[1] / theta[1] - 1) > 0.05 and eq1.lag1 > 0.5


def _write(path, t, alpha, voltage, alpha_dot=None, drop=()):
    cols = {"t": t, "alpha": alpha, "alpha_dot": alpha_dot, "voltage": voltage, "d_hat": np.zeros_like(t)}
    names = [k for k, v in cols.items() if v is not None and k not in drop]
    rows = np.stack([cols[k] for k in names], 1)
    path.write_text(",".join(names) + "\n" + "\n".join(",".join(repr(float(x)) for x in r) for r in rows) + "\n")
    return path


T = np.arange(300) * 0.1
GOOD = {"alpha": 0.5 + 0.3 * np.sin(T), "voltage": 5 + 3 * np.sin(0.7 * T)}


@pytest.mark.parametrize("case,fragment", [
    ("missing", "expected t, alpha, voltage (alpha_dot optional); missing voltage"),
    ("nan", "got alpha = nan at row 8; expected finite numbers"),
    ("backwards", "got t = 0.6 s at row 8 after t = 0.6 s; expected strictly increasing times"),
    ("short", "got 40 samples over 3.9 s; expected at least 50 samples over at least 10 s"),
    ("constant_v", "got a constant voltage (5 V throughout); expected a varying voltage"),
    ("saturated", "saturated throughout"),
    ("constant_pitch", "got a pitch range of 0.00218 rad; expected a pitch that varies by at least 0.05 rad"),
    ("no_file", "(No such file or directory); expected a CSV log"),
])
def test_every_unusable_log_gets_one_line(case, fragment, tmp_path, capsys):
    t, alpha, v = T.copy(), GOOD["alpha"].copy(), GOOD["voltage"].copy()
    drop = ()
    if case == "missing":
        drop = ("voltage",)
    elif case == "nan":
        alpha[7] = np.nan
    elif case == "backwards":
        t[7] = t[6]
    elif case == "short":
        t, alpha, v = t[:40], alpha[:40], v[:40]
    elif case == "constant_v":
        v[:] = 5.0
    elif case == "saturated":
        v = np.where(np.arange(300) % 3, 24.0, -24.0)
    elif case == "constant_pitch":
        alpha = np.where(np.arange(300) % 2, 0.5, 0.5 + 2 * math.pi / 2880)
    path = tmp_path / "missing.csv" if case == "no_file" else _write(tmp_path / "log.csv", t, alpha, v, drop=drop)
    with pytest.raises(logs.IdentifyError) as exc:
        logs.load(path, v_max=24.0)
    msg = str(exc.value)
    assert msg.startswith("--log: got ") and "; expected " in msg and "\n" not in msg and fragment in msg, msg
    assert cli.main(["--log", str(path), "--out", str(tmp_path / "p.json")]) == 2
    err = capsys.readouterr().err
    assert err == f"error: {msg}\n" and not (tmp_path / "p.json").exists()


def test_the_good_synthetic_log_passes_the_checks(tmp_path):
    log = logs.load(_write(tmp_path / "log.csv", T, GOOD["alpha"], GOOD["voltage"]), v_max=24.0)
    assert log.alpha_dot is None and log.samples == 300 and log.duration == pytest.approx(29.9)
    unmeasured = _write(tmp_path / "nan.csv", T, GOOD["alpha"], GOOD["voltage"], alpha_dot=np.full(300, np.nan))
    assert logs.load(unmeasured).alpha_dot is None


@pytest.mark.slow
def test_the_command_line_end_to_end(tmp_path, capsys):
    """--excite --sim on a virtual clock writes deploy's log; the fit writes a plant file and the figure."""
    out = tmp_path / "ex.csv"
    assert cli.main(["--excite", "--sim", "--plant", "aero2", "--fast", "--sensor", "--duration", "60",
                     "--out", str(out)]) == 0
    assert out.read_text().splitlines()[0] == ",".join(logs.DEPLOY_COLUMNS)
    plant_json, png = tmp_path / "plant.json", tmp_path / "f.png"
    assert cli.main(["--log", str(out), "--out", str(plant_json), "--figure", str(png)]) == 0
    pf = plantfile.load(plant_json)
    true = plant.model(plant.aero2_plant())
    got = plant.model(pf.params)
    assert float(got.omega0_sq) == pytest.approx(float(true.omega0_sq), rel=2e-3)
    assert float(got.b) == pytest.approx(float(true.b), rel=2e-3)
    assert pf.source["samples"] == 600 and pf.source["log"] == str(out) and pf.v_max == 24.0
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert "wrote" in capsys.readouterr().out
    assert cli.main(["--excite", "--out", str(out)]) == 2
    assert capsys.readouterr().err == "error: --excite: got neither --sim nor --device; expected one of them\n"


@pytest.mark.parametrize("true,v_max", [(TRUE, 24.0), (NOMINAL, 24.0), (NOMINAL, 12.0)])
def test_the_excitation_stays_inside_its_limits(true, v_max):
    res = excite.simulate(DESIGN, true, NOMINAL, v_max, sensor=True)
    a = res["log"]
    assert res["stopped"] == "done" and res["deadline_misses"] == 0
    assert np.all(np.abs(a[:, 4]) <= v_max) and a[:, 1].min() > -0.05 and a[:, 1].max() < math.pi / 3 + 0.05
    t = np.linspace(0, 600, 60001)
    alpha_d = excite.reference(DESIGN, t)[0]
    assert alpha_d.min() >= 0.0 and alpha_d.max() <= math.pi / 3
    assert np.ptp(a[a[:, 0] > 10, 1]) > 0.6  # the operating range is swept


def test_the_reference_derivatives_are_consistent():
    t = np.linspace(0.05, 30, 3000)
    a, a1, a2 = excite.reference(DESIGN, t)
    h = 1e-5
    num1 = (excite.reference(DESIGN, t + h)[0] - excite.reference(DESIGN, t - h)[0]) / (2 * h)
    num2 = (excite.reference(DESIGN, t + h)[1] - excite.reference(DESIGN, t - h)[1]) / (2 * h)
    np.testing.assert_allclose(a1, num1, atol=1e-6)
    np.testing.assert_allclose(a2[np.abs(t - DESIGN.ramp) > 1e-3], num2[np.abs(t - DESIGN.ramp) > 1e-3], atol=1e-5)


def test_the_safety_stop_and_a_bad_amplitude(tmp_path, capsys):
    res = excite.simulate(DESIGN, TRUE, NOMINAL, 24.0, pitch_limit=0.5)
    assert res["stopped"] == "pitch limit" and res["periods"] < 600
    with pytest.raises(logs.IdentifyError, match=r"^--amplitude: got 0.6; expected a pitch amplitude in \(0, 0.5236\]"):
        excite.Excitation(amplitude=0.6).check()
    assert cli.main(["--excite", "--sim", "--fast", "--pitch-limit", "0.5", "--out",
                     str(tmp_path / "x.csv")]) == 1
    assert "stopped early (pitch limit)" in capsys.readouterr().err


def test_plants_spread_30_percent_around_table_1_are_identified_within_2_percent():
    """Issue 35's known answers: five plants drawn within +-30 % of Table 1 (plant.perturbed_plant),
    the AERO 2-like sensors at their default noise, one 60 s excitation each (prior model: Table 1,
    no voltage limit, as the paper's plant has none): both lumped terms within 2 % of the truth, and
    the stated 95 % intervals (+-1.96 std) cover the truth for at least 8 of the 10 estimates (for
    honest intervals P(fewer than 8 of 10) = 0.012)."""
    table1 = {f: float(getattr(plant.true_plant(), f)) for f in plantfile.FIELDS}
    covered, errors = 0, []
    for i in range(5):
        p = plant.perturbed_plant(jax.random.PRNGKey(100 + i), 0.3)
        true = {f: float(getattr(p, f)) for f in plantfile.FIELDS}
        res = excite.simulate(DESIGN, true, table1, None, sensor=True, seed=i)
        assert res["stopped"] == "done", res["stopped"]
        a = res["log"]
        result = fit.fit(logs.check(logs.Log(t=a[:, 0], alpha=a[:, 1], alpha_dot=a[:, 2], voltage=a[:, 4])))
        m = plant.model(p)
        truth = np.array([float(m.omega0_sq), float(m.b)])
        errors.append(np.abs(result.value[:2] / truth - 1.0))
        covered += int(np.sum(np.abs(result.value[:2] - truth) <= 1.96 * result.std[:2]))
    assert np.max(errors) < 0.02, errors
    assert covered >= 8, (covered, errors)


@pytest.mark.slow
def test_deploys_own_log_identifies_without_editing(tmp_path, capsys):
    """`python -m aerojax.deploy --sim --log` (12 s of real time, FL with a zero compensator on
    Table 1's plant following the paper's reference) writes a log that `identify --log` reads as it
    is (its extra columns d_hat and lateness ignored) and fits to within 2 % of Table 1's terms."""
    cfg = run.TrainConfig()
    actor = networks.zero_output(networks.init_params(jax.random.PRNGKey(0), cfg.net)["actor"])
    meta, arrays = export.document(cfg, actor, {"test": True})
    policy = export.write(tmp_path / "p.npz", meta, arrays)
    log = tmp_path / "deploy.csv"
    assert deploy.main(["--policy", str(policy), "--sim", "--duration", "12", "--log", str(log)]) == 0
    header = log.read_text().splitlines()[0]
    assert header == "t,alpha,alpha_dot,d_hat,voltage,lateness", header
    out = tmp_path / "plant.json"
    assert cli.main(["--log", str(log), "--out", str(out), "--base", "paper"]) == 0
    ident = plantfile.load(out).identified
    m = plant.model(plant.true_plant())
    assert ident["omega0_sq"]["value"] == pytest.approx(float(m.omega0_sq), rel=0.02)
    assert ident["b"]["value"] == pytest.approx(float(m.b), rel=0.02)
