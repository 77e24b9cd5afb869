"""An independent direct collocation of the thesis problems (CasADi + IPOPT), written here from
the equations of ../shared/DESIGN.md: the same piecewise-constant effort on the same intervals,
Legendre collocation of degree 4 on each interval."""
from __future__ import annotations

import casadi as ca
import numpy as np

M0, F, R = 100.0, 0.0206, 0.0084


def _collocation(degree: int):
    tau = [0.0] + ca.collocation_points(degree, "legendre")
    C = np.zeros((degree + 1, degree + 1))  # derivative of the Lagrange basis at the points
    D = np.zeros(degree + 1)  # basis at tau = 1
    B = np.zeros(degree + 1)  # quadrature weights
    for j in range(degree + 1):
        p = np.poly1d([1.0])
        for r in range(degree + 1):
            if r != j:
                p *= np.poly1d([1.0, -tau[r]]) / (tau[j] - tau[r])
        D[j] = p(1.0)
        dp = np.polyder(p)
        for r in range(degree + 1):
            C[j, r] = dp(tau[r])
        B[j] = np.polyint(p)(1.0)
    return C, D, B


def solve_collocation(weights, exponents=(1.0, 1.0), t_final=30.0, intervals=300, lower=0.0, degree=4,
                      elements=1, initial_control=None) -> tuple[float, np.ndarray]:
    """max int (wA*MA^pA - wF*MF^pF - wB*B^2) dt, B constant per interval, B >= lower.

    `initial_control` starts IPOPT from a given effort (for nonconvex objectives, whose local
    optima depend on the start)."""
    wA, wF, wB = weights
    pA, pF = exponents
    C, D, Bq = _collocation(degree)
    h = t_final / intervals / elements
    x = ca.MX.sym("x", 2)
    u = ca.MX.sym("u")
    ode = ca.Function("f", [x, u], [ca.vertcat(u * (M0 - x[0] - x[1]) - F * x[0] + R * x[1], F * x[0] - R * x[1])])
    running = ca.Function("L", [x, u], [wA * x[0] ** pA - wF * x[1] ** pF - wB * u ** 2])
    tau = [0.0] + ca.collocation_points(degree, "legendre")
    guess = _states_along(initial_control, t_final, intervals) if initial_control is not None else None
    w, w0, lbw, ubw, g = [], [], [], [], []
    J = 0
    xk = ca.MX.sym("x0", 2)
    w.append(xk), w0.append([0.0, 0.0]), lbw.append([0.0, 0.0]), ubw.append([0.0, 0.0])
    for k in range(intervals):
        uk = ca.MX.sym(f"u{k}")
        w.append(uk), w0.append([0.5 if initial_control is None else initial_control[k]]), lbw.append([lower if lower is not None else -ca.inf]), ubw.append([ca.inf])
        for e in range(elements):
            points = [ca.MX.sym(f"x{k}_{e}_{j}", 2) for j in range(degree)]
            start = (k * elements + e) * h
            for j, p in enumerate(points):
                w.append(p), lbw.append([-ca.inf] * 2), ubw.append([ca.inf] * 2)
                w0.append(guess(start + tau[j + 1] * h) if guess else [0.0, 0.0])
            end = D[0] * xk
            for j in range(1, degree + 1):
                slope = C[0, j] * xk + sum(C[r, j] * points[r - 1] for r in range(1, degree + 1))
                g.append(h * ode(points[j - 1], uk) - slope)
                end = end + D[j] * points[j - 1]
                J = J + Bq[j] * running(points[j - 1], uk) * h
            xk = ca.MX.sym(f"x{k}_{e}_end", 2)
            w.append(xk), lbw.append([-ca.inf] * 2), ubw.append([ca.inf] * 2)
            w0.append(guess(start + h) if guess else [0.0, 0.0])
            g.append(end - xk)
    nlp = {"x": ca.vertcat(*w), "f": -J, "g": ca.vertcat(*g)}
    solver = ca.nlpsol("collocation", "ipopt", nlp, {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes",
                                                   "ipopt.tol": 1e-10, "ipopt.max_iter": 3000,
                                                   "ipopt.bound_relax_factor": 0.0, "expand": True})
    sol = solver(x0=np.concatenate(w0), lbx=np.concatenate(lbw), ubx=np.concatenate(ubw), lbg=0, ubg=0)
    assert solver.stats()["success"], solver.stats()["return_status"]
    values = np.array(sol["x"]).ravel()
    per_interval = 1 + elements * (degree + 1) * 2
    controls = np.array([values[2 + k * per_interval] for k in range(intervals)])
    return -float(sol["f"]), controls


def _states_along(control, t_final: float, intervals: int):
    """(MA, MF)(t) for a piecewise-constant effort, to start IPOPT from a consistent point."""
    from scipy.integrate import solve_ivp

    h = t_final / intervals
    pieces, y = [], np.zeros(2)
    for k in range(intervals):
        sol = solve_ivp(lambda t, x, b=control[k]: [b * (M0 - x[0] - x[1]) - F * x[0] + R * x[1], F * x[0] - R * x[1]],
                        (k * h, (k + 1) * h), y, rtol=1e-10, atol=1e-10, dense_output=True)
        pieces.append(sol.sol)
        y = sol.y[:, -1]
    return lambda t: list(pieces[min(int(t / h), intervals - 1)](t))
