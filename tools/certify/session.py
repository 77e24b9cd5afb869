"""Optimality of one applied train of a session, on its window, on the certificate's own path
(Modelica source -> CasADi -> CVODES, not the FMU): from the train's start state, the costate
gives dA(end)/deta (the objective) and dF(t_k)/deta at every check time of the hold task; the
KKT conditions of  max A(end)  s.t.  F(t_k) >= target, 0 <= eta <= 1  must hold with
nonnegative multipliers of the active constraints, and the costate gradients must agree with
the finite differences of the FMU the solver used.

certify_window does so for a window of K trains (the first applied, the others planned);
the start state enters as the initial state of the symbolic model (certify.pulses.Train's x0).
replay integrates a train forward on the same path, for the check of a whole session file
(certify.session_file)."""
from __future__ import annotations

import numpy as np
from scipy.optimize import nnls

from fatigue_opt.certify.conditions import condition, verdict
from fatigue_opt.certify.feasibility import BOUND_TOLERANCE
from fatigue_opt.certify.pulses import Train, pulse_gradient, pulse_integrators, pulse_parameters
from fatigue_opt.certify.symbolic import symbolic_model
from fatigue_opt.problems import PulseProblem
from fatigue_opt.session_problem import SessionProblem

KKT_TOLERANCE = 1e-5  # relative to max |dA/deta|
GRADIENT_AGREEMENT = 1e-5  # costate against central differences of the FMU, relative
REPLAY_TOLERANCE = 1e-7  # relative: F(t_k) and A(end) on the symbolic path against the stored ones
ACTIVE = 1e-6  # relative to the target (constraints) or absolute (amplitude bounds)


def _pulse_problem(problem: SessionProblem, times, amplitudes, t_final: float, state: str = "A") -> PulseProblem:
    return PulseProblem(name="train", t_final=t_final, count=len(times), optimize=("amplitudes",), times=tuple(times),
                        amplitudes=tuple(amplitudes), weights={state: 1.0}, parameters=dict(problem.parameters))


_INTEGRATORS: dict = {}


def integrators(sm, problem: SessionProblem, times, amplitudes):
    """The symbolic integrators of a train of len(times) pulses (times and amplitudes stay
    symbolic, so one set serves every train of that length and these parameters)."""
    key = (sm.name, len(times), tuple(sorted(problem.parameters.items())))
    if key not in _INTEGRATORS:
        pp = _pulse_problem(problem, times, amplitudes, problem.period)
        _INTEGRATORS[key] = pulse_integrators(sm, pp, pulse_parameters(sm, pp, times, {"amplitudes": amplitudes}))
    return _INTEGRATORS[key]


def rest_state(sm, problem: SessionProblem) -> np.ndarray:
    """The model's start values (Modelica start attributes) for the problem's parameters."""
    pp = _pulse_problem(problem, problem.times, [1.0] * problem.count, problem.period)
    return Train(sm, pp, problem.times, {"amplitudes": [1.0] * problem.count},
                 integrators(sm, problem, problem.times, [1.0] * problem.count)).x0


def replay(sm, problem: SessionProblem, times, amplitudes, x0, at) -> np.ndarray:
    """The states (rows: the instants `at`, train-local, ascending) of one train from x0, by
    CVODES on the symbolic model between the pulse events: independent of the FMU."""
    at = [float(t) for t in at]
    ig = integrators(sm, problem, times, amplitudes)
    train = Train(sm, _pulse_problem(problem, times, amplitudes, at[-1]), times, {"amplitudes": amplitudes}, ig, x0)
    points = sorted(set(train.edges) | set(at))
    x, states = np.asarray(x0, float), {}
    for a, b in zip(points[:-1], points[1:]):  # every event is a point: the relations hold over (a, b)
        x = ig.step(x, a, b - a, train.u, train.p, train.relations(a))
        states[b] = x
    return np.array([states[t] if t in states else np.asarray(x0, float) for t in at])


def _gradient(sm, ig, problem: SessionProblem, times, amplitudes, state: str, t_final: float, x0):
    pp = _pulse_problem(problem, times, amplitudes, t_final, state)
    value, _, d_eta = pulse_gradient(sm, pp, times, amplitudes, ig, x0)
    return value, d_eta


def certify_train(problem: SessionProblem, train: dict, fmu=None) -> dict:
    """The certificate of `train` (a session.json train) as the one-train window that chose it."""
    return certify_window(problem, train["start_state"], train["amplitudes"], 1, train["checks"],
                          train["end_state"]["A"], fmu, train["index"] + 1)


def certify_window(problem: SessionProblem, start: dict, amplitudes, trains: int, stored_checks, stored_A: float,
                   fmu=None, label=None) -> dict:
    """The KKT conditions of the window of `trains` trains that chose a train: max A at the
    window's end s.t. F >= target at every check time of its trains, 0 <= eta <= 1, from the
    state `start`. `stored_checks` are the first train's stored forces, `stored_A` the stored
    A at the window's end."""
    eta = np.array(amplitudes, float)
    # the Modelica domain of eta first: the KKT below counts any eta >= 1 as at its bound, and
    # CVODES cannot integrate some trains outside it (eta_1 = -0.2 on one train: CV_TOO_MUCH_WORK)
    domain = condition("amplitudes within [0, 1]", "largest distance of eta outside [0, 1]",
                       max(0.0, float(np.max(eta - 1.0)), float(np.max(-eta))), BOUND_TOLERANCE, "1")
    if domain["verdict"] == "fails":
        return {"train": label, "verdict": "fails", "conditions": [domain], "objective": None}
    sm = symbolic_model(problem.model)
    x0 = [start[s] for s in sm.states]
    period = problem.period
    times = [i * period + t for i in range(trains) for t in problem.times]
    check_times = [i * period + t for i in range(trains) for t in problem.check_times()]
    ig = integrators(sm, problem, times, eta)
    A_end, g = _gradient(sm, ig, problem, times, eta, "A", trains * period, x0)
    checks, rows = [], []
    for t in check_times:
        value, d = _gradient(sm, ig, problem, times, eta, "F", t, x0)
        checks.append(value)
        rows.append(d)
    checks, C = np.array(checks), np.array(rows)
    target = problem.force
    stored = np.array(stored_checks, float)
    first = checks[:len(stored)]
    replayed = float(max(np.max(np.abs(first - stored) / np.abs(stored)), abs(A_end - stored_A) / abs(A_end)))
    conditions = [domain, condition("stored forces and A reproduced on the symbolic path",
                            "max relative difference of F(t_k) and A(end), CVODES against the stored run",
                            replayed, REPLAY_TOLERANCE, "relative"),
                  condition("hold task met", "max(0, target - min F(t_k)) / target",
                            max(0.0, (target - checks.min()) / target), ACTIVE, "relative")]
    if fmu is not None:
        from fatigue_opt.solvers.session import STATES, Window

        window = Window(fmu, problem, [(problem.times, problem.check_times())] * trains, start)
        try:
            _, d_checks, d_final = window.jacobian(eta)
        finally:
            window.close()
        costate = np.vstack([g, C])
        differences = np.vstack([d_final[STATES.index("A")], d_checks])
        agreement = float(np.max(np.abs(costate - differences)) / max(1e-12, np.max(np.abs(differences))))
        conditions.append(condition("costate gradients = FMU finite differences",
                                    "max |d(A, F_k)/deta costate - differences| / max |differences|",
                                    agreement, GRADIENT_AGREEMENT, "relative"))
    # stationarity of max A: g + sum mu_k C_k + sum nu_low e_i - sum nu_up e_i = 0, all >= 0
    active = np.flatnonzero(checks - target <= ACTIVE * target)
    low, up = np.flatnonzero(eta <= ACTIVE), np.flatnonzero(eta >= 1 - ACTIVE)
    eye = np.eye(len(eta))
    M = np.hstack([C[active].T, eye[:, low], -eye[:, up]]) if len(active) + len(low) + len(up) else np.zeros((len(eta), 0))
    if M.shape[1]:
        y, _ = nnls(M, -g, maxiter=50 * M.shape[1])
        residual = g + M @ y
    else:
        y, residual = np.zeros(0), g
    scale = max(1e-12, float(np.max(np.abs(g))))
    conditions.append(condition("KKT stationarity with multipliers >= 0",
                                "max |dA/deta + sum mu_k dF_k/deta + bound multipliers| / max |dA/deta| "
                                "(nonnegative least squares over the active constraints)",
                                float(np.max(np.abs(residual))) / scale, KKT_TOLERANCE, "relative"))
    return {"train": label, "verdict": verdict(conditions), "conditions": conditions,
            "multipliers": {"hold": dict(zip([float(check_times[k]) for k in active],
                                             y[:len(active)].tolist())),
                            "active_lower": low.tolist(), "active_upper": up.tolist()},
            "objective": A_end}
