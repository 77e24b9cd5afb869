"""Independent reference integrations of the two models, written from the equations of
../shared/DESIGN.md (not from the Modelica source or the FMU), for the tests to compare with."""
from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

RTOL = ATOL = 1e-12

THREE = {"M0": 100.0, "F": 0.0206, "R": 0.0084}
DING = {"tau_c": 0.020, "R0": 1.143, "A_rest": 3009.0, "Km_rest": 0.103, "tau1_rest": 0.050957,
        "tau2": 0.1244, "tau_fat": 127.0, "alpha_A": -0.4, "alpha_Km": 1.9e-5, "alpha_tau1": 2.1e-5}
BAKIR_TRAIN = [0.0, 0.05, 0.10, 0.15, 0.20, 0.30, 0.35, 0.38]


def three_compartment(effort, t_final: float, samples: np.ndarray, M0=100.0, F=0.0206, R=0.0084):
    """States (MA, MF, int MA, int MF, int B, int B^2) at `samples` for piecewise-constant effort.

    `effort` is a list of (t_start, B) pieces; B is constant until the next piece starts."""
    def rhs(t, y, B):
        MA, MF = y[0], y[1]
        return [B * (M0 - MA - MF) - F * MA + R * MF, F * MA - R * MF, MA, MF, B, B * B]

    starts = [p[0] for p in effort] + [t_final]
    y = np.zeros(6)
    out = np.full((len(samples), 6), np.nan)
    for (t0, B), t1 in zip(effort, starts[1:]):
        y, out = _piece(rhs, (t0, t1), y, samples, out, B)
    return out


def _piece(rhs, span, y, samples, out, *args):
    """Integrate one smooth piece, fill `out` at the samples inside it, return the end state."""
    t0, t1 = span
    inside = (samples >= t0) & (samples <= t1)
    t_eval = samples[inside]
    if not len(t_eval) or t_eval[-1] < t1:
        t_eval = np.append(t_eval, t1)
    sol = solve_ivp(rhs, span, y, args=args, method="DOP853", rtol=RTOL, atol=ATOL, t_eval=t_eval)
    out[inside, : sol.y.shape[0]] = sol.y[:, : inside.sum()].T
    return sol.y[:, -1], out


def ding(times, amplitudes, t_final: float, samples: np.ndarray, p=DING):
    """(CN, F, A, Km, tau1, Es) at `samples`; Es is its right limit at a pulse time."""
    times = list(times)
    R = [1.0] + [1.0 + (p["R0"] - 1.0) * np.exp(-(times[i] - times[i - 1]) / p["tau_c"])
                 for i in range(1, len(times))]

    def Es(t, active):
        return sum(amplitudes[i] * R[i] * np.exp(-(t - times[i]) / p["tau_c"]) for i in range(active)) / p["tau_c"]

    def rhs(t, y, active):
        CN, F, A, Km, tau1 = y
        beta = CN / (Km + CN)
        return [Es(t, active) - CN / p["tau_c"],
                A * beta - F / (tau1 + p["tau2"] * beta),
                -(A - p["A_rest"]) / p["tau_fat"] + p["alpha_A"] * F,
                -(Km - p["Km_rest"]) / p["tau_fat"] + p["alpha_Km"] * F,
                -(tau1 - p["tau1_rest"]) / p["tau_fat"] + p["alpha_tau1"] * F]

    y = np.array([0.0, 0.0, p["A_rest"], p["Km_rest"], p["tau1_rest"]])
    out = np.full((len(samples), 6), np.nan)
    edges = [0.0] + [t for t in times if 0.0 < t < t_final] + [t_final]
    for t0, t1 in zip(edges[:-1], edges[1:]):
        y, out = _piece(rhs, (t0, t1), y, samples, out, sum(1 for t in times if t <= t0))
    out[:, 5] = [Es(t, sum(1 for ti in times if ti <= t)) for t in samples]
    return out


def pulse_muscle(times, gain, t_final: float, p: dict, r0_km: float | None = None, factors=None,
                 leg: dict | None = None) -> np.ndarray:
    """The Ding-family states (CN, F, A, Km, tau1[, theta, omega]) at t_final, pulse to pulse.

    `gain` is a list of each pulse's factor (eta, times a recruitment) or a function
    gain(k, y) of the pulse's index and the states just before it (a controller sampling
    them); R0 = Km + r0_km when r0_km is given, else p["R0"]; the force scale is
    A*factors[last pulse] (width factors; 1 without) and, with `leg` (Marion 2013, its values
    in the article's degrees), times the force-angle factor plus the force-velocity term,
    with the knee's angle and velocity as two more states."""
    deg = np.pi / 180
    fired: list[tuple[float, float]] = []  # (time, gain)

    def Es(t, Km):
        R0 = Km + r0_km if r0_km is not None else p["R0"]
        total = 0.0
        for i, (ti, g) in enumerate(fired):
            R = 1.0 if i == 0 else 1.0 + (R0 - 1.0) * np.exp(-(ti - fired[i - 1][0]) / p["tau_c"])
            total += g * R * np.exp(-(t - ti) / p["tau_c"])
        return total / p["tau_c"]

    def rhs(t, y):
        CN, F, A, Km, tau1 = y[:5]
        scale = A * (factors[len(fired) - 1] if factors is not None and fired else 1.0)
        if leg is not None:
            theta, omega = y[5] / deg, y[6] / deg  # deg, deg/s
            scale = scale * (1 + leg["a_deg"] * (90 - theta) ** 2 + leg["b_deg"] * (90 - theta)) \
                + leg["V1_deg"] * theta * np.exp(-leg["V2_deg"] * theta) * omega
        beta = CN / (Km + CN)
        out = [Es(t, Km) - CN / p["tau_c"], scale * beta - F / (tau1 + p["tau2"] * beta),
               -(A - p["A_rest"]) / p["tau_fat"] + p["alpha_A"] * F,
               -(Km - p["Km_rest"]) / p["tau_fat"] + p["alpha_Km"] * F,
               -(tau1 - p["tau1_rest"]) / p["tau_fat"] + p["alpha_tau1"] * F]
        if leg is not None:
            accel = leg["L_I_deg"] * ((leg["F_load"] + leg["FM"]) * np.cos(y[5]) - F)  # deg/s2
            out += [y[6], accel * deg]
        return out

    y = np.array([0.0, 0.0, p["A_rest"], p["Km_rest"], p["tau1_rest"]] + ([90 * deg, 0.0] if leg else []))
    edges = [t for t in times if t < t_final] + [t_final]
    for k, (t0, t1) in enumerate(zip(edges[:-1], edges[1:])):
        fired.append((t0, gain(k, y) if callable(gain) else gain[k]))
        if t1 > t0:
            y = solve_ivp(rhs, (t0, t1), y, method="DOP853", rtol=RTOL, atol=ATOL).y[:, -1]
    return y


def pi_amplitudes(period: float, F_ref: float, eta0: float, Kp: float, Ki: float):
    """gain(k, y) of ForceController: at pulse k the force sets E and that pulse's amplitude."""
    E = [0.0]

    def gain(k, y):
        E[0] += (F_ref - y[1]) * period
        return min(1.0, max(0.0, eta0 + Kp * (F_ref - y[1]) + Ki * E[0]))

    return gain


def central_differences(J, times, amps, step: float):
    """J(times, amps) and its central differences in the pulse times (the first one, t = 0,
    stays) and in the amplitudes: the gradient an adjoint is compared with."""
    def moved(x, i, d):
        y = np.array(x, float)
        y[i] += d
        return y

    d_t = [(J(moved(times, i, step), amps) - J(moved(times, i, -step), amps)) / (2 * step) for i in range(1, len(times))]
    d_a = [(J(times, moved(amps, i, step)) - J(times, moved(amps, i, -step))) / (2 * step) for i in range(len(amps))]
    return J(times, amps), np.array(d_t), np.array(d_a)
