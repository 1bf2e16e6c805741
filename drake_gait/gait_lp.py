"""The velocity-level finger-gait LP (8) of Fan et al. §4.2, on Drake's MathematicalProgram.

    max_qdot  g . qdot                                   (8a), g from eq. (7)
    s.t.      qdot_min <= qdot <= qdot_max               (8b)
              a . qdot = 0,  a = J(q_Ib)^T n_Ib          (8c)
              |qdot - qdot_des,prev|_inf <= sigma        (8d)
              C qdot + xi >= c,  xi >= 0,  cost + M xi   (extension: fingertip clearance)

With sigma_brake > 0 (an extension of (8d)) a joint may slow down towards rest by up to
sigma_brake per tick, while it still speeds up (and reverses) by sigma: the greedy LP only
learns that it has passed the best contact when Q̇ turns negative, and every tick it then
needs to stop is a tick of Q̇ < 0 (the paper's Fig. 8 has Q̇ > 0 through a relocation).

(8b) and (8d) are both per-joint bounds, so they are one bounding box, their intersection.
The clearance rows (at most three, none by default) are the planner's: they keep the gaiting
fingertip from running into the other fingertips (FingerGaitPlanner explains them). They are
soft, through one slack xi at a price M far above any gain in Q̇: (8d) may not allow the
fingertip to brake as fast as they ask, and the LP then brakes as hard as (8d) allows instead
of turning infeasible.
The program is built once; a tick only rewrites coefficients and bounds. With two independent
equality rows ((8c) and the planner's grasp-plane row, the planner's every gaiting tick) the
feasible set is a segment of a line, on which the LP is one-dimensional: its optimum, an end of
the segment or a kink of the clearance slack, is then computed exactly in a few float
operations (``_best_on_line``) and the program is not handed to CLP. In the closed loop a CLP
solve through the program cost 0.3–0.5 ms (its code cold from the plant's step between ticks),
against ~0.07 ms in a warm micro-benchmark.
"""

import math
from dataclasses import dataclass

import numpy as np
from pydrake.solvers import ClpSolver, MathematicalProgram, MathematicalProgramResult

# |a| (metres per radian for a = J^T n) below which (8c) is vacuous. Any real finger's lever
# arm is many orders above this; normalising a smaller vector would turn rounding noise into
# a random hyperplane that can miss the box.
_A_NEGLIGIBLE = 1e-12

# Largest residual of (8c), with a normalised, in a returned solution. CLP's own primal
# tolerance is 1e-7 absolute, coarse against a box 2 sigma = 4e-3 wide, so its answer is
# accepted up to _SOLVER_SLACK outside the box and then made exact (see _restore_equality).
# (With two equality rows and the clearance rows CLP was measured 2.3e-6 outside the box.)
_CONSTRAINT_TOL = 1e-9
_SOLVER_SLACK = 1e-5
# CLP's vertices are normally on the hyperplane to rounding (~1e-16); above this residual the
# answer came from a tolerance-blurred vertex and is cleaned up.
_RESIDUAL_TO_RESTORE = 1e-12
# M, the price of the clearance slack xi (m/s) against the normalised objective (a unit cost per
# rad/s): a 1 mm/s breach costs 10, more than any joint velocity of the box can gain.
_CLEARANCE_PRICE = 1e4


@dataclass(frozen=True)
class GaitLpSolution:
    """One tick's outcome of LP (8).

    Attributes:
        success: False when the LP was infeasible, the solver failed, or an input was not
            finite; qdot_des then repeats the previous command.
        qdot_des: (3,) desired joint velocities of the gaiting finger, rad/s.
        quality_rate: g . qdot_des, the predicted Qdot of eq. (7).
    """

    success: bool
    qdot_des: np.ndarray
    quality_rate: float


class GaitLp:
    """LP (8) for the three joint velocities of the gaiting finger I_b.

    The MathematicalProgram (three continuous variables and the clearance slack, two linear
    costs, one linear equality, the clearance rows, two bounding boxes) is built once here;
    :meth:`solve` only updates their coefficients and bounds through the kept Binding handles
    and calls CLP directly. Failures never raise:
    they return the previous command and are counted in :attr:`failures`.
    """

    def __init__(self):
        self._prog = MathematicalProgram()
        self._qdot = self._prog.NewContinuousVariables(3, "qdot")
        self._cost = self._prog.AddLinearCost(np.zeros(3), 0.0, self._qdot)
        # Two rows: (8c), and optionally a second tangency (the grasp plane, see solve()); an
        # unused row is all zeros.
        self._equality = self._prog.AddLinearEqualityConstraint(
            np.zeros((2, 3)), np.zeros(2), self._qdot
        )
        self._box = self._prog.AddBoundingBoxConstraint(-np.ones(3), np.ones(3), self._qdot)
        # Up to three clearance rows C qdot + xi >= c; an unused row is all zeros with c = -inf.
        xi = self._prog.NewContinuousVariables(1, "xi")
        self._prog.AddLinearCost([_CLEARANCE_PRICE], 0.0, xi)
        self._prog.AddBoundingBoxConstraint(0.0, np.inf, xi)
        self._clearance_A = np.hstack([np.zeros((3, 3)), np.ones((3, 1))])
        self._clearance = self._prog.AddLinearConstraint(
            self._clearance_A, np.full(3, -np.inf), np.full(3, np.inf),
            np.concatenate([self._qdot, xi]))
        self._clearance_set = False
        # CLP (simplex) returns exact vertices and certifies infeasibility. Of the wheel's other
        # LP-capable solvers, Clarabel and SCS (interior point) meet constraints only to ~1e-9
        # and ~1e-5, and NLopt's SLSQP, though ~30 us faster, is an iterative NLP method whose
        # accuracy rests on stopping tolerances (unscaled, it lost 2e-4 of the optimum).
        self._solver = ClpSolver()
        self._result = MathematicalProgramResult()
        self._zero_rhs = np.zeros(2)
        self.failures = 0

    @property
    def prog(self) -> MathematicalProgram:
        """The program, for inspection; its structure never changes after construction."""
        return self._prog

    def solve(self, g, a, qdot_prev, qdot_min, qdot_max, sigma, sigma_brake,
              clearance=None) -> GaitLpSolution:
        """Solves LP (8) for this tick, with the bounds the planner passes (the scenario's
        ``controller.gait_lp``).

        Args:
            g: (3,) Qdot = g . qdot, from quality.quality_rate_gradient (eq. (7)).
            a: (3,) J(q_Ib)^T n_Ib of (8c); any scale (it is normalised), ~0 means no (8c).
                Or (2, 3): (8c) and a second row that the fingertip velocity must also be
                orthogonal to (the planner's grasp-plane extension); rows that are ~0 or
                parallel to an earlier one add nothing.
            qdot_prev: (3,) qdot_des,prev of (8d), the previous tick's command.
            qdot_min, qdot_max: (8b) bounds, scalars or (3,).
            sigma: (8d) bound, scalar or (3,); sigma / T_s bounds the joint acceleration.
            sigma_brake: 0 for (8d) as the paper has it; else the larger bound on a step of
                each joint's velocity towards zero (never past it: on past zero sigma holds).
            clearance: None, or (C, c) with C (m, 3), c (m,), m <= 3: also C qdot >= c, soft:
                where it cannot hold, the largest breach max(c - C qdot) is made least.

        Returns:
            The optimum, or on failure success=False with qdot_des = qdot_prev and
            quality_rate = g . qdot_prev (a non-finite qdot_prev falls back to zero, the
            command that stops the finger).
        """
        g = np.asarray(g, dtype=float).reshape(3)
        rows = np.asarray(a, dtype=float).reshape(-1, 3)
        qdot_prev = np.asarray(qdot_prev, dtype=float).reshape(3)
        box = _box(qdot_prev.tolist(), qdot_min, qdot_max, sigma, sigma_brake)
        # NaN anywhere reaches the box or g; infinite (8b) limits are fine as long as (8d)
        # makes the box finite, which also keeps the LP bounded.
        if len(rows) > 2 or box is None or not np.isfinite(np.concatenate((g, rows.ravel()))).all():
            return self._fail(g, qdot_prev)
        lb, ub = box

        basis = orthonormal_rows(rows)
        # Decide exactly, before the solver's tolerances can blur it, whether the constraint
        # set meets the box: a plane (one row) by the span of a_hat . qdot over the box, a line
        # (two rows) by the interval of its parameter inside the box.
        if len(basis) == 1:
            a_hat = basis[0].tolist()
            if sum(min(a * lo, a * hi) for a, lo, hi in zip(a_hat, lb, ub)) > 0.0 or \
                    sum(max(a * lo, a * hi) for a, lo, hi in zip(a_hat, lb, ub)) < 0.0:
                return self._fail(g, qdot_prev)
        elif len(basis) == 2:
            (ax, ay, az), (bx, by, bz) = basis.tolist()
            dx, dy, dz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
            norm = math.sqrt(dx * dx + dy * dy + dz * dz)
            d_hat = (dx / norm, dy / norm, dz / norm)
            interval = _line_interval(d_hat, lb, ub)
            if interval is None:
                return self._fail(g, qdot_prev)
            gx, gy, gz = g.tolist()
            slope = gx * d_hat[0] + gy * d_hat[1] + gz * d_hat[2]
            if slope != 0.0:
                # Two rows leave a line through the box, s d_hat for s in the interval: LP (8)
                # is one-dimensional there and its optimum is found exactly without a solver
                # (in floats: inside the control loop each numpy call costs several µs).
                rows = _checked_clearance(clearance)
                if rows is None:
                    return self._fail(g, qdot_prev)
                s = _best_on_line(math.copysign(1.0, slope), *interval, d_hat, *rows)
                qdot = [min(max(s * d, lo), hi) for d, lo, hi in zip(d_hat, lb, ub)]
                return GaitLpSolution(success=True, qdot_des=np.array(qdot),
                                      quality_rate=gx * qdot[0] + gy * qdot[1] + gz * qdot[2])
        lb, ub = np.array(lb), np.array(ub)

        # On the constraint set g . qdot equals g_t . qdot, g_t the part of g tangent to it.
        # The argmax ignores |g_t|, the solver's absolute optimality tolerances do not: eq.
        # (7)'s |g| shrinks towards 0 as the finger nears its best contact, and a g nearly
        # normal to the set leaves a tiny g_t: unscaled, both stopped at suboptimal vertices.
        g_t = g - basis.T @ (basis @ g)
        g_t_norm = math.sqrt(g_t @ g_t)
        cost = -g_t / g_t_norm if g_t_norm > 0.0 else np.zeros(3)
        A = np.zeros((2, 3))
        A[: len(basis)] = basis
        self._cost.evaluator().UpdateCoefficients(cost, 0.0)
        self._equality.evaluator().UpdateCoefficients(A, self._zero_rhs)
        self._box.evaluator().set_bounds(lb, ub)
        rows = _checked_clearance(clearance)
        if rows is None:
            return self._fail(g, qdot_prev)
        if len(rows[1]) or self._clearance_set:
            self._set_clearance(*rows)
        try:
            self._solver.Solve(self._prog, None, None, self._result)
        except RuntimeError:  # a solver fault is a failed tick, never a crashed run
            return self._fail(g, qdot_prev)
        if not self._result.is_success():
            return self._fail(g, qdot_prev)

        qdot = self._result.get_x_val()[:3]
        slack = _SOLVER_SLACK
        if not ((qdot >= lb - slack) & (qdot <= ub + slack)).all():  # Also false for NaN.
            return self._fail(g, qdot_prev)
        # Within CLP's tolerance a vertex can sit just outside the box or just off the
        # constraint set (a box corner within 1e-7 of it); make (8b) and (8d) exact, then (8c).
        qdot = np.minimum(np.maximum(qdot, lb), ub)
        if len(basis) and np.abs(basis @ qdot).max() > _RESIDUAL_TO_RESTORE:
            if len(basis) == 1:
                qdot = _restore_equality(qdot, basis[0], lb, ub)
            else:
                d_hat = np.array(d_hat)
                qdot = np.clip(d_hat @ qdot, *interval) * d_hat
            if np.abs(basis @ qdot).max() > _CONSTRAINT_TOL:
                return self._fail(g, qdot_prev)
        return GaitLpSolution(success=True, qdot_des=qdot, quality_rate=float(g @ qdot))

    def _set_clearance(self, C, c) -> None:
        self._clearance_A[:, :3] = 0.0
        self._clearance_A[: len(c), :3] = C
        lb = np.full(3, -np.inf)
        lb[: len(c)] = c
        self._clearance.evaluator().UpdateCoefficients(self._clearance_A, lb, np.full(3, np.inf))
        self._clearance_set = len(c) > 0

    def _fail(self, g, qdot_prev) -> GaitLpSolution:
        self.failures += 1
        qdot = qdot_prev.copy() if np.isfinite(qdot_prev).all() else np.zeros(3)
        return GaitLpSolution(success=False, qdot_des=qdot, quality_rate=float(g @ qdot))


def orthonormal_rows(rows: np.ndarray) -> np.ndarray:
    """An orthonormal basis (k, 3), k <= 2, of the span of the given constraint rows; rows that
    are negligible, or (nearly) parallel to an earlier one, add nothing."""
    rows = np.asarray(rows, dtype=float).reshape(-1, 3)
    global _last_basis
    key = rows.tobytes()
    if _last_basis[0] == key:
        return _last_basis[1]
    basis = []
    scale = math.sqrt(sum(r @ r for r in rows))
    for row in rows:
        for b in basis:
            row = row - (b @ row) * b
        norm = math.sqrt(row @ row)
        if norm > _A_NEGLIGIBLE and norm > 1e-6 * scale:
            basis.append(row / norm)
    basis = np.array(basis).reshape(-1, 3)
    basis.flags.writeable = False
    _last_basis = (key, basis)
    return basis


# The planner projects q̇_prev with the basis of its rows and then hands the same rows to
# GaitLp.solve, every gaiting tick: the last basis is kept (read-only) rather than recomputed.
_last_basis = (None, None)


def _per_joint(x) -> list:
    """A scalar or (3,) bound as three floats."""
    return [float(x)] * 3 if isinstance(x, int | float) else np.broadcast_to(
        np.asarray(x, dtype=float), (3,)).tolist()


def _box(qdot_prev: list, qdot_min, qdot_max, sigma, sigma_brake: float):
    """(lb, ub), three floats each: the box of (8b) and (8d) (with sigma_brake's slower
    braking), or None when it is empty or not finite."""
    lb, ub = [], []
    for prev, low, high, step in zip(qdot_prev, _per_joint(qdot_min), _per_joint(qdot_max),
                                     _per_joint(sigma)):
        if not (math.isfinite(prev) and math.isfinite(step)):
            return None
        lo, hi = prev - step, prev + step
        if sigma_brake > 0.0:
            if prev > 0.0:
                lo = max(prev - sigma_brake, min(lo, 0.0))
            elif prev < 0.0:
                hi = min(prev + sigma_brake, max(hi, 0.0))
        if low != low or high != high:  # NaN limits: max and min would drop them
            return None
        lo, hi = max(low, lo), min(high, hi)
        if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
            return None
        lb.append(lo)
        ub.append(hi)
    return lb, ub


def _checked_clearance(clearance):
    """(C (m, 3), c (m,)) of the clearance rows (m = 0 for None), or None when they are not
    finite or more than the program has."""
    if clearance is None:
        return _NO_CLEARANCE
    C, c = (np.asarray(x, dtype=float) for x in clearance)
    if len(c) > 3 or not np.isfinite(np.concatenate((C.ravel(), c))).all():
        return None
    return C.reshape(-1, 3), c


_NO_CLEARANCE = (np.zeros((0, 3)), np.zeros(0))


def _best_on_line(sign: float, s_lo: float, s_hi: float, d_hat, C, c) -> float:
    """The s in [s_lo, s_hi] that maximises LP (8)'s normalised objective on the line s d_hat:
    ``sign s - M xi`` with the clearance slack ``xi = max(0, max_j (c_j - C_j d_hat s))``.

    The objective is concave and piecewise linear in s, so its maximum is at an end of the
    interval or at a kink: where a row's breach reaches zero, or where two rows' breaches
    cross. Each candidate is evaluated; the first of the best wins."""
    e = [cx * d_hat[0] + cy * d_hat[1] + cz * d_hat[2] for cx, cy, cz in C.tolist()]
    c = c.tolist()
    candidates = [s_hi, s_lo] if sign > 0.0 else [s_lo, s_hi]
    for j, (e_j, c_j) in enumerate(zip(e, c)):
        if e_j != 0.0:
            candidates.append(c_j / e_j)
        for e_k, c_k in zip(e[j + 1 :], c[j + 1 :]):
            if e_j != e_k:
                candidates.append((c_j - c_k) / (e_j - e_k))
    best, best_value = s_lo, -math.inf
    for s in candidates:
        s = min(max(s, s_lo), s_hi)
        breach = max([0.0, *(c_j - e_j * s for e_j, c_j in zip(e, c))])
        value = sign * s - _CLEARANCE_PRICE * breach
        if value > best_value:
            best, best_value = s, value
    return best


def _line_interval(d, lb, ub):
    """The interval [s_lo, s_hi] of s with lb <= s d <= ub, or None if it is empty."""
    s_lo, s_hi = -np.inf, np.inf
    for di, lo, hi in zip(d, lb, ub):
        if abs(di) > 0.0:
            a, b = sorted((lo / di, hi / di))
            s_lo, s_hi = max(s_lo, a), min(s_hi, b)
        elif lo > 0.0 or hi < 0.0:
            return None
    return (s_lo, s_hi) if s_lo <= s_hi else None


def _restore_equality(qdot, a_hat, lb, ub):
    """Moves qdot inside [lb, ub] onto a_hat . qdot = 0, joints with the largest |a_hat| first.

    Used only to clean up a solver answer that misses (8c) by up to its tolerance: the change
    is of that size, so the vertex (and the optimum, to that tolerance) is kept. It succeeds
    whenever the hyperplane meets the box, since each joint can move to either bound.
    """
    qdot = qdot.copy()
    for i in np.argsort(-np.abs(a_hat)):
        residual = a_hat @ qdot
        if residual == 0.0 or a_hat[i] == 0.0:
            break
        qdot[i] = min(max(qdot[i] - residual / a_hat[i], lb[i]), ub[i])
    return qdot
