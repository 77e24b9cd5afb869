"""python -m bench.session: what the FMU state hand-over saves in a session.

On a session of short trains (K = 1), measured in one run:
- per train, the receding horizon as built (the window starts from the handed-over state;
  inside it, amplitude derivatives restore the FMU state saved before each pulse), and
- what each window would add if its start state were re-simulated from t = 0 (the applied
  trains replayed frame by frame), and
- one window Jacobian with the saved states against one that re-runs the window from its
  start for every perturbed amplitude, and
- (unless --no-nmpc) a collocation NMPC peer on the same session, CasADi + IPOPT
  (bench/session_nmpc.py), its amplitudes replayed in the FMU.
Ratios: the other method's time / the product's (>1: the product is faster).
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from fatigue_opt import paths
from fatigue_opt.fmu_driver import FmuFile
from fatigue_opt.session_problem import session_from_dict
from fatigue_opt.solvers import session as S


def problem(trains: int):
    return session_from_dict({"meta": {"name": "bench"}, "model": {"name": "DingForceFatigue"},
                              "session": {"trains": trains, "on": 0.4, "rest": 1.0}, "pulses": {"frequency": 20.0},
                              "task": {"force": 150.0, "window": [0.2, 0.4]}, "horizon": {"trains_ahead": 1}},
                             "bench")


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m bench.session")
    parser.add_argument("--trains", type=int, default=20)
    parser.add_argument("--no-nmpc", action="store_true", help="leave out the collocation NMPC peer")
    args = parser.parse_args(argv)
    p = problem(args.trains)
    wrapper, base = FmuFile(S.session_fmu()), FmuFile(paths.fmu_path("DingForceFatigue"))
    start = S.rest_state(base, {})
    began = time.perf_counter()
    trains = S.receding_horizon(p, wrapper, start)
    total = time.perf_counter() - began
    replay = []  # the start state of window i re-simulated from t = 0
    for i in range(len(trains)):
        t0, state = time.perf_counter(), start
        for done in trains[:i]:
            state = dict(zip(S.STATES, S._apply(p, wrapper, state, done.amplitudes).train_ends[0]))
        replay.append(time.perf_counter() - t0)
        assert np.allclose([state[s] for s in S.STATES], [trains[i].start_state[s] for s in S.STATES], rtol=1e-12)
    window = S.Window(wrapper, p, [(p.times, p.check_times())], trains[-1].start_state)
    eta = np.array(trains[-1].amplitudes).clip(1e-3, 1 - 1e-3)
    t0 = time.perf_counter()
    _, saved_checks, _ = window.jacobian(eta)
    saved = time.perf_counter() - t0
    t0 = time.perf_counter()
    rerun = np.zeros_like(saved_checks)
    for i in range(len(eta)):
        up, down = eta.copy(), eta.copy()
        up[i] += S.AMPLITUDE_STEP
        down[i] -= S.AMPLITUDE_STEP
        rerun[:, i] = (window.evaluate(up).checks - window.evaluate(down).checks) / (2 * S.AMPLITUDE_STEP)
    rerun_time = time.perf_counter() - t0
    window.close()
    peer = None
    if not args.no_nmpc:
        from bench.session_nmpc import rows, run_peer

        peer = run_peer(p, start)
    print(f"session: {p.trains} trains of {p.on} s ({p.count} pulses, amplitudes), {p.rest} s rest, "
          f"hold F >= {p.force:g} N over {p.window[0]:g}-{p.window[1]:g} s, K = 1")
    print("| quantity | time (s) | ratio other / product |\n|---|---|---|")
    print(f"| whole session, receding horizon with hand-over | {total:.2f} | 1 |")
    print(f"| per train (mean of {len(trains)}) | {total / len(trains):.3f} | |")
    print(f"| whole session, each window's start re-simulated from t = 0 | {total + sum(replay):.2f} | "
          f"{(total + sum(replay)) / total:.2f} |")
    print(f"| ... added over the session | {sum(replay):.3f} | |")
    print(f"| ... added for the last window alone | {replay[-1]:.4f} | |")
    print(f"| one window Jacobian, restoring the state saved before each pulse | {saved:.4f} | 1 |")
    print(f"| one window Jacobian, re-running the window per perturbation | {rerun_time:.4f} | "
          f"{rerun_time / saved:.2f} (max difference {np.abs(rerun - saved_checks).max():.2e} N) |")
    if peer is not None:
        print("\n".join(rows(p, wrapper, start, trains, total, peer)))
    wrapper.close()
    base.close()


if __name__ == "__main__":
    main()
