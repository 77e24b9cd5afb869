"""Work that changes only at events, done once per event instead of at every evaluation.

Between events the parameters p, the relation values r and the discrete variables d are
constant, so every subexpression of the right-hand side built from them alone is too. This
pass moves those subexpressions into one function, frozen(te, p, r, d) -> fz, that the
runtime calls after an event (fmu_core.c, ensure_frozen); the per-evaluation functions (ode,
alg, jvp, vjp, state_checks) read them from fz.

It also folds exponentials of time. A Ding pulse contributes gain_i*R_i*exp(-(t - t_i)/tau_c):
one exp per pulse slot and evaluation. An exponent affine in time with frozen slope alpha,
a(t) = alpha*t + b, gives exp(a(t)) = exp(alpha*(t - te)) * exp(a(te)): the second factor is
frozen (te, the time of the last refresh, is fz[0]), and the first is shared by every
exponential of the same slope. Sums and frozen multiples of such products are kept as
polynomials in the shared factors and the other varying terms (states, ...), with frozen
coefficients, so that sum_i eta_i*R_i(Km)*exp(-(t - t_i)/tau_c) becomes
E*S + E*Km*SR, S and SR frozen: one exp per evaluation whatever the number of pulse slots.
Expressions without such exponentials keep their structure (the same operations in the same
order; only the frozen parts are computed elsewhere).

Numerics: the runtime refreshes fz (te = t) when |alpha*(t - te)| > FOLD_HORIZON for some
slope, so the shared factor stays within exp(+-FOLD_HORIZON); exp(a(te)) overflows only where
the expression as written overflows at te (masked terms, such as a pulse slot not in use, are
masked in the coefficients as they were). A mask folds into the coefficients only where the
masked monomials are products of inputs and shared exponentials, finite everywhere; a masked
value such as sqrt(t - t_i) or log(t - t_i), inf or NaN where masked, keeps its branch (0*NaN is
NaN). Where the factor exp(a(te)) leaves the range of doubles and the expression does not, the
result differs only below exp(-FOLD_HORIZON) of the largest double in magnitude (underflow).
"""
from __future__ import annotations

import casadi as ca

FOLD_HORIZON = 300.0  # bound of |alpha*(t - te)|: the runtime refreshes fz beyond it (fmu_core.c)
_MAX_TERMS = 32  # a polynomial with more monomials is computed as it is written
_MAX_DEGREE = 4
_POLY_OPS = {ca.OP_ADD, ca.OP_SUB, ca.OP_MUL, ca.OP_DIV, ca.OP_NEG, ca.OP_IF_ELSE_ZERO}


def _op(op, args):
    return ca.SX.unary(op, args[0]) if len(args) == 1 else ca.SX.binary(op, args[0], args[1])


class _Node:
    """One value of the expression graph: frozen (fexpr, over p, r, d and te) or varying."""

    __slots__ = ("frozen", "fexpr", "op", "args", "poly", "at_te", "alpha", "atom", "_value", "_hoisted")

    def __init__(self, frozen, fexpr=None, op=None, args=(), poly=None, alpha=None, at_te=None, value=None):
        self.frozen, self.fexpr, self.op, self.args = frozen, fexpr, op, args
        self.poly = poly  # {monomial (sorted atom ids): frozen coefficient}, or None
        self.alpha, self.at_te = alpha, at_te  # affine in time: slope and value at te (frozen)
        self.atom = None
        self._value, self._hoisted = value, None


class Freezer:
    """Rewrites expressions of (t, varying symbols, frozen symbols); see the module docstring."""

    def __init__(self, t: ca.SX, frozen_syms: ca.SX):
        self.t, self.frozen_syms = t, frozen_syms
        self.te = ca.SX.sym("te")
        self.hoisted: list[ca.SX] = []  # frozen expressions, fz[1:]
        self.hoisted_syms: list[ca.SX] = []
        self.exps: dict[str, tuple[ca.SX, _Node]] = {}  # slope -> (frozen slope, exp(alpha*(t - te)))
        self.atoms: list[_Node] = []  # varying values the polynomials are built on

    # -- values in the rewritten graph
    def _hoist(self, expr: ca.SX) -> ca.SX:
        if expr.is_constant() or expr.is_symbolic():
            return expr
        sym = ca.SX.sym(f"fz{len(self.hoisted) + 1}")
        self.hoisted.append(expr)
        self.hoisted_syms.append(sym)
        return sym

    def value(self, node: _Node) -> ca.SX:
        """The node's value (computed on first use, without recursion: chains can be long)."""
        stack = [node]
        while stack:
            n = stack[-1]
            if n.frozen:
                if n._hoisted is None:
                    n._hoisted = self._hoist(n.fexpr)
                stack.pop()
                continue
            if n._value is not None:
                stack.pop()
                continue
            folded = n.poly is not None and any(self.atoms[a].op == "exp" for m in n.poly for a in m)
            deps = [self.atoms[a] for m in n.poly for a in m] if folded else list(n.args)
            pending = [d for d in deps if (d._hoisted if d.frozen else d._value) is None]
            if pending:
                stack.extend(pending)
                continue
            n._value = self._materialize(n.poly) if folded else _op(n.op, [self.value(a) for a in n.args])
            stack.pop()
        return node._hoisted if node.frozen else node._value

    def _materialize(self, poly) -> ca.SX:
        total = None
        for monomial, coef in poly.items():
            term = None
            for a in monomial:
                v = self.value(self.atoms[a])
                term = v if term is None else term * v
            c = self._hoist(coef)
            if term is None:
                term = c
            elif not (c.is_constant() and float(ca.evalf(c)) == 1.0):
                term = c * term
            total = term if total is None else total + term
        return total if total is not None else ca.SX(0)

    # -- building nodes
    def _atom_of(self, node: _Node) -> int:
        if node.atom is None:
            node.atom = len(self.atoms)
            self.atoms.append(node)
        return node.atom

    def _poly_of(self, node: _Node):
        if node.frozen:
            return {(): node.fexpr}
        if node.poly is not None:
            return node.poly
        return {(self._atom_of(node),): ca.SX(1)}

    @staticmethod
    def _finite(atom: _Node) -> bool:
        """Finite wherever the expression is evaluated: an input (state, input, seed, time) or a
        shared exp(alpha*(t - te)) (within exp(+-FOLD_HORIZON)). A mask folded into the
        coefficients multiplies the atoms by a coefficient 0; other atoms (sqrt(t - t_i), ...) may
        be inf or NaN where masked, and 0*inf is NaN: their mask stays a branch."""
        return atom.op is None or atom.op == "exp"

    def _shared_exp(self, alpha: ca.SX) -> _Node:
        """exp(alpha*(t - te)), one per slope."""
        key = str(alpha)
        if key not in self.exps:
            self.exps[key] = (alpha, _Node(False, op="exp", value=ca.exp(self._hoist(alpha) * (self.t - self.te))))
        return self.exps[key][1]

    def apply(self, op, args: list[_Node]) -> _Node:
        if all(a.frozen for a in args):
            return _Node(True, fexpr=_op(op, [a.fexpr for a in args]))
        node = _Node(False, op=op, args=tuple(args))
        self._affine(node)
        if op == ca.OP_EXP and node.args[0].alpha is not None:
            shared = self._shared_exp(node.args[0].alpha)
            node.poly = {(self._atom_of(shared),): ca.exp(node.args[0].at_te)}
        elif op in _POLY_OPS:
            node.poly = self._combine(op, args)
        if node.poly is None:
            self.value(node)  # a plain operation: computed as written
        return node

    def _affine(self, node: _Node):
        op, args = node.op, node.args
        aff = [(ca.SX(0), a.fexpr) if a.frozen else (a.alpha, a.at_te) for a in args]
        if any(al is None for al, _ in aff):
            return
        if op in (ca.OP_ADD, ca.OP_SUB):
            node.alpha = _op(op, [aff[0][0], aff[1][0]])
        elif op == ca.OP_NEG:
            node.alpha = -aff[0][0]
        elif op == ca.OP_MUL and (args[0].frozen or args[1].frozen):
            node.alpha = aff[1][0] * args[0].fexpr if args[0].frozen else aff[0][0] * args[1].fexpr
        elif op == ca.OP_DIV and args[1].frozen:
            node.alpha = aff[0][0] / args[1].fexpr
        else:
            return
        node.at_te = _op(op, [at for _, at in aff])

    def _combine(self, op, args: list[_Node]):
        """The polynomial of op(args), or None beyond the caps or outside the ring."""
        if op == ca.OP_NEG:
            p = self._poly_of(args[0])
            return {m: -c for m, c in p.items()}
        if op == ca.OP_IF_ELSE_ZERO:
            if not args[0].frozen:
                return None
            p = self._poly_of(args[1])
            if not all(self._finite(self.atoms[a]) for m in p for a in m):
                return None  # a masked value may be inf or NaN where masked: it stays behind the branch
            return {m: ca.SX.binary(ca.OP_IF_ELSE_ZERO, args[0].fexpr, c) for m, c in p.items()}
        if op == ca.OP_DIV:
            if not args[1].frozen:
                return None
            return {m: c / args[1].fexpr for m, c in self._poly_of(args[0]).items()}
        a, b = self._poly_of(args[0]), self._poly_of(args[1])
        if op in (ca.OP_ADD, ca.OP_SUB):
            out = dict(a)
            for m, c in b.items():
                out[m] = (out[m] + c if op == ca.OP_ADD else out[m] - c) if m in out else (c if op == ca.OP_ADD else -c)
        else:
            if len(a) * len(b) > _MAX_TERMS:
                return None
            out = {}
            for ma, ca_ in a.items():
                for mb, cb in b.items():
                    m = tuple(sorted(ma + mb))
                    if len(m) > _MAX_DEGREE:
                        return None
                    c = ca_ * cb
                    out[m] = out[m] + c if m in out else c
        return out if len(out) <= _MAX_TERMS else None

    # -- the pass
    def rewrite(self, varying: ca.SX, exprs: ca.SX) -> ca.SX:
        """exprs in (t, varying, frozen symbols, fz): the frozen parts read from fz."""
        t, frozen = self.t, self.frozen_syms
        f = ca.Function("freeze", [t, varying, frozen], [exprs])
        inputs = [t, varying, frozen]
        work: dict[int, _Node] = {}
        out = [None] * exprs.numel()
        for k in range(f.n_instructions()):
            op = f.instruction_id(k)
            i_arg, o_arg = f.instruction_input(k), f.instruction_output(k)
            if op == ca.OP_CONST:
                work[o_arg[0]] = _Node(True, fexpr=ca.SX(f.instruction_constant(k)))
            elif op == ca.OP_INPUT:
                sym = inputs[i_arg[0]][i_arg[1]]
                if i_arg[0] == 2:
                    work[o_arg[0]] = _Node(True, fexpr=sym)
                else:
                    node = _Node(False, op=None, value=sym)
                    if i_arg[0] == 0:
                        node.alpha, node.at_te = ca.SX(1), self.te
                    work[o_arg[0]] = node
            elif op == ca.OP_OUTPUT:
                out[o_arg[1]] = self.value(work[i_arg[0]])
            else:
                work[o_arg[0]] = self.apply(op, [work[i] for i in i_arg])
        return ca.vertcat(*[o if o is not None else ca.SX(0) for o in out]) if out else ca.SX(0, 1)

    def finish(self, rewritten: list[ca.SX]) -> tuple[ca.SX, list[ca.SX], ca.SX, ca.SX]:
        """(the fz symbol, the rewritten expressions in it, fz from (te, p, r, d), the rate:
        max |alpha| / FOLD_HORIZON, so the runtime refreshes fz where |t - te| * rate > 1)."""
        fz = ca.SX.sym("fz", 1 + len(self.hoisted))
        pieces = ca.vertcat(self.te, *self.hoisted_syms)
        rate = ca.SX(0)
        for alpha, _ in self.exps.values():
            rate = ca.fmax(rate, ca.fabs(alpha) / FOLD_HORIZON)
        return fz, [ca.substitute(e, pieces, fz) for e in rewritten], ca.vertcat(self.te, *self.hoisted), rate
