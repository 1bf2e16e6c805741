"""Contact-force optimisation, the QP (12) of Fan et al.

Given the wrench ``F_des`` the fingers must apply to the object (from the
impedance law, :mod:`drake_gait.impedance`), find fingertip forces inside
linearised friction cones that produce it:

    min_λ  α1 ‖f‖² + α2 ‖f - f_prev‖² + α3 ‖Δ‖²           (12a)
    s.t.   Δ = F_des - G f                                  (12c)
           f = B λ                                          (12d)
           λ >= 0                                           (12e)

(12b) is the impedance law itself and lives in :mod:`drake_gait.impedance`.

Conventions (used throughout): wrenches are 6-vectors in the paper's order
``[f_x, f_y, f_z, tau_x, tau_y, tau_z]`` -- force first -- expressed in the world
frame W, with torque about the object's tracked origin ``p_WO``. Contact forces
``f_i`` are the forces the fingertips apply TO the object, in W, at the contact
points ``p_WC[i]``; ``n_W[i]`` is the unit inward normal, pointing from the
fingertip into the object (the direction a finger pushes).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydrake.solvers import (
    MathematicalProgram,
    MathematicalProgramResult,
    OsqpSolver,
    SolverOptions,
)

__all__ = [
    "ContactForceQp",
    "ForceQpSolution",
    "default_osqp_options",
    "friction_pyramid",
    "grasp_map",
]


_UNIT_Z = np.array([0.0, 0.0, 1.0])

# The pyramids and the grasp map are rebuilt every control tick for four contacts, so they are
# written in plain floats: each numpy call on a 3-vector costs ~1 µs and the array version of
# this geometry took ~45 µs a tick (np.cross alone ~20 µs a call), the float version ~15 µs.


def _tangent_basis(n: tuple) -> tuple[tuple, tuple]:
    """Unit tangents t1, t2 with (t1, t2, n) right-handed, for a unit normal n (floats).

    t1 = z × n is horizontal whenever n is not close to vertical, so for the
    side contacts of a grasp t2 is the vertical tangent and two pyramid edges
    point straight up and down: the direction that carries the object's weight
    gets the full friction coefficient. Near-vertical normals (|n_z| >= 0.9)
    use t1 = x × n instead; the switch only happens for contacts on a top or
    bottom face, and the chosen reference is always at least 25° from n, so
    the cross product is never ill-conditioned.
    """
    nx, ny, nz = n
    t1 = (0.0, -nz, ny) if abs(nz) >= 0.9 else (-ny, nx, 0.0)  # x × n, z × n
    norm = math.sqrt(t1[0] * t1[0] + t1[1] * t1[1] + t1[2] * t1[2])
    ax, ay, az = t1[0] / norm, t1[1] / norm, t1[2] / norm
    return (ax, ay, az), (ny * az - nz * ay, nz * ax - nx * az, nx * ay - ny * ax)


@functools.cache
def _edge_directions(n_edges: int) -> tuple[tuple, tuple]:
    """cos and sin of the edge angles 2πk/n_edges (cached: they are per-tick constants)."""
    if n_edges < 3:
        raise ValueError(f"a friction pyramid needs at least 3 edges, got {n_edges}")
    angles = 2.0 * np.pi * np.arange(n_edges) / n_edges
    return tuple(np.cos(angles).tolist()), tuple(np.sin(angles).tolist())


def _friction_pyramids(n_W: np.ndarray, mu: np.ndarray, n_edges: int) -> np.ndarray:
    """(N, 3, n_edges): :func:`friction_pyramid` for N normals at once."""
    normals = np.asarray(n_W, dtype=float).reshape(-1, 3).tolist()
    mus = np.broadcast_to(np.asarray(mu, dtype=float), (len(normals),)).tolist()
    edges = [_pyramid_edges(n, m, n_edges) for n, m in zip(normals, mus)]
    # edges[i][k] is edge k of contact i; the pyramid's columns are its edges.
    return np.array(edges).reshape(len(normals), n_edges, 3).transpose(0, 2, 1)


def _pyramid_edges(n_W, mu: float, n_edges: int) -> list:
    """The n_edges unit edges (float 3-tuples) of one contact's pyramid; ValueError on a
    non-finite or zero normal or a bad mu."""
    nx, ny, nz = n_W
    norm = math.sqrt(nx * nx + ny * ny + nz * nz)
    if not (math.isfinite(norm) and norm >= 1e-9):
        raise ValueError(f"contact normals must be finite nonzero 3-vectors, got {n_W}")
    if not (math.isfinite(mu) and mu >= 0):
        raise ValueError(f"friction coefficients must be finite and >= 0, got {mu}")
    n = (nx / norm, ny / norm, nz / norm)
    (ax, ay, az), (bx, by, bz) = _tangent_basis(n)
    scale = math.sqrt(1.0 + mu * mu)
    cos, sin = _edge_directions(n_edges)
    return [
        ((n[0] + mu * (ax * c + bx * s)) / scale,
         (n[1] + mu * (ay * c + by * s)) / scale,
         (n[2] + mu * (az * c + bz * s)) / scale)
        for c, s in zip(cos, sin)
    ]


def friction_pyramid(n_W: np.ndarray, mu: float, n_edges: int = 4) -> np.ndarray:
    """B_i of (12d): the (3, n_edges) unit edges of a pyramid inscribed in the cone.

    The Coulomb cone ``{f : ‖f - (n·f) n‖ <= mu n·f}`` about the unit inward
    normal ``n_W`` is replaced by the pyramid whose edges ``n + mu t_k`` lie ON
    the cone, at ``t_k = cos(2πk/n_edges) t1 + sin(2πk/n_edges) t2``. Every
    nonnegative combination of the edges is therefore inside the true cone (the
    paper's "conservative pyramid approximation", after Liu (2009)); the largest
    cone the pyramid contains has half-angle ``atan(mu cos(π/n_edges))``, less
    than the cone's ``atan(mu)``. A controller that wants a slip margin passes
    a reduced ``mu``. Columns are normalised so that ``λ`` has units of newtons
    along each edge and the QP is well scaled. ``n_W`` need not be unit length.
    """
    return _friction_pyramids(np.reshape(n_W, (1, 3)), np.array([mu]), n_edges)[0]


def grasp_map(p_WC: np.ndarray, p_WO: np.ndarray) -> np.ndarray:
    """G of (12c): (6, 3N), maps stacked contact forces ``[f_1; ...; f_N]`` to a wrench.

    ``G f = Σ_i [f_i; (p_WC[i] - p_WO) × f_i]``: the net force and the torque
    about ``p_WO``, both in W, in the paper's order. Because the forces are
    already in W, this is the paper's grasp map with the contact-frame rotations
    folded in.
    """
    points = np.asarray(p_WC, dtype=float).reshape(-1, 3).tolist()
    ox, oy, oz = np.asarray(p_WO, dtype=float).reshape(3).tolist()
    # The torque rows are the skew matrix [p_OC]×, so that [p_OC]× f_i = p_OC × f_i.
    rows = [[], [], [], [], [], []]
    for px, py, pz in points:
        x, y, z = px - ox, py - oy, pz - oz
        rows[0] += (1.0, 0.0, 0.0)
        rows[1] += (0.0, 1.0, 0.0)
        rows[2] += (0.0, 0.0, 1.0)
        rows[3] += (0.0, -z, y)
        rows[4] += (z, 0.0, -x)
        rows[5] += (-y, x, 0.0)
    return np.array(rows).reshape(6, 3 * len(points))


def default_osqp_options() -> SolverOptions:
    """OSQP options for :class:`ContactForceQp`, chosen by measurement.

    Measured on 60 random 4-contact instances (16 λ + 6 Δ variables), against
    an independent NNLS solve of the same problem:

    - ``rho = 1``: OSQP's default initial step (0.1) needs ~175 ADMM iterations
      here; 1.0 needs ~75, about half the solve time.
    - ``eps_abs = eps_rel = 1e-7``: α3 = 1000 amplifies any error in Δ, so
      OSQP's default 1e-3 leaves the optimal cost off by up to 0.7 %; at 1e-7 it
      agrees to ~4e-7 relative for no measurable extra iterations.
    - ``polishing = 0``: polishing bought no accuracy that the tolerances above
      do not already give, cost 20-50 µs, and OSQP 1.x prints "Polishing not
      needed" to stdout (regardless of ``verbose``) whenever the solution has
      no active bound, which would flood the console of a per-tick controller.
    - ``warm_starting`` is left alone: Drake's OsqpSolver sets up a fresh OSQP
      workspace on every Solve and does not use the initial guess (iteration
      counts are identical with the exact solution passed as a guess).
    - ``max_iter = 4000``: far above the ~100 iterations needed; an instance
      that hits it is reported as a failure rather than hung on.
    """
    options = SolverOptions()
    solver_id = OsqpSolver.id()
    options.SetOption(solver_id, "rho", 1.0)
    options.SetOption(solver_id, "eps_abs", 1e-7)
    options.SetOption(solver_id, "eps_rel", 1e-7)
    options.SetOption(solver_id, "polishing", 0)
    options.SetOption(solver_id, "max_iter", 4000)
    options.SetOption(solver_id, "verbose", 0)
    return options


@dataclass
class ForceQpSolution:
    """The result of one :meth:`ContactForceQp.solve`.

    ``f`` (N, 3): forces the fingertips apply to the object, in W (zero rows for
    inactive fingers); ``lam`` (N n_edges,): the pyramid coefficients λ;
    ``delta`` (6,): the wrench residual Δ = F_des - G f of (12c), in the
    paper's order. On failure ``success`` is False, ``f`` and ``lam`` are the
    previous solution's (``lam`` NaN when the caller passed ``f_prev``) and
    ``delta`` is ``F_des - G f_prev`` (NaN if the inputs were not finite).
    """

    success: bool
    f: np.ndarray
    lam: np.ndarray
    delta: np.ndarray


class ContactForceQp:
    """The force-optimisation QP (12), built once and re-solved every tick.

    f is eliminated with (12d), f = B λ; Δ is kept as a decision variable with
    (12c) as an equality constraint:

        min_{λ, Δ}  (α1 + α2) λᵀBᵀBλ - 2 α2 f_prevᵀ B λ + α3 ‖Δ‖²
        s.t.        G B λ + Δ = F_des,    λ >= 0.

    Eliminating Δ as well (a cost in λ only) is the same problem, but its
    Hessian carries α3 (GB)ᵀGB, whose torque rows scale with the squared lever
    arm (~1e-3 m²) against the α1 term: OSQP then needed ~1,400 ADMM iterations
    (some instances hit 4,000; ~2 ms) and still missed the optimal cost by up
    to 3e-4 relative. Keeping Δ makes the Hessian block-diagonal and well
    scaled: ~75 iterations with the options of :func:`default_osqp_options`.

    The program holds two :class:`QuadraticCost` bindings (on λ, updated per
    tick for B and f_prev; on Δ, fixed), one :class:`LinearEqualityConstraint`
    (12c), one :class:`BoundingBoxConstraint` (12e) and one
    :class:`LinearConstraint` (the squeeze margin below). The Binding handles
    are kept and their coefficients updated in place; the solver object is
    called directly.

    The breaking finger (paper §5): for each finger with ``active[i]`` False its
    columns of G are zeroed, as in the paper, and its λ upper bound is set to 0,
    so its force is exactly zero and the other fingers carry F_des.

    Extension (not in the paper): ``f_min`` adds ``n_i · f_i >= f_min`` for each
    active finger, a squeeze margin the controller may ask for so that no
    holding finger unloads to zero normal force. ``f_min = 0`` is the paper's
    QP exactly (the row is then unbounded, since every pyramid edge already has
    a positive normal component). The same rows take ``f_max``, an upper bound
    per finger (a finger being unloaded before it breaks contact; also an
    extension).

    A failed solve or non-finite input never raises: :meth:`solve` returns
    ``success=False`` with ``f = f_prev`` and increments :attr:`failures`.

    ``f_prev`` is remembered here between solves by default; a LeafSystem, whose
    tick-to-tick memory must live in its Context, passes ``f_prev`` explicitly
    instead, and the solve is then a pure function of its arguments (the
    program's coefficients are scratch, overwritten by every solve).
    """

    def __init__(
        self,
        n_contacts: int = 4,
        n_edges: int = 4,
        alpha: Sequence[float] = (0.01, 0.01, 1000.0),
        solver_options: SolverOptions | None = None,
    ):
        if len(alpha) != 3 or any(not (np.isfinite(a) and a >= 0) for a in alpha):
            raise ValueError(f"alpha must be three finite nonnegative weights, got {alpha}")
        if n_contacts < 1 or n_edges < 3:
            raise ValueError(f"need n_contacts >= 1 and n_edges >= 3, got {n_contacts}, {n_edges}")
        self.n_contacts = int(n_contacts)
        self.n_edges = int(n_edges)
        self.alpha = tuple(float(a) for a in alpha)
        self.failures = 0
        n_lam = self.n_contacts * self.n_edges

        self._prog = MathematicalProgram()
        self._lam = self._prog.NewContinuousVariables(n_lam, "lambda")
        self._delta = self._prog.NewContinuousVariables(6, "delta")
        # Placeholder coefficients below; every solve overwrites them before solving.
        self._force_cost = self._prog.AddQuadraticCost(
            np.eye(n_lam), np.zeros(n_lam), self._lam, is_convex=True
        )
        self._slack_cost = self._prog.AddQuadraticCost(
            2.0 * self.alpha[2] * np.eye(6), np.zeros(6), self._delta, is_convex=True
        )
        self._wrench = self._prog.AddLinearEqualityConstraint(
            np.hstack([np.ones((6, n_lam)), np.eye(6)]),
            np.zeros(6),
            np.concatenate([self._lam, self._delta]),
        )
        self._bounds = self._prog.AddBoundingBoxConstraint(
            np.zeros(n_lam), np.full(n_lam, np.inf), self._lam
        )
        # Row i of the squeeze constraint touches finger i's λ only.
        finger_of_edge = np.repeat(np.arange(self.n_contacts), self.n_edges)
        self._finger_rows = (np.arange(self.n_contacts)[:, None] == finger_of_edge).astype(float)
        self._squeeze = self._prog.AddLinearConstraint(
            self._finger_rows,
            np.full(self.n_contacts, -np.inf),
            np.full(self.n_contacts, np.inf),
            self._lam,
        )
        self._solver = OsqpSolver()
        self._options = default_osqp_options() if solver_options is None else solver_options
        self._result = MathematicalProgramResult()
        # λ are the program's first variables: the solution is read as a slice of x.
        assert self._prog.FindDecisionVariableIndices(self._lam) == list(range(n_lam))
        self._f_prev = np.zeros((self.n_contacts, 3))
        self._lam_prev = np.zeros(n_lam)
        # Scatter indices that put finger i's (3, n_edges) pyramid on B's block diagonal.
        finger, row, edge = np.indices((self.n_contacts, 3, self.n_edges))
        self._B_rows = 3 * finger + row
        self._B_cols = self.n_edges * finger + edge
        # BᵀB's block diagonal: the flat indices of finger i's (n_edges, n_edges) block.
        block, r, c = np.indices((self.n_contacts, self.n_edges, self.n_edges))
        self._BtB_blocks = ((self.n_edges * block + r) * n_lam + self.n_edges * block + c).ravel()
        self._BtB = np.zeros((n_lam, n_lam))
        # (12c)'s matrix [G B, I]: the Δ block never changes.
        self._wrench_A = np.hstack([np.zeros((6, n_lam)), np.eye(6)])
        # The bounds (12e) and the squeeze rows change only with the active set, μ, f_min and
        # f_max: they are rewritten only when those change.
        self._bounds_key = None
        self._ub = np.full(n_lam, np.inf)

    @property
    def f_prev(self) -> np.ndarray:
        """The previous solution's forces (N, 3), the f_prev of (12a); a copy."""
        return self._f_prev.copy()

    def reset(self) -> None:
        """Forget f_prev (the α2 term then pulls towards zero force)."""
        self._f_prev = np.zeros((self.n_contacts, 3))
        self._lam_prev = np.zeros(self.n_contacts * self.n_edges)

    def _failure(
        self, F_des: np.ndarray, G: np.ndarray | None, f_prev: np.ndarray | None
    ) -> ForceQpSolution:
        self.failures += 1
        if f_prev is None:
            f, lam = self._f_prev.copy(), self._lam_prev.copy()
        else:
            # The caller owns the memory and gave only forces: the λ behind them is unknown.
            f, lam = f_prev.copy(), np.full(self.n_contacts * self.n_edges, np.nan)
        delta = np.full(6, np.nan)
        F_des = np.asarray(F_des)
        if (
            G is not None
            and F_des.shape == (6,)
            and np.all(np.isfinite(F_des))
            and np.all(np.isfinite(f))
        ):
            delta = F_des - G @ f.reshape(-1)
        return ForceQpSolution(False, f, lam, delta)

    @staticmethod
    def _grasp_map(points, p_O, holding) -> np.ndarray:
        """G of (12c) with the breaking fingers' columns zeroed, for Δ = F_des - G f."""
        G = grasp_map(points, p_O)
        return G if all(holding) else G * np.repeat(holding, 3)[None, :]

    def _checked_f_prev(self, f_prev) -> np.ndarray | None:
        if f_prev is None:
            return None
        f_prev = np.array(f_prev, dtype=float)
        if f_prev.size != 3 * self.n_contacts:
            raise ValueError(f"f_prev must have {3 * self.n_contacts} entries, got {f_prev.size}")
        return f_prev.reshape(self.n_contacts, 3)

    def solve(
        self,
        F_des: np.ndarray,
        p_WC: np.ndarray,
        n_W: np.ndarray,
        p_WO: np.ndarray,
        mu: float | np.ndarray,
        active: np.ndarray,
        f_min: float = 0.0,
        f_prev: np.ndarray | None = None,
        f_max: np.ndarray | None = None,
    ) -> ForceQpSolution:
        """Solves (12) for this tick; without ``f_prev``, remembers the result as the next f_prev.

        Args:
            F_des: (6,) wrench the fingers must apply to the object (paper order, W).
            p_WC: (N, 3) contact points in W.
            n_W: (N, 3) inward contact normals in W (normalised here).
                Rows of inactive fingers (point, normal, mu) are ignored and
                may be NaN.
            p_WO: (3,) the object's tracked origin, the torque reference point.
            mu: friction coefficient the controller assumes, scalar or (N,).
            active: (N,) bool, False for the breaking finger I_b.
            f_min: minimum normal force [N] for each active finger (extension;
                0 is the paper's QP).
            f_prev: (N, 3) or (3N,) the f_prev of (12a), for a caller that keeps it in its
                own state (a LeafSystem's discrete state): then this object's own memory
                (:attr:`f_prev`) is neither read nor written, and a failure returns this
                ``f_prev`` (with ``lam`` NaN, since only the forces are known). None (the
                default) uses and updates the remembered previous solution.
            f_max: (N,) maximum normal force [N] of each active finger (extension; inf: no
                bound; None: none at all). A bound below ``f_min`` wins.
        """
        N, n_edges = self.n_contacts, self.n_edges
        f_prev = self._checked_f_prev(f_prev)
        G = None
        try:
            F_des = np.asarray(F_des, dtype=float).reshape(-1)
            if F_des.shape != (6,):
                raise ValueError(f"F_des must have 6 entries, got {F_des.size}")
            active = np.asarray(active, dtype=bool).reshape(N)
            # The per-contact geometry is built in floats (see _tangent_basis).
            holding = active.tolist()
            p_O = np.asarray(p_WO, dtype=float).reshape(3).tolist()
            points = np.asarray(p_WC, dtype=float).reshape(N, 3).tolist()
            normals = np.asarray(n_W, dtype=float).reshape(N, 3).tolist()
            mu = np.asarray(mu, dtype=float)
            # (np.broadcast_to costs ~10 µs; a scalar μ, the usual case, needs none.)
            mus = [float(mu)] * N if mu.ndim == 0 else np.broadcast_to(mu, (N,)).tolist()
            for i in range(N):
                if not holding[i]:
                    # A breaking finger is out of contact: its tactile point, normal and
                    # friction may be undefined (NaN) and, with λ_i = 0, do not matter.
                    points[i], normals[i], mus[i] = p_O, (0.0, 0.0, 1.0), 0.0
            f_min = float(f_min)
            f_max = () if f_max is None else tuple(
                np.asarray(f_max, dtype=float).reshape(N).tolist())
            if not all(map(math.isfinite, [*p_O, *(x for p in points for x in p)])):
                raise ValueError("non-finite contact point or object origin")
            if not (np.isfinite(F_des).all() and math.isfinite(f_min)
                    and all(not math.isnan(b) for b in f_max)):
                G = self._grasp_map(points, p_O, holding)
                raise ValueError("non-finite F_des or f_min, or NaN f_max")
            # Rejects non-finite or zero normals and bad mu.
            edges = [_pyramid_edges(n, m, n_edges) for n, m in zip(normals, mus)]
        except (ValueError, TypeError):
            return self._failure(F_des, G, f_prev)

        a1, a2, _ = self.alpha
        remember = f_prev is None
        if remember:
            f_prev_flat = self._f_prev.reshape(-1)
        elif np.isfinite(f_prev).all():
            f_prev_flat = f_prev.reshape(-1)
        else:
            return self._failure(F_des, self._grasp_map(points, p_O, holding), f_prev)

        # G B column by column, without forming G or B: the force rows of edge k of contact i
        # are the edge e_ik itself, the torque rows p_OC_i × e_ik (zero for a breaking finger,
        # whose columns of G the paper zeroes).
        columns = []
        ox, oy, oz = p_O
        for (px, py, pz), pyramid, held in zip(points, edges, holding):
            x, y, z = px - ox, py - oy, pz - oz
            columns += [
                (ex, ey, ez, y * ez - z * ey, z * ex - x * ez, x * ey - y * ex) if held
                else (0.0,) * 6
                for ex, ey, ez in pyramid
            ]
        GB = np.array(columns).T
        E = np.array(edges)  # (N, n_edges, 3): B_i = E[i]ᵀ
        # BᵀB is block diagonal with blocks E_i E_iᵀ; Bᵀ f_prev stacks E_i f_prev_i.
        self._BtB.flat[self._BtB_blocks] = (E @ E.transpose(0, 2, 1)).ravel()
        self._force_cost.evaluator().UpdateCoefficients(
            2.0 * (a1 + a2) * self._BtB,
            -2.0 * a2 * (E @ f_prev_flat.reshape(N, 3, 1)).ravel(),
            a2 * float(f_prev_flat @ f_prev_flat),
            is_convex=True,
        )
        self._wrench_A[:, : N * n_edges] = GB
        self._wrench.evaluator().UpdateCoefficients(self._wrench_A, F_des)
        key = (active.tobytes(), tuple(mus), f_min, f_max)
        if key != self._bounds_key:
            mu = np.array(mus)
            self._ub = np.where(np.repeat(active, n_edges), np.inf, 0.0)
            self._bounds.evaluator().set_bounds(np.zeros(N * n_edges), self._ub)
            # n_i · f_i = n_i · B_i λ_i, and every unit edge of a pyramid about n_i has the
            # normal component 1 / sqrt(1 + mu_i²).
            normal_rows = self._finger_rows * (1.0 / np.sqrt(1.0 + mu * mu))[:, None]
            squeeze_ub = np.array(f_max) if f_max else np.full(N, np.inf)
            squeeze_ub = np.where(active, np.maximum(squeeze_ub, 0.0), np.inf)
            squeeze_lb = np.where(active & (f_min > 0), np.minimum(f_min, squeeze_ub), -np.inf)
            self._squeeze.evaluator().UpdateCoefficients(normal_rows, squeeze_lb, squeeze_ub)
            self._bounds_key = key
        ub = self._ub

        try:
            self._solver.Solve(self._prog, None, self._options, self._result)
            solved = self._result.is_success()
        except RuntimeError:
            solved = False
        lam = self._result.get_x_val()[: N * n_edges] if solved else None
        if not solved or not np.isfinite(lam).all():
            return self._failure(F_des, self._grasp_map(points, p_O, holding), f_prev)
        # ADMM meets bounds only to eps; project so λ >= 0 and inactive λ == 0 hold exactly.
        lam = np.minimum(np.maximum(lam, 0.0), ub)
        f = (lam.reshape(N, 1, n_edges) @ E).reshape(N, 3)  # f_i = B_i λ_i
        delta = F_des - self._grasp_map(points, p_O, holding) @ f.reshape(-1)
        if remember:
            self._f_prev = f.copy()
            self._lam_prev = lam.copy()
        return ForceQpSolution(True, f, lam, delta)
