"""Published numbers of the two seed documents, in one place.

Chiu (2023), master thesis, National Taiwan University, Tables 4-1 to 4-4: metrics of the
optimal brain-effort strategies (MATLAB bvp5c, no bound on B) and of the constant effort
B = 10 1/s. Bakir, Bonnard, Bourdin, Rouot (2020), hal-02053566, Tables 1 and 2 and the text:
optimal pulse trains for n = 8, T = 0.4 s, I_m = 10 ms.
"""
from __future__ import annotations

import functools

THESIS_SOURCE = ("Y.-T. Chiu, The optimal control strategy for studying sustained muscle force production "
                 "based on optimal control theory, master thesis, National Taiwan University, 2023")
BAKIR_SOURCE = ("T. Bakir, B. Bonnard, L. Bourdin, J. Rouot, Direct and indirect methods to optimize the "
                "muscular force response to a pulse train of electrical stimulation, hal-02053566, 2020")

# name -> (wA, wF, wB), the objective int (wA*MA - wF*MF - wB*B^2) dt of eqs. 3.2.1-3.2.10
THESIS_WEIGHTS = {
    "J1": (1, 0, 1), "J1 2MA": (2, 0, 1), "J1 2B2": (1, 0, 2),
    "J2": (1, 1, 1), "J2 2MA": (2, 1, 1), "J2 2MF": (1, 2, 1), "J2 2B2": (1, 1, 2),
    "J3": (0, 1, 1), "J3 2MF": (0, 2, 1), "J3 2B2": (0, 1, 2),
}
THESIS_BASELINE = "no strategy (B = 10)"
THESIS_BASELINE_EFFORT = 10.0  # 1/s
THESIS_TABLE = {  # name -> a (%.s), b (%.s), c (1), a/b, a/c, a/(bc)   [table]
    "J1": (1978.7, 605.97, 71.47, 3.27, 27.69, 0.0456, "4-1, 4-2"),
    "J1 2MA": (2062.1, 631.31, 73.81, 3.27, 27.94, 0.044, "4-2"),
    "J1 2B2": (2050.4, 625.83, 38.02, 3.28, 53.93, 0.086, "4-2"),
    "J2": (1945.4, 591.22, 68.25, 3.29, 28.51, 0.048, "4-1, 4-3"),
    "J2 2MA": (2036.3, 620.33, 74.17, 3.28, 27.45, 0.044, "4-3"),
    "J2 2MF": (1902.3, 571.44, 62.76, 3.33, 30.31, 0.053, "4-3"),
    "J2 2B2": (2003.8, 604.37, 36.55, 3.32, 54.82, 0.09, "4-3"),
    "J3": (1776.5, 538.46, 47.17, 3.3, 37.66, 0.07, "4-1, 4-4"),
    "J3 2MF": (1629.5, 488.27, 70.91, 3.34, 22.98, 0.048, "4-4"),
    "J3 2B2": (1621.8, 483.9, 35.37, 3.35, 45.85, 0.095, "4-4"),
    THESIS_BASELINE: (2286.3, 703.65, 300.0, 3.25, 7.62, 0.011, "4-1"),
}
METRIC_KEYS = ("a", "b", "c", "a_over_b", "a_over_c", "a_over_bc")


def thesis_metrics(name: str) -> dict[str, float]:
    values = THESIS_TABLE[name]
    return dict(zip(METRIC_KEYS, values[:6]))


def of_thesis_problem(problem) -> bool:
    """The thesis' model and parameters over T = 30 s (j1.toml's), on which its metrics were
    measured; any effort of such a problem is one of the thesis' (B unbounded there)."""
    seed = _seed("j1.toml")
    return _same(problem, seed, ("model", "t_final"))


# Bakir et al.: pulse trains (s) and their published F(T) (N); eta_i = 1
BAKIR_TRAINS = {
    "initial": ([0.0, 0.050, 0.100, 0.150, 0.200, 0.300, 0.350, 0.380], None, "Table 1, starting train"),
    "MATLAB interior-point": ([0.0, 0.0328834, 0.0886003, 0.139, 0.1838992, 0.2656509, 0.3377939, 0.370], 303.2002,
                              "Table 1"),
    "MATLAB active-set": ([0.0, 0.045, 0.090, 0.135, 0.180, 0.26875, 0.31375, 0.34125], 315.6880, "Table 1"),
    "MATLAB SQP": ([0.0, 0.027647, 0.0464705, 0.1358821, 0.1811762, 0.2705878, 0.3158818, 0.34352], 315.6504,
                   "Table 1"),
    "Bocop (direct)": ([0.0, 0.079, 0.144, 0.197, 0.243, 0.284, 0.320, 0.350], 339.3, "Table 2, text"),
    "indirect": ([0.0, 0.080, 0.144, 0.196, 0.242, 0.278, 0.315, 0.357], 337.8, "Table 2, text"),
}
BAKIR_BEST = 339.3  # N, Bocop: the best published F(T)
BAKIR_MATLAB_BEST = 315.6  # N, fmincon active set, as quoted in section 1.2.2
# Table 2, necessary conditions Theta_i at the indirect solution, i = 2..8
BAKIR_THETA = (-0.11, -5.45, -62.9, -725, -1779, -26550, -76763)


def of_bakir_problem(problem, times, quantities: dict) -> bool:
    """A train of Bakir et al.'s problem (bakir_times.toml): its model and parameters, T, 8 pulses,
    F(T) alone, and the train's amplitudes 1 and gaps of at least 10 ms (to T too), whatever
    the problem optimized."""
    import numpy as np

    from fatigue_opt.certify.feasibility import TIME_TOLERANCE
    from fatigue_opt.modelica import declaration

    seed = _seed("bakir_times.toml")
    if not _same(problem, seed, ("model", "t_final", "count", "weights", "tracking", "charge", "pulse_cost", "counts")):
        return False
    times = np.asarray(times, float)
    gaps = np.diff(np.append(times, seed.t_final))
    return bool(abs(times[0]) <= TIME_TOLERANCE and gaps.min() >= seed.min_interval - TIME_TOLERANCE) and all(
        np.array_equal(np.asarray(quantities[name], float), seed.start_values(quantity))
        for name, quantity in declaration(seed.model).pulse.quantities.items())


def _same(problem, seed, fields) -> bool:
    """The same in `fields` and in the model's parameters (a value set to its Modelica default
    is no change)."""
    from fatigue_opt.modelica import declaration

    def changed(p) -> dict:
        declared = declaration(p.model).parameters
        return {k: v for k, v in p.parameters.items() if k not in declared or v != declared[k].start}

    return all(getattr(problem, f) == getattr(seed, f) for f in fields) and changed(problem) == changed(seed)


@functools.cache  # every certificate compares with a seed problem: parse its file once
def _seed(file: str):
    from fatigue_opt import paths
    from fatigue_opt.problems import load_problem

    return load_problem(paths.PROBLEMS / file)
