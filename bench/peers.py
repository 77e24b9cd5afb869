"""Peer methods, written here from the equations (not from the FMU): what users would otherwise run."""
from __future__ import annotations

import time

import casadi as ca
import numpy as np
from scipy.integrate import solve_bvp, solve_ivp
from scipy.optimize import minimize

M0, F, R = 100.0, 0.0206, 0.0084
DING = {"tau_c": 0.020, "R0": 1.143, "A_rest": 3009.0, "Km_rest": 0.103, "tau1_rest": 0.050957,
        "tau2": 0.1244, "tau_fat": 127.0, "alpha_A": -0.4, "alpha_Km": 1.9e-5, "alpha_tau1": 2.1e-5}


def collocation_ipopt(weights, t_final=30.0, intervals=300, degree=4, lower=0.0):
    """Direct collocation (CasADi + IPOPT): the same piecewise-constant effort on the same intervals."""
    started = time.perf_counter()
    wA, wF, wB = weights
    tau = [0.0] + ca.collocation_points(degree, "legendre")
    C = np.zeros((degree + 1, degree + 1))
    D, Bq = np.zeros(degree + 1), np.zeros(degree + 1)
    for j in range(degree + 1):
        p = np.poly1d([1.0])
        for r in range(degree + 1):
            if r != j:
                p *= np.poly1d([1.0, -tau[r]]) / (tau[j] - tau[r])
        D[j], Bq[j] = p(1.0), np.polyint(p)(1.0)
        dp = np.polyder(p)
        C[j] = [dp(t) for t in tau]
    h = t_final / intervals
    X = ca.SX.sym("X", 2, intervals * degree)
    E = ca.SX.sym("E", 2, intervals + 1)
    U = ca.SX.sym("U", intervals)
    g, J = [E[:, 0]], 0
    for k in range(intervals):
        x0 = E[:, k]
        end = D[0] * x0
        for j in range(1, degree + 1):
            xj = X[:, k * degree + j - 1]
            slope = C[0, j] * x0 + sum(C[r, j] * X[:, k * degree + r - 1] for r in range(1, degree + 1))
            f = ca.vertcat(U[k] * (M0 - xj[0] - xj[1]) - F * xj[0] + R * xj[1], F * xj[0] - R * xj[1])
            g.append(h * f - slope)
            end = end + D[j] * xj
            J = J + Bq[j] * h * (wA * xj[0] - wF * xj[1] - wB * U[k] ** 2)
        g.append(end - E[:, k + 1])
    w = ca.vertcat(ca.vec(X), ca.vec(E), U)
    solver = ca.nlpsol("s", "ipopt", {"x": w, "f": -J, "g": ca.vertcat(*g)},
                       {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-10,
                        "ipopt.bound_relax_factor": 0.0})
    n_states = X.numel() + E.numel()
    lbx = np.concatenate([np.full(n_states, -np.inf), np.full(intervals, lower)])
    sol = solver(x0=np.concatenate([np.zeros(n_states), np.full(intervals, 0.5)]), lbx=lbx, ubx=np.inf, lbg=0, ubg=0)
    return {"J": -float(sol["f"]), "time": time.perf_counter() - started,
            "status": solver.stats()["return_status"]}


def pontryagin_bvp(weights, t_final=30.0, nodes=301, lower=0.0, guess=None, max_nodes=100_000):
    """The thesis' own method: the two-point boundary-value problem of Pontryagin's principle
    (u* = lambda1*Muc/(2 wB), clipped at the bound), solved by scipy's solve_bvp. Its control is
    continuous in time, not piecewise constant. `guess(t)` -> (MA, MF, lambda1, lambda2)."""
    started = time.perf_counter()
    wA, wF, wB = weights

    def control(y):
        u = y[2] * (M0 - y[0] - y[1]) / (2 * wB)
        return np.maximum(u, lower) if lower is not None else u

    def rhs(t, y):
        MA, MF, l1, l2 = y
        u = control(y)
        return np.vstack([u * (M0 - MA - MF) - F * MA + R * MF, F * MA - R * MF,
                          -(wA + l1 * (-u - F) + l2 * F), -(-wF + l1 * (-u + R) - l2 * R)])

    def bc(ya, yb):
        return np.array([ya[0], ya[1], yb[2], yb[3]])

    t = np.linspace(0.0, t_final, nodes)
    start = np.zeros((4, nodes)) if guess is None else guess(t)
    sol = solve_bvp(rhs, bc, t, start, tol=1e-8, max_nodes=max_nodes)
    u = control(sol.sol(t)) if sol.success else None
    J = None
    if sol.success:
        dense = np.linspace(0.0, t_final, 30001)
        y = sol.sol(dense)
        uu = control(y)
        J = float(np.trapezoid(wA * y[0] - wF * y[1] - wB * uu ** 2, dense))
    return {"J": J, "time": time.perf_counter() - started, "status": sol.message, "success": bool(sol.success),
            "control": u}


def ding_final_force(times, t_final=0.4, p=DING) -> float:
    """F(T) of a train with all amplitudes 1: pure-Python right-hand side, scipy RK45, stopping at pulses."""
    times = np.sort(np.asarray(times, float))
    R_ = [1.0] + [1.0 + (p["R0"] - 1.0) * np.exp(-(times[i] - times[i - 1]) / p["tau_c"]) for i in range(1, len(times))]

    def rhs(t, y, active):
        CN, Fo, A, Km, tau1 = y
        Es = sum(R_[i] * np.exp(-(t - times[i]) / p["tau_c"]) for i in range(active)) / p["tau_c"]
        beta = CN / (Km + CN)
        return [Es - CN / p["tau_c"], A * beta - Fo / (tau1 + p["tau2"] * beta),
                -(A - p["A_rest"]) / p["tau_fat"] + p["alpha_A"] * Fo,
                -(Km - p["Km_rest"]) / p["tau_fat"] + p["alpha_Km"] * Fo,
                -(tau1 - p["tau1_rest"]) / p["tau_fat"] + p["alpha_tau1"] * Fo]

    y = np.array([0.0, 0.0, p["A_rest"], p["Km_rest"], p["tau1_rest"]])
    edges = [0.0] + [t for t in times if 0.0 < t < t_final] + [t_final]
    for a, b in zip(edges[:-1], edges[1:]):
        if b > a:
            y = solve_ivp(rhs, (a, b), y, args=(int(np.sum(times <= a)),), rtol=1e-8, atol=1e-8).y[:, -1]
    return float(y[1])


def slsqp_python(initial, t_final=0.4, gap=0.010):
    """The paper's MATLAB approach (fmincon): SLSQP, finite-difference gradients, one start."""
    started = time.perf_counter()
    n = len(initial)
    z0 = np.asarray(initial[1:], float)

    def gaps(z):
        return np.diff(np.concatenate([[0.0], z, [t_final]])) - gap

    result = minimize(lambda z: -ding_final_force(np.concatenate([[0.0], z]), t_final), z0, method="SLSQP",
                      constraints=[{"type": "ineq", "fun": gaps}], bounds=[(0.0, t_final)] * (n - 1),
                      options={"maxiter": 200, "ftol": 1e-10})
    return {"F": -float(result.fun), "time": time.perf_counter() - started, "status": result.message,
            "iterations": int(result.nit)}
