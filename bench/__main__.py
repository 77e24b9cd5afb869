"""python -m bench: the product against peer methods on the seed problems, measured in one run.

Prints, for each problem: the objective and wall time of each method and the ratio of its time
to the product's (>1: the product is faster)."""
from __future__ import annotations

import argparse
import time

from fatigue_opt import paths
from fatigue_opt.api import ensure_fmus, solve
from dataclasses import replace

from fatigue_opt.problems import load_problem
from fatigue_opt.studies.published import BAKIR_TRAINS, THESIS_WEIGHTS

from .peers import collocation_ipopt, pontryagin_bvp, slsqp_python


def _fmt(x, digits=9):
    return "-" if x is None else f"{x:.{digits}g}"


def thesis(fmu_dir, only=None):
    print("\nThesis objectives (N = 300, T = 30 s, B >= 0): J and wall time (s); ratio = peer time / product time")
    print("| objective | product J | product s | collocation+IPOPT J | s | ratio | solve_bvp (PMP) J | s | ratio "
          "| solve_bvp from the product's optimum: J (continuous-time) | s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    totals = {"product": 0.0, "ipopt": 0.0, "bvp": 0.0}
    for name, weights in THESIS_WEIGHTS.items():
        if only and name not in only:
            continue
        problem = load_problem(paths.PROBLEMS / f"{name.lower().replace(' ', '_')}.toml")
        started = time.perf_counter()
        product = solve(problem, fmu_dir)
        t_product = time.perf_counter() - started
        ipopt = collocation_ipopt(weights)
        bvp = pontryagin_bvp(weights)
        warm = pontryagin_bvp(weights, nodes=3001, guess=_guess_from(product))
        totals["product"] += t_product
        totals["ipopt"] += ipopt["time"]
        totals["bvp"] += bvp["time"]
        bvp_j = bvp["J"] if bvp["success"] else None
        print(f"| {name} | {product.objective:.9g} | {t_product:.2f} | {ipopt['J']:.9g} | {ipopt['time']:.2f} | "
              f"{ipopt['time'] / t_product:.1f} | {_fmt(bvp_j)}{'' if bvp['success'] else ' (failed)'} | "
              f"{bvp['time']:.2f} | {bvp['time'] / t_product:.1f} | "
              f"{_fmt(warm['J'] if warm['success'] else None)} | {warm['time']:.2f} |")
    baseline = load_problem(paths.PROBLEMS / "thesis_baseline.toml")
    started = time.perf_counter()
    solve(baseline, fmu_dir)
    totals["product"] += time.perf_counter() - started
    print(f"\nall ten objectives plus baseline: product {totals['product']:.2f} s, collocation+IPOPT "
          f"{totals['ipopt']:.2f} s (ratio {totals['ipopt'] / totals['product']:.1f}), solve_bvp {totals['bvp']:.2f} s "
          f"(ratio {totals['bvp'] / totals['product']:.1f})")
    print("(solve_bvp solves the continuous-time problem, whose J is not limited by a piecewise-constant effort)")


def _guess_from(solution):
    """(MA, MF, lambda1, lambda2)(t) of a solved problem, for starting solve_bvp."""
    import numpy as np

    from fatigue_opt.certify import certify_result
    from fatigue_opt.results import solution_to_dict

    costate = certify_result(solution_to_dict(solution))["costate"]
    t_c = np.array(costate["time"])
    lam1 = np.array(costate.get("lambda_MA", np.zeros_like(t_c)))
    lam2 = np.array(costate.get("lambda_MF", np.zeros_like(t_c)))
    tr = solution.trajectory
    return lambda t: np.vstack([np.interp(t, tr["time"], tr["MA"]), np.interp(t, tr["time"], tr["MF"]),
                                np.interp(t, t_c, lam1), np.interp(t, t_c, lam2)])


def bakir(fmu_dir):
    print("\nBakir et al. pulse times (n = 8, T = 0.4 s, I_m = 10 ms): F(T) (N) and wall time (s)")
    print("| method | F(T) | s | ratio to product |")
    print("|---|---|---|---|")
    problem = load_problem(paths.PROBLEMS / "bakir_times.toml")
    started = time.perf_counter()
    product = solve(problem, fmu_dir)
    t_product = time.perf_counter() - started
    started = time.perf_counter()
    single = solve(replace(problem, solver=replace(problem.solver, starts=1)), fmu_dir)
    t_single = time.perf_counter() - started
    peer = slsqp_python(BAKIR_TRAINS["initial"][0])
    print(f"| product, {problem.solver.starts} starts | {product.objective:.4f} | {t_product:.2f} | 1.0 |")
    print(f"| product, 1 start (the paper's train) | {single.objective:.4f} | {t_single:.2f} | "
          f"{t_single / t_product:.2f} |")
    print(f"| SLSQP, pure-Python RHS, finite differences (fmincon-like), 1 start | {peer['F']:.4f} | "
          f"{peer['time']:.2f} | {peer['time'] / t_product:.1f} |")


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m bench", description=__doc__)
    parser.add_argument("--only", nargs="*", help="thesis objectives to run (default: all)")
    parser.add_argument("--skip-thesis", action="store_true")
    parser.add_argument("--skip-bakir", action="store_true")
    parser.add_argument("--speed", action="store_true", help="the speed rows of issue 10 (bench/speed.py)")
    parser.add_argument("--small", action="store_true", help="with --speed: only J1 at N = 300 and 8 pulses")
    parser.add_argument("--session", type=int, metavar="TRAINS", default=None,
                        help="the session bench (bench/session.py, with the collocation NMPC peer) on TRAINS trains")
    args = parser.parse_args(argv)
    fmu_dir = ensure_fmus()
    if args.speed:
        from .speed import print_tables

        print_tables(fmu_dir, args.small)
        return
    if args.session:
        from .session import main as session_bench

        session_bench(["--trains", str(args.session)])
        return
    if not args.skip_thesis:
        thesis(fmu_dir, args.only)
    if not args.skip_bakir:
        bakir(fmu_dir)


if __name__ == "__main__":
    main()
