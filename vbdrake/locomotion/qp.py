"""A QP with pluggable objective terms and constraint sets, built once as a MathematicalProgram.

Each term owns one ``QuadraticCost`` binding and each constraint set one ``LinearConstraint``
binding over the whole decision vector. Every tick the terms compute their matrices and the
bindings are updated in place (``UpdateCoefficients``), never rebuilt (REFERENCE.md §1: the
symbolic rebuild costs ~45 ms, the update tens of microseconds).

The program is the formulation; it is solved either by Drake's ``Solve`` with a named solver
(Clarabel, OSQP), or, by default, by the dense dual active-set solver DAQP on the matrices read
back from the same bindings (``binding.evaluator().Q()``, ``GetDenseA()``...), 10x faster at
this size and exact to the active set.
"""

from __future__ import annotations

import dataclasses as dc
import time
from typing import Protocol

import numpy as np
from pydrake.solvers import (
    ClarabelSolver,
    MathematicalProgram,
    OsqpSolver,
    SolverOptions,
)

import daqp

INF = 1e20  # daqp treats |bounds| >= 1e20 as absent
DAQP_STATUS = {1: "optimal", 2: "soft-optimal", -1: "infeasible", -2: "cycling",
               -3: "unbounded", -4: "iteration-limit", -5: "nonconvex",
               -6: "initial-infeasible"}


class QuadraticTerm(Protocol):
    """An objective term: 0.5 x' Q x + b' x + c over the whole decision vector."""

    name: str

    def matrices(self, problem) -> tuple[np.ndarray, np.ndarray, float]: ...


class LinearConstraintSet(Protocol):
    """A constraint set: lb <= A x <= ub (any number of rows, changing tick to tick)."""

    name: str

    def matrices(self, problem) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


@dc.dataclass
class QpResult:
    x: np.ndarray
    success: bool
    status: str
    solve_ms: float
    cost: float


class PluggableQp:
    """A MathematicalProgram of n variables with named quadratic terms and constraint sets."""

    def __init__(self, n: int, terms, constraint_sets, solver: str = "daqp", name: str = "x"):
        self.n = n
        self.prog = MathematicalProgram()
        self.x = self.prog.NewContinuousVariables(n, name)
        self.terms = list(terms)
        self.constraint_sets = list(constraint_sets)
        self.solver = solver
        for kind, items in (("term", self.terms), ("constraint set", self.constraint_sets)):
            names = [i.name for i in items]
            dup = sorted({x for x in names if names.count(x) > 1})
            if dup:
                raise ValueError(f"PluggableQp {name!r}: two bindings named {dup[0]!r} "
                                 f"({kind}s: {', '.join(names)}); each {kind} needs its own name")
        zeros_q, zeros_b = np.zeros((n, n)), np.zeros(n)
        self._zero_term = (zeros_q, zeros_b, 0.0)
        self._costs = {}
        for term in self.terms:
            binding = self.prog.AddQuadraticCost(zeros_q, zeros_b, 0.0, self.x, is_convex=True)
            binding.evaluator().set_description(term.name)
            self._costs[term.name] = binding
        self._constraints = {}
        for cset in self.constraint_sets:
            binding = self.prog.AddLinearConstraint(
                np.zeros((1, n)), np.array([-np.inf]), np.array([np.inf]), self.x
            )
            binding.evaluator().set_description(cset.name)
            self._constraints[cset.name] = binding
        self._drake_solver = None
        self._options = SolverOptions()
        if solver == "clarabel":
            self._drake_solver = ClarabelSolver()
        elif solver == "osqp":
            self._drake_solver = OsqpSolver()
            self._options.SetOption(OsqpSolver().solver_id(), "polishing", 0)
            self._options.SetOption(OsqpSolver().solver_id(), "verbose", 0)
        elif solver != "daqp":
            raise ValueError(f"unknown QP solver {solver!r} (daqp, clarabel or osqp)")
        self._uploaded: set[str] = set()
        self._term_values: dict = {}
        self._dense = None

    def term(self, name: str):
        return next(t for t in self.terms if t.name == name)

    def update(self, problem, inactive=frozenset()) -> None:
        """Recompute every term and constraint set for this tick and update the bindings.

        ``inactive``: names of terms and constraint sets switched off this tick (a piece of
        the generator that is not active): zero cost, one vacuous row. The matrices uploaded are also summed here into the dense (H, f, A, lb, ub) that the
        DAQP path solves, so they are not read back from the bindings on the hot path;
        :meth:`dense_from_program` reads them back and the tests check that both agree.
        """
        for term in self.terms:
            if term.name in inactive:
                if self._term_values.get(term.name) is not self._zero_term:
                    Q, b, c = self._zero_term
                    self._costs[term.name].evaluator().UpdateCoefficients(Q, b, c, True)
                    self._term_values[term.name] = self._zero_term
                    self._uploaded.discard(term.name)
                continue
            if getattr(term, "constant", False) and term.name in self._uploaded:
                continue
            Q, b, c = term.matrices(problem)
            self._costs[term.name].evaluator().UpdateCoefficients(Q, b, c, True)
            self._term_values[term.name] = (Q, b, c)
            self._uploaded.add(term.name)
        As, lbs, ubs = [], [], []
        for cset in self.constraint_sets:
            if cset.name in inactive:
                A = np.zeros((0, self.n))
            else:
                A, lb, ub = cset.matrices(problem)
            if A.shape[0] == 0:  # keep one vacuous row: a binding cannot have none
                A, lb, ub = np.zeros((1, self.n)), np.array([-np.inf]), np.array([np.inf])
            self._constraints[cset.name].evaluator().UpdateCoefficients(A, lb, ub)
            As.append(A); lbs.append(lb); ubs.append(ub)
        if not As:  # no constraint set: one vacuous row keeps the dense form uniform
            As, lbs, ubs = [np.zeros((1, self.n))], [np.array([-np.inf])], [np.array([np.inf])]
        H = np.zeros((self.n, self.n)); f = np.zeros(self.n); c = 0.0
        for Q, b, ci in self._term_values.values():
            H += Q; f += b; c += ci
        self._dense = (H, f, c, np.vstack(As), np.concatenate(lbs), np.concatenate(ubs))

    def dense(self):
        """(H, f, c, A, lb, ub) of the program as last updated."""
        return self._dense

    def dense_from_program(self):
        """(H, f, c, A, lb, ub) read back from the program's bindings."""
        H = np.zeros((self.n, self.n))
        f = np.zeros(self.n)
        c = 0.0
        for binding in self._costs.values():
            ev = binding.evaluator()
            H += ev.Q()
            f += ev.b()
            c += ev.c()
        As, lbs, ubs = [], [], []
        for binding in self._constraints.values():
            ev = binding.evaluator()
            As.append(ev.GetDenseA())
            lbs.append(ev.lower_bound())
            ubs.append(ev.upper_bound())
        if not As:
            As, lbs, ubs = [np.zeros((1, self.n))], [np.array([-np.inf])], [np.array([np.inf])]
        return H, f, c, np.vstack(As), np.concatenate(lbs), np.concatenate(ubs)

    def cost_of(self, x: np.ndarray) -> dict[str, float]:
        """Each term's value at x (for diagnostics and tests)."""
        out = {}
        for name, binding in self._costs.items():
            ev = binding.evaluator()
            out[name] = float(0.5 * x @ ev.Q() @ x + ev.b() @ x + ev.c())
        return out

    def solve(self) -> QpResult:
        t0 = time.perf_counter()
        if self._drake_solver is None:
            H, f, c, A, lb, ub = self.dense()
            x, fval, exitflag, _ = daqp.solve(H, f, A, np.minimum(ub, INF), np.maximum(lb, -INF))
            ms = (time.perf_counter() - t0) * 1e3
            ok = exitflag >= 1
            status = DAQP_STATUS.get(int(exitflag), f"exitflag {exitflag}")
            x = np.asarray(x, float)
            ok = ok and bool(np.all(np.isfinite(x)))
            return QpResult(x, ok, status, ms, float(fval) + c if ok else float("nan"))
        result = self._drake_solver.Solve(self.prog, None, self._options)
        ms = (time.perf_counter() - t0) * 1e3
        x = result.GetSolution(self.x)
        ok = result.is_success() and bool(np.all(np.isfinite(x)))
        return QpResult(x, ok, str(result.get_solution_result()), ms,
                        float(result.get_optimal_cost()) if ok else float("nan"))
