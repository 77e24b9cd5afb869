"""The compiler's frozen work (fmu_build/frozen.py): what changes only at events is computed once
per event, and exponentials of time share one exp per slope.

References: the model's right-hand side as the front end writes it (the Modelica source through
pymoca, before the pass), and for the refresh of the shared factor a closed form."""
from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from fatigue_opt.build.build import build_package
from fatigue_opt.build.frozen import Freezer
from fatigue_opt.modelica import explicit_model
from fmi_harness import Harness
from test_discrete_compiler import package

# exp per evaluation of the right-hand side after the pass: the shared factor of the pulses, and
# Marion 2013's force-velocity term exp(-V2*theta) of the state theta
EXPS = {"DingForceFatigue": 1, "Ding2007": 1, "Hmed2018": 1, "Marion2009": 1, "Marion2013": 2,
        "Marion2013PulseWidth": 2}


def rewritten(model: str):
    em = explicit_model(model)
    freezer = Freezer(em.t, ca.vertcat(em.p, em.r, em.d))
    out = freezer.rewrite(ca.vertcat(em.x, em.u), em.dx)
    fz, (new,), fz_values, rate = freezer.finish([out])
    args = [em.t, em.x, em.u, em.p, em.r, em.d]
    return (em, ca.Function("before", args, [em.dx]), ca.Function("after", args + [fz], [new]),
            ca.Function("frozen", [freezer.te, em.p, em.r, em.d], [fz_values, rate]))


def exps(f: ca.Function) -> int:
    return sum(f.instruction_id(k) == ca.OP_EXP for k in range(f.n_instructions()))


@pytest.mark.parametrize("model", sorted(EXPS))
def test_pulse_models_cost_one_exp_per_slope_and_keep_their_values(model):
    em, before, after, frozen = rewritten(model)
    assert exps(before) >= 40  # one per pulse slot as written
    assert exps(after) == EXPS[model]
    rng = np.random.default_rng(1)
    p = np.array([v.start for v in em.parameters])
    tau = ca.Function("tau", [em.p], [em.tau])(p).full().ravel()
    x0 = np.array([v.start if v.start is not None else 0.0 for v in em.states])
    u = np.array([v.start or 0.0 for v in em.inputs])
    for _ in range(20):
        t = rng.uniform(0.0, 0.4)
        r = (t >= tau).astype(float)
        te = max([0.0] + [s for s in tau if s <= t])  # the last event: where the runtime refreshes
        x = x0 * rng.uniform(0.8, 1.2, x0.size) + rng.uniform(0.0, 1.0, x0.size)
        fz, _ = frozen(te, p, r, [])
        a, b = before(t, x, u, p, r, []).full().ravel(), after(t, x, u, p, r, [], fz).full().ravel()
        np.testing.assert_allclose(b, a, rtol=1e-13, atol=1e-13 * np.max(np.abs(a)))


def test_expressions_without_exponentials_of_time_keep_their_operations():
    em, before, after, frozen = rewritten("ThreeCompartment")
    rng = np.random.default_rng(2)
    p = np.array([v.start for v in em.parameters])
    for _ in range(10):
        x, u = rng.uniform(0.0, 1.0, em.x.numel()), rng.uniform(0.0, 5.0, em.u.numel())
        fz, rate = frozen(0.0, p, [], [])
        assert float(rate) == 0.0
        # the same operations in the same order: equal to the last bit
        assert np.array_equal(after(0.0, x, u, p, [], [], fz).full(), before(0.0, x, u, p, [], []).full())


GROWING = '''  parameter Real T0(unit="s") = 80 "time at which the growing exponential is 1";
  parameter Real tau(unit="s") = 0.1 "its time constant";
  output Real x(start=0, fixed=true) "integral of exp((t - T0)/tau)";
equation
  der(x) = exp((time - T0)/tau);'''


def test_the_shared_factor_is_refreshed_before_it_leaves_the_range_of_doubles(tmp_path):
    """From te = 0 the frozen factor exp(-T0/tau) = exp(-800) is 0 in doubles: only a refresh
    before |t - te|/tau exceeds the horizon keeps x right."""
    built = build_package(package(tmp_path, GROWING), tmp_path / "out")
    path = next(b.path for b in built if b.version == 2)
    h = Harness(path, "CS")
    h.init(tolerance=1e-10, stop=81.0)
    for t in range(81):
        h.step(float(t), 1.0)
    x = float(h.get("x")[0])
    h.free()
    exact = 0.1 * (math.exp((81.0 - 80.0) / 0.1) - math.exp(-800.0))  # 2202.55 (units of x)
    assert x == pytest.approx(exact, rel=1e-7)


def generated(model: str):
    """The functions the FMU is compiled from (codegen.model_functions), with and without the pass."""
    from fatigue_opt.build.codegen import FUNCTION_NAMES, FROZEN_READERS, model_functions
    from fatigue_opt.build.layout import make_layout

    layout = make_layout(explicit_model(model), "M")
    after = dict(zip(FUNCTION_NAMES, model_functions(layout)))
    before = dict(zip([n for n in FUNCTION_NAMES if n != "frozen"], model_functions(layout, freeze=False)))
    return layout.model, before, after, FROZEN_READERS


def _trains(em, rng):
    """Parameter vectors: the defaults (slots past n and past the experiment masked), R0 following
    Km where the model has R0_coupled, and all nMax slots in use over 0.4 s."""
    names = [v.name for v in em.parameters]
    p = np.array([v.start for v in em.parameters], dtype=float)
    out = [("defaults", p)]
    if "R0_coupled" in names:
        q = p.copy()
        q[names.index("R0_coupled")] = 1.0
        out.append(("R0_coupled", q))
    slots = [i for i, name in enumerate(names) if name.startswith("t_pulse[")]
    q = p.copy()
    q[names.index("n")] = len(slots)
    q[slots] = np.sort(rng.uniform(0.0, 0.4, len(slots)))
    out.append(("all slots", q))
    return out


@pytest.mark.parametrize("model", sorted(EXPS))
def test_every_generated_function_keeps_its_values_and_stays_finite_on_masked_slots(model):
    """ode, alg, jvp, vjp and state_checks as compiled, against the same functions without the
    pass, with fz from frozen(te, p, r, d) at the last event te or up to 5 s before t (a shared
    factor up to exp(250)); no NaN or inf where the unrewritten functions have none."""
    em, before, after, readers = generated(model)
    rng = np.random.default_rng(3)
    events = ca.Function("tau", [em.p], [em.tau])
    nx, nu, nz = em.x.numel(), em.u.numel(), em.z.numel()
    x0 = np.array([v.start if v.start is not None else 0.0 for v in em.states])
    u0 = np.array([v.start or 0.0 for v in em.inputs])
    for label, p in _trains(em, rng):
        tau = events(p).full().ravel()
        for k in range(12):
            t = rng.uniform(0.0, 0.45)
            r = (t >= tau).astype(float)
            last = max([0.0] + [s for s in tau if s <= t])
            te = last if k % 3 else last + (t - last) * rng.uniform(0.0, 1.0)  # refreshed between events
            if k % 4 == 3:  # a long continuous stretch: t up to 5 s after te, relations unchanged
                t += rng.uniform(0.0, 5.0)
                r = (t >= tau).astype(float)
                te = max([last] + [s for s in tau if s <= t])
            x = x0 * rng.uniform(0.8, 1.2, nx) + rng.uniform(0.0, 1.0, nx)
            u = u0 + rng.uniform(0.0, 1.0, nu)
            fz, rate = after["frozen"](te, p, r, [])
            assert np.all(np.isfinite(rate.full()))
            extra = {"ode": [], "alg": [], "state_checks": [],
                     "jvp": [rng.normal(size=nx), rng.normal(size=nu)],
                     "vjp": [rng.normal(size=nx), rng.normal(size=nz)]}
            for name in readers:
                a = before[name].call([t, x, u, p, r, [], *extra[name]])
                b = after[name].call([t, x, u, p, r, [], *extra[name], fz])
                for ai, bi in zip(a, b):
                    ai, bi = ai.full().ravel(), bi.full().ravel()
                    assert np.all(np.isfinite(ai)), (label, name)
                    assert np.all(np.isfinite(bi)), (label, name, t, te)
                    scale = np.max(np.abs(ai)) if ai.size else 0.0
                    np.testing.assert_allclose(bi, ai, rtol=1e-12, atol=1e-13 * scale,
                                               err_msg=f"{model} {label} {name} t={t} te={te}")


def _run(h: Harness, t0: float, t1: float, step: float = 0.01) -> np.ndarray:
    rows, t = [], t0
    while t < t1 - 1e-12:
        h.step(t, step)
        t += step
        rows.append(h.get("CN", "F", "Es"))
    return np.array(rows)


def _fresh(path, names=(), values=()) -> np.ndarray:
    h = Harness(path, "CS", name="fresh")
    h.setup_and_init(tolerance=1e-10, stop=0.4)
    if names:
        h.set_values(list(names), list(values))
    h.fmu.exitInitializationMode()
    rows = _run(h, 0.0, 0.4)
    h.free()
    return rows


@pytest.mark.parametrize("version", [2, 3])
def test_the_frozen_work_follows_reset_and_parameters_set_in_initialization_and_between_steps(fmu, version):
    """The FMU's frozen values (fz) are recomputed after a reset, after a parameter set in
    Initialization Mode and after a tunable amplitude set between Co-Simulation steps: the same
    values as a fresh instance given the parameter from the start."""
    path = fmu("DingForceFatigue", version)
    default = _fresh(path)
    h = Harness(path, "CS")
    h.init(tolerance=1e-10, stop=0.4)
    assert np.array_equal(_run(h, 0.0, 0.4), default)
    h.fmu.reset()
    h.setup_and_init(tolerance=1e-10, stop=0.4)
    h.set_values(["t_pulse[3]"], [0.12])  # was 0.10
    h.fmu.exitInitializationMode()
    moved = _run(h, 0.0, 0.4)
    assert np.array_equal(moved, _fresh(path, ["t_pulse[3]"], [0.12]))
    assert np.max(np.abs(moved[:, 1] - default[:, 1])) > 1.0  # the move did act (F, N)
    h.fmu.reset()
    h.init(tolerance=1e-10, stop=0.4)
    assert np.array_equal(_run(h, 0.0, 0.4), default)  # and the reset undid it

    # a coming pulse's amplitude (pulse 5 at 0.2 s) changed between steps (the FMU refuses to
    # change a pulse that fired): it acts as if given from the start
    h.fmu.reset()
    h.init(tolerance=1e-10, stop=0.4)
    early = _run(h, 0.0, 0.17)
    h.set_values(["eta[5]"], [0.5])
    late = _run(h, 0.17, 0.4)
    h.free()
    reference = _fresh(path, ["eta[5]"], [0.5])
    np.testing.assert_allclose(np.vstack([early, late]), reference, rtol=1e-8, atol=1e-9)
    assert np.max(np.abs(late[:, 1] - default[early.shape[0]:, 1])) > 1.0


TUNABLE = '''  parameter Real k(unit="1") = 1 "gain, tunable";
  parameter Real T1(unit="s") = 0.5 "time constant";
  output Real x(start=0, fixed=true) "integral of k*exp(-t/T1)";
equation
  der(x) = k*exp(-time/T1);
  annotation(__FatigueOpt(tunable={"k"}));'''


def test_a_tunable_parameter_set_between_steps_acts_at_once(tmp_path):
    """k*exp(-t/T1) folds to (k*exp(-te/T1)) * exp(-(t - te)/T1) with the first factor frozen:
    a k set between Co-Simulation steps (no event follows) must refresh it, and a restored FMU
    state brings back the frozen values of its own k. Closed form of x."""
    built = build_package(package(tmp_path, TUNABLE), tmp_path / "out")
    for path in (b.path for b in built):
        h = Harness(path, "CS")
        h.init(tolerance=1e-10, stop=2.0)
        for t in np.arange(0.0, 1.0, 0.1):
            h.step(float(t), 0.1)
        state = (h.fmu.getFMUstate if h.version == 2 else h.fmu.getFMUState)()
        h.set_values(["k"], [3.0])
        for t in np.arange(1.0, 2.0, 0.1):
            h.step(float(t), 0.1)
        changed = float(h.get("x")[0])
        (h.fmu.setFMUstate if h.version == 2 else h.fmu.setFMUState)(state)  # k = 1 again
        assert h.get("k") == [1.0]
        for t in np.arange(1.0, 2.0, 0.1):
            h.step(float(t), 0.1)
        kept = float(h.get("x")[0])
        h.free()
        e1, e2 = math.exp(-1.0 / 0.5), math.exp(-2.0 / 0.5)
        assert changed == pytest.approx(0.5 * (1 - e1) + 3.0 * 0.5 * (e1 - e2), rel=1e-8)
        assert kept == pytest.approx(0.5 * (1 - e2), rel=1e-8)


def test_a_masked_value_that_is_nan_where_masked_keeps_its_branch():
    """if time >= T0 then sqrt(time - T0)*exp(-(time - T0))*x else 0: before T0 the masked
    sqrt is NaN. Folding the mask into the frozen coefficient (0) would make it 0*NaN = NaN."""
    t, x, t0, r = (ca.SX.sym(n) for n in ("t", "x", "T0", "r"))
    expr = ca.if_else(r, ca.sqrt(t - t0) * ca.exp(-(t - t0)) * x, 0)
    freezer = Freezer(t, ca.vertcat(t0, r))
    fz, (new,), fz_values, _ = freezer.finish([freezer.rewrite(x, expr)])
    after = ca.Function("after", [t, x, t0, r, fz], [new])
    frozen = ca.Function("frozen", [freezer.te, t0, r], [fz_values])
    assert float(after(0.2, 2.0, 0.5, 0.0, frozen(0.0, 0.5, 0.0))) == 0.0
    exact = math.sqrt(0.2) * math.exp(-0.2) * 2.0
    assert float(after(0.7, 2.0, 0.5, 1.0, frozen(0.5, 0.5, 1.0))) == pytest.approx(exact, rel=1e-15)
