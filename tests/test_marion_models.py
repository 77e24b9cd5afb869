"""The Marion models (Marion2009: knee angle; Marion2013 and Marion2013PulseWidth: the leg
moving under a load) against an independent implementation of the papers' equations written
here in the papers' own units (degrees), as cocofest implements them (pyomeca/cocofest
Marion2009ModelFrequencyWithFatigue, Marion2013ModelFrequencyWithFatigue,
Marion2013ModelPulseWidthFrequencyWithFatigue), with the corrections the Modelica
Documentation gives (lambda a constant angle, the fatigue state A in the force scale),
not from the Modelica source."""
from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu
from scipy.integrate import solve_ivp

from fatigue_opt.certify.symbolic import parameter_values, symbolic_model

DEG = math.pi / 180  # rad per degree
MARION2009 = {"tau_c": 0.020, "A_rest": 1473.0, "Km_rest": 0.128, "tau1_rest": 0.04298, "tau2": 0.10536,
              "r0_km": 1.168, "tau_fat": 97.48, "alpha_A": -2.006e-1, "alpha_Km": 6.269e-5, "alpha_tau1": 1.563e-4,
              "theta_star_deg": 90.0, "a_deg": -0.000449, "b_deg": 0.0344}
MARION2013 = {"tau_c": 0.020, "A_rest": 2100.0, "Km_rest": 0.352, "tau1_rest": 0.0361, "tau2": 0.0521,
              "r0_km": 2.0, "tau_fat": 99.4, "alpha_A": -4.03e-2, "alpha_Km": 1.36e-6, "alpha_tau1": 2.93e-6,
              "a_deg": -0.000449, "b_deg": 0.0344, "V1_deg": 0.371, "V2_deg": 0.0229, "L_I_deg": 9.85, "FM": 247.5,
              "pd0": 0.000131405, "pdt": 0.000194138}
PARAMS = {"Marion2009": MARION2009, "Marion2013": MARION2013, "Marion2013PulseWidth": MARION2013}
MODELS = list(PARAMS)
TIMES = [0.0, 0.021, 0.065, 0.090, 0.120, 0.150, 0.230, 0.260]
ETA = [1.0, 0.4, 0.8, 1.0, 1.0, 0.6, 0.25, 1.0]
WIDTHS = [0.0002, 0.0006, 0.0004, 0.00035, 0.0005, 0.0003, 0.00045, 0.0006]
THETA_2009 = 35.0  # deg, one of the article's knee angles
F_LOAD = 20.0  # N, the external load of the Marion 2013 runs
STOP = 0.6  # s: the leg extends and falls back after the train
STATES = {"Marion2009": ["CN", "F", "A", "Km", "tau1"],
          "Marion2013": ["CN", "F", "A", "Km", "tau1", "theta", "omega"]}
STATES["Marion2013PulseWidth"] = STATES["Marion2013"]


def stimulation(p: dict, t: float, Km: float) -> float:
    """Es of Ding's pulse train with R0 = Km + r0_km."""
    fired = [i for i, ti in enumerate(TIMES) if ti <= t]
    Es = 0.0
    for i in fired:
        R = 1.0 if i == 0 else 1.0 + (Km + p["r0_km"] - 1.0) * math.exp(-(TIMES[i] - TIMES[i - 1]) / p["tau_c"])
        Es += ETA[i] * R * math.exp(-(t - TIMES[i]) / p["tau_c"])
    return Es / p["tau_c"]


def rhs(model: str, t: float, y) -> list[float]:
    """d(states)/dt in SI (rad), computed from the papers' equations in degrees."""
    p = PARAMS[model]
    CN, F, A, Km, tau1 = y[:5]
    if model == "Marion2009":
        d = p["theta_star_deg"] - THETA_2009
        scale = A * (1 + p["a_deg"] * d ** 2 + p["b_deg"] * d)
    else:
        theta_deg, omega_deg = y[5] / DEG, y[6] / DEG
        d = 90.0 - theta_deg
        A_theta = A * (1 + p["a_deg"] * d ** 2 + p["b_deg"] * d)
        if model == "Marion2013PulseWidth":
            last = max(i for i, ti in enumerate(TIMES) if ti <= t)
            A_theta *= 1 - math.exp(-(WIDTHS[last] - p["pd0"]) / p["pdt"])
        scale = A_theta + p["V1_deg"] * theta_deg * math.exp(-p["V2_deg"] * theta_deg) * omega_deg
        accel_deg = p["L_I_deg"] * ((F_LOAD + p["FM"]) * math.cos(theta_deg * DEG) - F)  # deg/s2
    beta = CN / (Km + CN)
    out = [stimulation(p, t, Km) - CN / p["tau_c"], scale * beta - F / (tau1 + p["tau2"] * beta),
           -(A - p["A_rest"]) / p["tau_fat"] + p["alpha_A"] * F,
           -(Km - p["Km_rest"]) / p["tau_fat"] + p["alpha_Km"] * F,
           -(tau1 - p["tau1_rest"]) / p["tau_fat"] + p["alpha_tau1"] * F]
    if model != "Marion2009":
        out += [y[6], accel_deg * DEG]
    return out


def start_values(model: str) -> dict:
    values = {"n": len(TIMES), **{f"t_pulse[{i + 1}]": t for i, t in enumerate(TIMES)},
              **{f"eta[{i + 1}]": a for i, a in enumerate(ETA)}}
    if model == "Marion2009":
        values["theta"] = THETA_2009 * DEG
    if model == "Marion2013PulseWidth":
        values.update({f"pd[{i + 1}]": w for i, w in enumerate(WIDTHS)})
    return values


def rest(model: str) -> list[float]:
    p = PARAMS[model]
    y = [0.0, 0.0, p["A_rest"], p["Km_rest"], p["tau1_rest"]]
    return y if model == "Marion2009" else y + [90 * DEG, 0.0]


@pytest.mark.parametrize("model", MODELS)
def test_right_hand_side_matches_the_papers_equations(model):
    import casadi as ca

    sm = symbolic_model(model)
    values = parameter_values(sm, start_values(model))
    p = [values[n] for n in sm.parameters]
    u = [F_LOAD if name == "F_load" else sm.input_starts[name] for name in sm.inputs]
    f = ca.Function("f", [sm.t, sm.x, sm.u, sm.p, sm.r], [sm.f])
    tau = np.array(ca.Function("tau", [sm.p], [sm.tau])(p)).ravel()
    rng = np.random.default_rng(2)
    names = STATES[model]
    assert sorted(sm.states) == sorted(names)
    for t in (0.003, 0.0305, 0.07, 0.1, 0.125, 0.31):
        y = [rng.uniform(0, 2), rng.uniform(0, 300), PARAMS[model]["A_rest"] * rng.uniform(0.9, 1.0),
             PARAMS[model]["Km_rest"] * rng.uniform(1.0, 1.1), PARAMS[model]["tau1_rest"] * rng.uniform(1.0, 1.1),
             rng.uniform(20, 100) * DEG, rng.uniform(-300, 300) * DEG][:len(names)]
        x = [y[names.index(s)] for s in sm.states]
        actual = np.array(f(t, x, u, p, (t >= tau).astype(float))).ravel()
        expected = rhs(model, t, y)
        expected = np.array([expected[names.index(s)] for s in sm.states])
        assert np.max(np.abs(actual - expected) / np.maximum(1.0, np.abs(expected))) < 1e-9, (model, t)


def reference(model: str, samples: np.ndarray) -> np.ndarray:
    """The states at `samples` by DOP853 from pulse to pulse (rtol 1e-12)."""
    y = rest(model)
    edges = TIMES + [samples[-1]]
    out = np.zeros((len(samples), len(y)))
    for a, b in zip(edges[:-1], edges[1:]):
        inside = (samples >= a) & (samples <= b)
        sol = solve_ivp(lambda t, y: rhs(model, max(t, a), y), (a, b), y, method="DOP853",
                        rtol=1e-12, atol=1e-12, dense_output=True)
        out[inside] = sol.sol(samples[inside]).T
        y = sol.y[:, -1]
    return out


def simulate(fmu_path, model: str, kind: str):
    starts = start_values(model)
    if model != "Marion2009":
        starts["F_load"] = F_LOAD  # an input held at its start value
    return simulate_fmu(str(fmu_path), fmi_type=kind, start_values=starts, relative_tolerance=1e-11,
                        stop_time=STOP, output_interval=0.0008, output=STATES[model])


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("kind", ["ModelExchange", "CoSimulation"])
def test_fmu_simulation_matches_the_reference_integration(fmu, model, version, kind):
    samples = np.round(np.arange(0.0, STOP + 1e-12, 0.0008), 10)
    result = simulate(fmu(model, version), model, kind)
    names = STATES[model]
    actual = np.array([np.interp(samples, result["time"], result[s]) for s in names]).T
    expected = reference(model, samples)
    for k, name in enumerate(names):
        error = np.max(np.abs(actual[:, k] - expected[:, k])) / np.max(np.abs(expected[:, k]))
        assert error <= 1e-6, f"{model} {name}: relative deviation {error:.2e}"


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("version", [2, 3])
def test_fmu_validates_clean(fmu, model, version):
    assert validate_fmu(str(fmu(model, version))) == []


LEG_ANGLES = {"theta": "deg", "lambda": "deg", "omega": "deg/s"}
ANGLES = {"Marion2009": {"theta": "deg", "theta_star": "deg"}, "Marion2013": LEG_ANGLES,
          "Marion2013PulseWidth": LEG_ANGLES, "Marion2013Stimulated": {"theta": "deg", "omega": "deg/s"},
          "KneeLeg": LEG_ANGLES}


@pytest.mark.parametrize("model", list(ANGLES))
@pytest.mark.parametrize("version", [2, 3])
def test_angles_are_in_rad_shown_in_deg(fmu, model, version):
    """The FMU gives each angle's unit rad (rad/s) a display unit deg (deg/s) of factor 180/pi."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu(model, version)))
    variables = {v.name: v for v in md.modelVariables}
    units = {u.name: u for u in md.unitDefinitions}
    for name, shown in ANGLES[model].items():
        v = variables[name]
        assert (v.unit, v.displayUnit) == ("rad" if shown == "deg" else "rad/s", shown)
        display = next(d for d in units[v.unit].displayUnits if d.name == shown)
        assert float(display.factor) == pytest.approx(180 / math.pi, rel=1e-15)


def test_force_angle_factor_is_the_articles_parabola(fmu):
    """At the article's angles the factor is 1 + a(90 - theta)^2 + b(90 - theta) in degrees;
    the isometric force of one train scales with it (the force is linear in A)."""
    peaks = {}
    for angle in (15.0, 35.0, 55.0, 75.0, 90.0):
        result = simulate_fmu(str(fmu("Marion2009", 2)), start_values={"theta": angle * DEG},
                              relative_tolerance=1e-10, stop_time=0.4, output=["F", "angleFactor"])
        d = 90.0 - angle
        assert result["angleFactor"][-1] == pytest.approx(1 - 0.000449 * d ** 2 + 0.0344 * d, rel=1e-12)
        peaks[angle] = float(np.max(result["F"]))
    assert max(peaks, key=peaks.get) == 55.0  # the factor's maximum lies at 51.7 deg


def test_the_unloaded_leg_hangs_at_rest_and_a_train_extends_the_knee(fmu):
    """Without stimulation the leg stays at 90 deg (gravity balanced, cos 90 deg = 0); a load
    makes the same train extend the knee less."""
    rest_run = simulate_fmu(str(fmu("Marion2013", 2)), start_values={"n": 1, "eta[1]": 0.0},
                            relative_tolerance=1e-10, stop_time=1.0, output=["theta", "omega"])
    assert np.max(np.abs(rest_run["theta"] - math.pi / 2)) < 1e-12
    extension = {}
    for load in (0.0, 40.0):
        run = simulate_fmu(str(fmu("Marion2013", 2)), start_values={**start_values("Marion2013"), "F_load": load},
                           relative_tolerance=1e-10, stop_time=STOP, output=["theta"])
        extension[load] = math.pi / 2 - float(np.min(run["theta"]))
    assert extension[0.0] > extension[40.0] > 0


def test_the_released_leg_swings_with_the_exact_pendulum_period(fmu_dir):
    """Unstimulated, theta'' = L_I*FM*cos(theta): with phi = theta - 90 deg, phi'' = -w0^2 sin(phi),
    a pendulum whose period from phi0 is 4 K(sin^2(phi0/2))/w0 (the study's 80 deg release)."""
    from scipy.special import ellipk

    from fatigue_opt.studies.models import PENDULUM_RELEASE, marion2013_extension

    swing = marion2013_extension(fmu_dir)["pendulum"]
    w0 = math.sqrt(MARION2013["L_I_deg"] * DEG * MARION2013["FM"])
    phi0 = (90.0 - PENDULUM_RELEASE) * DEG
    assert swing["period"] == pytest.approx(4 * ellipk(math.sin(phi0 / 2) ** 2) / w0, rel=1e-5)
    assert swing["period_small_angle"] == pytest.approx(2 * math.pi / w0, rel=1e-12)
    assert min(swing["theta_deg"]) == pytest.approx(PENDULUM_RELEASE, abs=1e-3)  # no energy gained or lost
