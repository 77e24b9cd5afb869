"""The FMUs reproduce the reproducible numbers of the seed documents."""
from __future__ import annotations

import numpy as np
import pytest

from fmi_harness import Harness

# Chiu (2023), Table 4-1, row "no optimal strategy" (B = 10 1/s for 30 s), and DESIGN.md's
# sanity value of the Ding model for the initial train of Bakir et al.
PUBLISHED_BASELINE = {"a": 2286.3, "b": 703.65, "c": 300.0, "a/b": 3.25, "a/c": 7.62, "a/(bc)": 0.011}
PUBLISHED_F_SANITY = 292.57  # N, F(0.4 s)


def _rounded_like(value: float, published: float) -> float:
    decimals = len(repr(published).split(".")[1]) if "." in repr(published) else 0
    return round(value, decimals)


@pytest.mark.parametrize("version", [2, 3])
def test_constant_effort_reproduces_the_thesis_baseline(fmu, version):
    h = Harness(fmu("ThreeCompartment", version), "CS")
    h.init(tolerance=1e-10, stop=30.0)
    h.set_values(["B"], [10.0])
    # The thesis integrated on a fine bvp5c mesh; 1 ms samples resolve the 0.1 s rise of MA.
    times = np.linspace(0.0, 30.0, 30001)
    samples = [h.get("MA", "MF")]
    for t0, t1 in zip(times[:-1], times[1:]):
        h.step(t0, t1 - t0)
        samples.append(h.get("MA", "MF"))
    own = dict(zip("abc", h.get("a", "b", "c")))
    h.free()
    samples = np.array(samples)
    trapezoid = {"a": np.trapezoid(samples[:, 0], times), "b": np.trapezoid(samples[:, 1], times),
                 "c": np.trapezoid(np.full_like(times, 10.0), times)}
    for metrics in (trapezoid, own):
        a, b, c = metrics["a"], metrics["b"], metrics["c"]
        derived = {**metrics, "a/b": a / b, "a/c": a / c, "a/(bc)": a / (b * c)}
        for key, published in PUBLISHED_BASELINE.items():
            if key == "b":
                # The thesis prints b = 703.65, 0.008 below the exact integral 703.658: its
                # trapezoidal rule ran on the solver's mesh, whose late steps are long; steps of
                # 0.25-0.3 s after t = 1 s give exactly 703.65 (and a = 2286.35).
                assert 0.0 < b - published < 0.01, b
            else:
                assert _rounded_like(derived[key], published) == published, (key, derived[key])
    # the trapezoidal rule on 1 ms samples and the FMU's own integrals agree to its error
    assert trapezoid["a"] == pytest.approx(own["a"], rel=1e-6)


@pytest.mark.parametrize("identifier", ["DingForceFatigue", "BakirInitialTrain"])
@pytest.mark.parametrize("version", [2, 3])
def test_bakir_initial_train_gives_the_sanity_force(fmu, identifier, version):
    h = Harness(fmu(identifier, version), "CS")
    h.init(tolerance=1e-10, stop=0.4)
    h.step(0.0, 0.4)  # one step: the FMU stops on every pulse by itself
    name = "F" if identifier == "DingForceFatigue" else "muscle.F"
    force = h.get(name)[0]
    h.free()
    assert round(force, 2) == PUBLISHED_F_SANITY
