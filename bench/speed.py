"""The rows of issue 10, measured side by side in one run (medians of 3): the optimizer's time
(result.json solver.wall_time) against CasADi+IPOPT collocation and against SciPy SLSQP over a
Python right-hand side; the whole `fatigue-opt solve` command; and the 'limit' row, the C
kernels alone (FMI calls and costate in fmi_loops.c, timed without the Python around them)
next to the product's time per evaluation. Ratio = product time / peer time (< 1: faster)."""
from __future__ import annotations

import compileall
import importlib.util
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from fatigue_opt import paths
from fatigue_opt.api import solve
from fatigue_opt.problems import load_problem
from fatigue_opt.studies.published import THESIS_WEIGHTS

from .peers import collocation_ipopt, slsqp_python

REPEATS = 3


def _median(run, repeats=REPEATS):
    """(median seconds, last result) of `run()` returning (seconds, result)."""
    times, result = [], None
    for _ in range(repeats):
        seconds, result = run()
        times.append(seconds)
    return statistics.median(times), result


def _product(problem, fmu_dir):
    def run():
        solution = solve(problem, fmu_dir)
        return solution.solver["wall_time"], solution
    return _median(run)


def effort_rows(fmu_dir, cases):
    """J1 at (intervals, T): product vs direct collocation on the same intervals."""
    base = load_problem(paths.PROBLEMS / "j1.toml")
    rows = []
    for intervals, t_final in cases:
        problem = replace(base, intervals=intervals, t_final=t_final)
        t_product, solution = _product(problem, fmu_dir)
        t_peer, peer = _median(lambda: ((r := collocation_ipopt(THESIS_WEIGHTS["J1"], t_final, intervals))["time"], r))
        rows.append((f"J1, N = {intervals}, T = {t_final:g} s", solution.objective, t_product, "CasADi+IPOPT collocation",
                     peer["J"], t_peer))
    return rows


def pulse_rows(fmu_dir, counts):
    """Pulse times, n pulses over n * 50 ms: product (default multi-start) vs SLSQP, one start."""
    base = load_problem(paths.PROBLEMS / "bakir_times.toml")
    rows = []
    for n in counts:
        t_final = 0.05 * n
        problem = replace(base, count=n, t_final=t_final, times=None)
        t_product, solution = _product(problem, fmu_dir)
        start = problem.start_times()
        t_peer, peer = _median(lambda: ((r := slsqp_python(start, t_final, problem.min_interval))["time"], r))
        rows.append((f"{n} pulses, T = {t_final:g} s", solution.objective, t_product, "SLSQP, Python RHS, FD", peer["F"],
                     t_peer))
    return rows


def command_rows(fmu_dir):
    """`fatigue-opt solve` start to exit (certificate included) vs the peer's solve, on the
    package's bytecode as an installed package has it (the Makefile's bytecode target)."""
    for package in ("fatigue_opt", "fatigue_opt.gui", "fatigue_opt.build"):
        for folder in importlib.util.find_spec(package).submodule_search_locations:
            if not compileall.compile_dir(folder, quiet=1):
                raise SystemExit(f"bench: {folder} does not compile")
    exe = Path(sys.executable).with_name("fatigue-opt")
    rows = []
    for name, peer_name, peer in (("j1", "CasADi+IPOPT collocation", lambda: collocation_ipopt(THESIS_WEIGHTS["J1"])),
                                  ("bakir_times", "SLSQP, Python RHS, FD",
                                   lambda: slsqp_python(load_problem(paths.PROBLEMS / "bakir_times.toml").start_times()))):
        with tempfile.TemporaryDirectory() as out:
            t_command, _ = _median(lambda: (_wall([str(exe), "--fmu-dir", str(fmu_dir), "solve",
                                                    str(paths.PROBLEMS / f"{name}.toml"), "--out", out]), None))
        t_peer, result = _median(lambda: ((r := peer())["time"], r))
        rows.append((f"`fatigue-opt solve {name}.toml`", None, t_command, peer_name, result.get("J", result.get("F")),
                     t_peer))
    # the floor of any such command: the interpreter and the libraries a solve and its certificate
    # need (the optimizer scipy.optimize, the FMU loader fmpy, the certificate's CasADi)
    t_floor, _ = _median(lambda: (_wall([sys.executable, "-c", "import numpy, scipy.optimize, fmpy, casadi"]), None))
    rows.append(("floor: `python -c 'import numpy, scipy.optimize, fmpy, casadi'`", None, t_floor, rows[0][3],
                 None, rows[0][5]))
    return rows


def _wall(command) -> float:
    started = time.perf_counter()
    subprocess.run(command, check=True, capture_output=True)
    return time.perf_counter() - started


def limit_row(fmu_dir):
    """J1: the C kernels of one forward simulation and one gradient vs the product's evaluation."""
    from fatigue_opt.fmu_driver import FmuFile
    from fatigue_opt.solvers import fmi_loops
    from fatigue_opt.solvers.effort import model_parameters, terminal_weights
    from fatigue_opt.solvers.shooting import InputShooting

    problem = load_problem(paths.PROBLEMS / "j1.toml")
    file = FmuFile(paths.fmu_path(problem.model, fmu_dir))
    shooting = InputShooting(file, "B", problem.interval_edges(), terminal_weights(problem),
                             model_parameters(problem), problem.solver.tolerance)
    u = np.asarray(solve(problem, fmu_dir).control["value"])
    shooting.value_and_gradient(u)  # settles the panels
    library, kernel = fmi_loops.library(), {"t": 0.0}
    original = {name: getattr(library, name) for name in ("forward_sweep", "node_sweep", "jacobian_sweep",
                                                         "costate_sweep")}

    class Timed:  # the library with its kernels timed
        def __getattr__(self, name):
            function = original.get(name) or getattr(library, name)

            def call(*args):
                started = time.perf_counter()
                status = function(*args)
                kernel["t"] += time.perf_counter() - started
                return status
            return call

    def per_call(method, *args, repeats=30):
        real = fmi_loops.library
        fmi_loops.library = lambda: Timed()
        try:
            samples, kernels = [], []
            for _ in range(repeats):
                kernel["t"] = 0.0
                started = time.perf_counter()
                method(*args)
                samples.append(time.perf_counter() - started)
                kernels.append(kernel["t"])
        finally:
            fmi_loops.library = real
        return statistics.median(kernels), statistics.median(samples)

    try:
        forward = per_call(shooting.objective, u)
        gradient = per_call(shooting.value_and_gradient, u)
    finally:
        shooting.close()
        file.close()
    return forward, gradient


def print_tables(fmu_dir, small: bool):
    load = os.getloadavg()
    print(f"\nSpeed (issue 10), medians of {REPEATS}; load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} "
          f"on {os.cpu_count()} cores")
    print("| case | product J | product s | peer | peer J | peer s | ratio product/peer |")
    print("|---|---|---|---|---|---|---|")
    effort_cases = [(300, 30.0)] + ([] if small else [(1000, 30.0), (3000, 30.0), (300, 300.0)])
    # the pulse rows first: the pulse multi-start forks this process, and IPOPT at N = 3000 leaves
    # it 576 MB resident, which makes a fork slower (solvers/pulses.py, _return_free_memory)
    for rows in (lambda: pulse_rows(fmu_dir, [8] if small else [8, 16, 32]), lambda: effort_rows(fmu_dir, effort_cases),
                 lambda: command_rows(fmu_dir)):
        for case, j, t, peer, peer_j, t_peer in rows():
            print(f"| {case} | {'-' if j is None else f'{j:.6f}'} | {t:.3f} | {peer} | "
                  f"{'-' if peer_j is None else f'{peer_j:.6f}'} | {t_peer:.3f} | {t / t_peer:.3f} |", flush=True)
    (k_f, p_f), (k_g, p_g) = limit_row(fmu_dir)
    print("\nLimit (J1, N = 300): the C kernels through the FMI API vs the product's call, ms")
    print("| evaluation | C kernels | product | product / C |")
    print("|---|---|---|---|")
    print(f"| forward simulation (J) | {k_f * 1e3:.3f} | {p_f * 1e3:.3f} | {p_f / k_f:.2f} |")
    print(f"| value and gradient | {k_g * 1e3:.3f} | {p_g * 1e3:.3f} | {p_g / k_g:.2f} |")
