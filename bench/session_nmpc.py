"""python -m bench.session_nmpc: the session's receding horizon against a collocation NMPC peer
(CasADi + IPOPT), on the same session, measured in one run.

Same model: Ding et al. (2003) as bench.peers writes it (its DING constants, not the FMU), with
the pulses as they are in the Modelica source: Es is the sum of exponentials of the pulses
given, each an exact function of its amplitude on the fixed grid (no pulse shape, no smoothing);
the collocation's elements start at every pulse, so nothing is smeared across one.
Same task: F >= target at the same instants (1 us before each pulse in the hold window, and
its end: element edges there, not at the pulse). Same objective: max A at the window's end,
amplitudes in [0, 1], K trains ahead, the first applied; the peer hands its own state on.
Same start: the first window from amplitudes 1 (as the product's SLSQP) and the states of a
simulation with them; each later window from the previous solution shifted by one train.
Both strategies are also replayed in the FMU, so that a difference of the model (collocation
error) is told apart from one of the optimum.
"""
from __future__ import annotations

import argparse
import time

import casadi as ca
import numpy as np

from bench.peers import DING
from bench.session import problem as bench_problem
from fatigue_opt import paths
from fatigue_opt.fmu_driver import FmuFile
from fatigue_opt.solvers import session as S

TAU_C, R0 = DING["tau_c"], DING["R0"]
DROPPED = 40 * TAU_C  # s: a pulse's term exp(-t/tau_c) is below 5e-18 after this, left out


def rhs(x, es):
    CN, F, A, Km, tau1 = x[0], x[1], x[2], x[3], x[4]
    p, beta = DING, CN / (Km + CN)
    return ca.vertcat(es - CN / TAU_C, A * beta - F / (tau1 + p["tau2"] * beta),
                      -(A - p["A_rest"]) / p["tau_fat"] + p["alpha_A"] * F,
                      -(Km - p["Km_rest"]) / p["tau_fat"] + p["alpha_Km"] * F,
                      -(tau1 - p["tau1_rest"]) / p["tau_fat"] + p["alpha_tau1"] * F)


def edges(problem, trains: int, step: float, rest_growth: float = 1.2, rest_max: float = 0.05):
    """Element edges over the window: every pulse, check time and train end; at most `step`
    apart inside a train, growing geometrically in the rest."""
    period = problem.period
    points = {0.0, trains * period}
    for i in range(trains):
        points |= {i * period + t for t in (*problem.times, *problem.check_times(), problem.on)}
    fixed = sorted(points)
    out = [0.0]
    for a, b in zip(fixed[:-1], fixed[1:]):
        in_rest = (a % period) >= problem.on - 1e-12
        t, h = a, step
        while b - t > h * 1.0001:
            t += h
            out.append(t)
            if in_rest:
                h = min(rest_max, h * rest_growth)
        out.append(b)
    return np.array(out)


class Peer:
    """One window's NLP (x0 a parameter), built once (CasADi SX, IPOPT through nlpsol) and
    solved again from each state, warm from the previous window's solution."""

    def __init__(self, problem, trains: int, degree: int = 4, step: float = 0.0025):
        self.problem, period = problem, problem.period
        self.trains, self.degree = trains, degree
        times = np.concatenate([i * period + np.asarray(problem.times) for i in range(trains)])
        R = np.ones(len(times))
        R[1:] = 1 + (R0 - 1) * np.exp(-np.diff(times) / TAU_C)
        self.grid = grid = edges(problem, trains, step)
        tau = np.array([0.0] + ca.collocation_points(degree, "radau"))
        C = np.zeros((degree + 1, degree + 1))
        for j in range(degree + 1):
            p = np.poly1d([1.0])
            for r in range(degree + 1):
                if r != j:
                    p *= np.poly1d([1.0, -tau[r]]) / (tau[j] - tau[r])
            C[j] = np.polyder(p)(tau)
        self.scale = scale = np.array([1.0, 100.0, 1000.0, 0.1, 0.05])  # CN, F (N), A (N/s), Km, tau1 (s)
        n, m = len(times), len(grid) - 1
        eta = ca.SX.sym("eta", n)
        Z = ca.SX.sym("Z", 5, degree * m)  # scaled states at the collocation points, element by element
        x0 = ca.SX.sym("x0", 5)
        x, at, residuals = x0, {}, []
        self.points = np.zeros(degree * m)  # times of the collocation points (for a first guess)
        for e, (a, b) in enumerate(zip(grid[:-1], grid[1:])):
            h = b - a
            points = [x] + [Z[:, e * degree + j] * scale for j in range(degree)]
            for j in range(1, degree + 1):
                t = a + tau[j] * h
                self.points[e * degree + j - 1] = t
                live = np.flatnonzero((times <= a + 1e-12) & (t - times < DROPPED))
                es = sum(eta[i] * (R[i] * np.exp(-(t - times[i]) / TAU_C) / TAU_C) for i in live) if len(live) else 0
                slope = sum(C[r, j] * points[r] for r in range(degree + 1))
                residuals.append((slope - h * rhs(points[j], es)) / scale)
            x = points[-1]
            at[round(b, 12)] = x
        checks = [i * period + t for i in range(trains) for t in problem.check_times()]
        F = ca.vertcat(*[at[round(t, 12)][1] for t in checks])
        ends = [at[round((i + 1) * period, 12)] for i in range(trains)]
        w = ca.vertcat(eta, ca.vec(Z))
        g = ca.vertcat(*residuals, (F - problem.force) / problem.force)
        # objective -A(end) / 10: with / 1000 (A's size) IPOPT crept from the cold start and stopped at
        # its iteration limit (1000) short of the optimum; with / 10 and the adaptive barrier
        # update it reached the same optimum as SLSQP in 85 iterations (one 8-pulse train)
        self._nlp = {"x": w, "p": x0, "f": -ends[-1][2] / 10.0, "g": g}
        self.solver = ca.nlpsol("peer", "ipopt", self._nlp,
                                {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-10,
                                                                "mu_strategy": "adaptive", "max_iter": 1000}})
        self.outputs = ca.Function("outputs", [w, x0], [ends[0], ends[-1][2], F])
        self.n, self.m, self.collocation = n, m, 5 * degree * m
        self.lbg = np.concatenate([np.zeros(len(residuals) * 5), np.zeros(len(checks))])
        self.ubg = np.concatenate([np.zeros(len(residuals) * 5), np.full(len(checks), np.inf)])
        self.lbx = np.concatenate([np.zeros(n), np.full(self.collocation, -np.inf)])
        self.ubx = np.concatenate([np.ones(n), np.full(self.collocation, np.inf)])
        self.elements = m
        self.previous = None  # the last solution (for the shift of the next window)

    def first_guess(self, state: np.ndarray, eta: np.ndarray) -> np.ndarray:
        """The states at the collocation points from a simulation of the same equations with
        these amplitudes (scipy, between the element edges): a cold start the solver can use."""
        from scipy.integrate import solve_ivp

        period, times = self.problem.period, None
        times = np.concatenate([i * period + np.asarray(self.problem.times) for i in range(self.trains)])
        R = np.ones(len(times))
        R[1:] = 1 + (R0 - 1) * np.exp(-np.diff(times) / TAU_C)
        f = ca.Function("f", [X := ca.SX.sym("x", 5), E := ca.SX.sym("es")], [rhs(X, E)])

        def derivative(t, x):
            on = times <= t + 1e-12
            es = np.sum(eta[on] * R[on] * np.exp(-(t - times[on]) / TAU_C)) / TAU_C
            return np.array(f(x, es)).ravel()

        Z, x = np.zeros((5, len(self.points))), np.asarray(state, float)
        d = self.degree
        for e, (a, b) in enumerate(zip(self.grid[:-1], self.grid[1:])):
            run = solve_ivp(derivative, (a, b), x, method="LSODA", rtol=1e-8, atol=1e-10,
                            t_eval=self.points[e * d:(e + 1) * d])
            Z[:, e * d:(e + 1) * d] = run.y
            x = run.y[:, -1]
        return np.concatenate([eta, (Z / self.scale[:, None]).ravel(order="F")])

    def solve(self, state: np.ndarray, eta0: np.ndarray, guess: np.ndarray | None = None):
        w0 = self.first_guess(state, eta0) if guess is None else guess
        sol = self.solver(x0=w0, p=state, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg)
        stats = self.solver.stats()
        if not stats["success"]:
            raise RuntimeError(f"IPOPT: {stats['return_status']}")
        w = np.array(sol["x"]).ravel()
        end, A_end, F = (np.array(v).ravel() for v in self.outputs(w, state))
        self.previous = w
        return w, end, float(A_end[0]), F, stats["iter_count"]

    def shifted(self, w: np.ndarray) -> np.ndarray | None:
        """The next window's guess from this solution: one train on (the last train repeated);
        None when the elements per train differ (then a cold start)."""
        if self.trains == 1:
            return w
        per = self.m // self.trains
        if per * self.trains != self.m:
            return None
        count, cols = self.problem.count, 5 * self.degree * per
        eta, Z = w[:self.n], w[self.n:]
        return np.concatenate([eta[count:], eta[-count:], Z[cols:], Z[-cols:]])


def run_peer(p, start: dict, step: float = 0.0025) -> dict:
    """The session by the collocation NMPC: K trains ahead from the peer's own state, the first
    applied, its end state (the peer's model) handed on, the next window warm from the shift."""
    began = time.perf_counter()
    peers = {k: Peer(p, k, step=step) for k in sorted({p.ahead(p.trains - i) for i in range(p.trains)})}
    build = time.perf_counter() - began
    state = np.array([start[s] for s in S.STATES])
    applied, times, iterations, guess, last = [], [], [], None, None
    began = time.perf_counter()
    for i in range(p.trains):
        k = p.ahead(p.trains - i)
        t0 = time.perf_counter()
        warm = peers[k].shifted(last) if last is not None and last.size == peers[k].n + peers[k].collocation else None
        eta0 = np.ones(k * p.count) if last is None else np.resize(last[:peers[k].n], k * p.count)
        w, state, _, _, count = peers[k].solve(state, eta0, warm)
        times.append(time.perf_counter() - t0)
        iterations.append(count)
        applied.append(w[:p.count].clip(0.0, 1.0))
        last = w
    return {"amplitudes": applied, "train_times": times, "time": time.perf_counter() - began, "build": build,
            "iterations": iterations, "end_state": dict(zip(S.STATES, state)),
            "elements": peers[max(peers)].elements, "window": max(peers)}


def replay(p, wrapper, start: dict, trains) -> tuple[float, float]:
    """A at the end and the least F at the check times of these amplitudes, in the FMU, the
    state handed on train by train."""
    x, least = dict(start), []
    for eta in trains:
        run = S._apply(p, wrapper, x, eta)
        least.append(run.checks.min())
        x = dict(zip(S.STATES, run.train_ends[0]))
    return x["A"], min(least)


def rows(p, wrapper, start, product, t_product, peer) -> list[str]:
    """Markdown rows: the peer against the product (time ratio peer / product, >1: the product
    is faster), both strategies replayed in the FMU."""
    A_product, least_product = replay(p, wrapper, start, [t.amplitudes for t in product])
    A_peer, least_peer = replay(p, wrapper, start, peer["amplitudes"])
    per_product = [t.wall_time for t in product]
    difference = np.max(np.abs(np.array(peer["amplitudes"]) - np.array([t.amplitudes for t in product])))
    out = [
        f"| collocation NMPC (CasADi + IPOPT, Radau 4, {peer['elements']} elements per {peer['window']}-train "
        f"window), whole session | {peer['time']:.2f} | {peer['time'] / t_product:.2f} |",
        f"| ... per train, mean (max) | {np.mean(peer['train_times']):.3f} ({max(peer['train_times']):.3f}) | "
        f"{np.mean(peer['train_times']) / np.mean(per_product):.2f} |",
        f"| ... building its NLPs once (not in the session time) | {peer['build']:.2f} | |",
        f"| ... IPOPT iterations per train, mean (max) | {np.mean(peer['iterations']):.1f} "
        f"({max(peer['iterations'])}) | |",
        f"| ... the first window (cold start: {peer['iterations'][0]} iterations) | {peer['train_times'][0]:.2f} | "
        f"{peer['train_times'][0] / per_product[0]:.2f} |"]
    if len(per_product) > 1:
        warm = peer["train_times"][1:]
        out += [f"| ... the later windows (warm from the shift: {np.mean(peer['iterations'][1:]):.1f} iterations, "
                f"at most {max(peer['iterations'][1:])}), mean (max) | {np.mean(warm):.3f} ({max(warm):.3f}) | "
                f"{np.mean(warm) / np.mean(per_product[1:]):.2f} |"]
    out += [
        f"| A at the end, replayed in the FMU (N/s): product / peer | {A_product:.9g} / {A_peer:.9g} | "
        f"difference {A_product - A_peer:.2e} |",
        f"| least F at the check times minus the target, replayed in the FMU (N): product / peer | "
        f"{least_product - p.force:.2e} / {least_peer - p.force:.2e} | target {p.force:g} N |",
        f"| largest amplitude difference; the peer's own A at the end against its FMU replay (N/s) | "
        f"{difference:.2e}; {peer['end_state']['A'] - A_peer:.2e} | |"]
    return out


def main(argv=None):
    from dataclasses import replace

    parser = argparse.ArgumentParser(prog="python -m bench.session_nmpc")
    parser.add_argument("--trains", type=int, default=10)
    parser.add_argument("--ahead", type=int, default=1, help="K, trains in each window")
    parser.add_argument("--step", type=float, default=0.0025, help="s, largest collocation element in a train")
    args = parser.parse_args(argv)
    p = replace(bench_problem(args.trains), trains_ahead=args.ahead)
    wrapper, base = FmuFile(S.session_fmu()), FmuFile(paths.fmu_path("DingForceFatigue"))
    try:
        start = S.rest_state(base, {})
        began = time.perf_counter()
        product = S.receding_horizon(p, wrapper, start)
        t_product = time.perf_counter() - began
        peer = run_peer(p, start, args.step)
        print(f"session: {p.trains} trains of {p.on} s ({p.count} pulses, amplitudes), {p.rest} s rest, "
              f"hold F >= {p.force:g} N over {p.window[0]}-{p.window[1]} s, K = {args.ahead}")
        print("| quantity | time (s) | ratio peer / product |\n|---|---|---|")
        print(f"| receding horizon (FMU state hand-over, SLSQP), whole session | {t_product:.2f} | 1 |")
        print("\n".join(rows(p, wrapper, start, product, t_product, peer)))
    finally:
        wrapper.close()
        base.close()


if __name__ == "__main__":
    main()
