"""Contact-force optimisation, the QP (12) of Fan et al.

Given the wrench ``F_des`` the fingers must apply to the object (from the
impedance law, :mod:`drake_gait.impedance`), find fingertip forces inside
linearised friction cones that produce it:

    min_λ  α1 ‖f‖² + α2 ‖f - f_prev‖² + α3 ‖Δ‖²           (12a)
    s.t.   Δ = F_des - G f                                  (12c)
           f = B λ                                          (12d)
           λ >= 0                                           (12e)

(12b) is the impedance law itself and lives in :mod:`drake_gait.impedance`.
:class:`ContactForceQp` solves (12) with DAQP, in the forces rather than λ (its
docstring says why).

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
from dataclasses import dataclass

import daqp
import numpy as np

from drake_gait.scenario import ForceQpConfig

__all__ = [
    "ContactForceQp",
    "ForceQpSolution",
    "friction_pyramid",
    "grasp_map",
]


_FLOAT = np.dtype(float)
_BOOL = np.dtype(bool)
_INF = math.inf
_sqrt = math.sqrt

# The QP runs every 2 ms control tick, between physics steps that evict the CPU caches: there,
# each small numpy call (np.array, reshape, @ on 3-vectors, isfinite, slicing...) costs 3-10 µs
# while a float operation costs ~0.1 µs. So the per-contact geometry (pyramids, contact frames,
# the grasp-map products, λ) is written in plain floats, and a solve makes only the numpy calls
# DAQP's arrays and the returned arrays need.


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
    t1 = (0.0, -nz, ny) if nz >= 0.9 or nz <= -0.9 else (-ny, nx, 0.0)  # x × n, z × n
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


def friction_pyramid(n_W: np.ndarray, mu: float, n_edges: int) -> np.ndarray:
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


def _float_rows(x, n: int) -> list:
    """x as n lists of 3 floats; ValueError if it has another size. An (n, 3) float array, the
    usual input, takes one numpy call (see the note above)."""
    if type(x) is not np.ndarray or x.dtype is not _FLOAT or x.shape != (n, 3):
        x = np.asarray(x, dtype=float).reshape(n, 3)
    return x.tolist()


def _float_list(x, n: int) -> list:
    """x as a list of n floats; ValueError if it has another size (one numpy call for an (n,)
    float array)."""
    if type(x) is not np.ndarray or x.dtype is not _FLOAT or x.shape != (n,):
        x = np.asarray(x, dtype=float).reshape(n)
    return x.tolist()


_ZEROS_3 = (0.0, 0.0, 0.0)
_ZEROS_18 = (0.0,) * 18  # a breaking finger's three rows of (G R)ᵀ


class ContactForceQp:
    """The force-optimisation QP (12), built once and re-solved every tick.

    Solved by DAQP (a dual active-set solver for small dense QPs) in the forces themselves,
    each finger's written in its contact frame, ``f_i = R_i y_i`` with ``R_i = [n_i t1_i t2_i]``
    (:func:`_tangent_basis`), Δ eliminated by (12c) and the pyramid (12d)-(12e) written as its
    facets:

        min_y  ½ yᵀ H y + hᵀ y,   H = 2 [(α1 + α2) I + α3 (G R)ᵀ G R],
                                  h = -2 α2 Rᵀ f_prev - 2 α3 (G R)ᵀ F_des
        s.t.   mu_i cos(π/n_edges) y_in - (cos φ_k y_it1 + sin φ_k y_it2) >= 0,
               φ_k = 2π (k + ½) / n_edges, for each facet k of finger i's pyramid,

    which is (12a) up to a constant (R is orthonormal, so ‖f‖ = ‖y‖). Facet k, between edges
    k and k+1, says that the tangential force towards its middle is at most the face's
    ``mu cos(π/n_edges)`` times the normal force ``y_in``: the set ``{B_i λ_i : λ_i >= 0}``
    (the paper's conservative pyramid, after Liu (2009)). In the contact frame the facet rows
    depend on μ alone, so they are rewritten only when μ changes; a frictionless contact's
    tangential force is a simple bound ``y_it = 0`` rather than a degenerate cone.

    Why DAQP, and this form: measured side by side with quadprog, proxsuite, piqp, clarabel,
    OSQP 1.x (own workspace, warm start) and Drake's OsqpSolver (the previous implementation)
    on ~800 instances (four contacts on the 3 cm cylinder, μ = 0.5, f_min = 1 N; a breaking
    finger, an f_max ramp, tilted normals, frictionless contacts, infeasible wrenches) against
    a KKT-certified reference, DAQP was the fastest solver call (~8 µs on this form, quadprog
    ~17, proxsuite ~44, piqp ~54, clarabel ~450) and, with quadprog, the only one within
    1e-9 N everywhere (OsqpSolver: 2e-5 N; proxsuite returned a 1 N error as solved on a
    frictionless instance). DAQP needs a positive definite Hessian. In λ the Hessian BᵀHB is
    singular (rank 3N of N n_edges: B_i has more edges than dimensions); DAQP's proximal
    fallback on it was no faster, off by up to 2e-5 N, and a workspace first set up on a
    frictionless instance returned NaN with a success flag for every later solve. In y, H is
    positive definite whenever α1 + α2 > 0. With an exact active-set method H's conditioning
    (α3 GᵀG's torque rows scale with the squared lever arm, ~1e-3 m², against α1 + α2) is
    harmless: the ill-conditioning that made ADMM (OSQP) slow and inexact with Δ eliminated
    does not arise. The time of a whole solve is in :meth:`solve`.

    λ, which the facet form does not compute, is recovered per finger in closed form: on the
    plane ``n·f = 1`` the pyramid is a regular polygon with vertices ``n + mu t_k`` around its
    centre n, and ``f_i / (n·f_i)`` lies in the triangle (centre, vertex k, vertex k+1) of its
    sector, whose barycentric coordinates (the centre spread evenly over all edges) give
    λ_i >= 0. The returned f is B λ computed from those coordinates, so it lies in the pyramid
    exactly even where the solver met a facet only to its tolerance.

    The breaking finger (paper §5): for each finger with ``active[i]`` False its columns of G
    are zeroed, as in the paper, and its forces are bounded to [0, 0], so its force and λ are
    exactly zero and the other fingers carry F_des.

    Extension (not in the paper): ``f_min`` adds ``n_i · f_i >= f_min`` for each active
    finger, a squeeze margin the controller may ask for so that no holding finger unloads to
    zero normal force; in the contact frame it is a simple bound on ``y_in``. ``f_min = 0`` is
    the paper's QP exactly: the bound is then ``y_in >= 0``, which the pyramid already implies
    for mu > 0 and which keeps a frictionless contact from pulling. The same bound takes
    ``f_max``, an upper bound per finger (a finger being unloaded before it breaks contact;
    also an extension).

    A failed solve or non-finite input never raises: :meth:`solve` returns
    ``success=False`` with ``f = f_prev`` and increments :attr:`failures`. DAQP reports an
    infeasible, non-convex or cycling problem, or its iteration limit, by its exit flag; it
    returns NaN "successfully" for NaN data, which the input checks and a finiteness check of
    the result both catch.

    ``f_prev`` is remembered here between solves by default; a LeafSystem, whose
    tick-to-tick memory must live in its Context, passes ``f_prev`` explicitly
    instead, and the solve is then a pure function of its arguments: every solve starts DAQP
    from an empty active set (a warm start from the previous one was measured to save 2 %),
    and the workspace's data are scratch, overwritten by every solve.

    ``config`` is the scenario's ``controller.force_qp``: its ``alpha`` and ``pyramid_edges``
    shape the QP and are fixed here; μ and ``f_min`` are arguments of each solve (the
    ManipulationController passes the section's ``friction`` and ``min_normal_force``).

    ``solver_options``: DAQP settings (a dict, e.g. ``{"iter_limit": 100}``) overriding
    DAQP's defaults (``daqp.Model().settings``), which are used as they are: a primal
    tolerance of 1e-9 instead of 1e-6 gave the same f* (active rows are met exactly) and made
    DAQP call a third to a half of the (near-)frictionless instances with α1 = α2 = 1e-6
    infeasible.
    """

    def __init__(
        self,
        config: ForceQpConfig,
        n_contacts: int = 4,
        solver_options: dict | None = None,
    ):
        alpha, n_edges = config.alpha, config.pyramid_edges
        if len(alpha) != 3 or any(not (np.isfinite(a) and a >= 0) for a in alpha):
            raise ValueError(f"alpha must be three finite nonnegative weights, got {alpha}")
        if n_contacts < 1 or n_edges < 3:
            raise ValueError(f"need n_contacts >= 1 and n_edges >= 3, got {n_contacts}, {n_edges}")
        self.n_contacts = int(n_contacts)
        self.n_edges = int(n_edges)
        self.alpha = tuple(float(a) for a in alpha)
        self.failures = 0
        N, n_edges = self.n_contacts, self.n_edges
        n_y, n_rows = 3 * N, N * n_edges
        # The previous solution, kept as the Python floats a solve works in.
        self.reset()

        # Per-sector constants of the pyramid: sector k (between edges k and k+1) holds k+1
        # and both edges' directions (cos, sin); facet k's middle direction.
        cos, sin = _edge_directions(n_edges)
        self._sectors = [((k + 1) % n_edges, cos[k], sin[k], cos[(k + 1) % n_edges],
                          sin[(k + 1) % n_edges]) for k in range(n_edges)]
        self._inv_sin_sector = 1.0 / math.sin(2.0 * math.pi / n_edges)
        self._per_radian = n_edges / (2.0 * math.pi)
        facets = 2.0 * np.pi * (np.arange(n_edges) + 0.5) / n_edges
        # Finger i's facet rows act on its y_i (columns 3i..3i+2): [mu_i cos(π/n_edges),
        # -cos φ_k, -sin φ_k]; only the first column depends on μ.
        self._facet_rows = np.stack(
            [np.full(n_edges, math.cos(math.pi / n_edges)), -np.cos(facets), -np.sin(facets)],
            axis=1)
        self._A = np.zeros((n_rows, n_y))
        block, row, col = np.indices((N, n_edges, 3))
        self._A_index = ((n_edges * block + row) * n_y + 3 * block + col).ravel()
        # G of (12c) for Δ = F_des - G f, kept as grasp_map builds it: its force rows (identity
        # blocks, zero for a breaking finger) change only with the active set; each solve
        # writes its torque rows, the skew matrices [p_OC_i]× (p_OC × f = [p_OC]× f), in one
        # slice assignment through this flat view.
        self._G = np.zeros((6, n_y))
        self._G_torque = self._G.reshape(-1)[3 * n_y:]  # rows 3-5, flat
        # H = 2 α3 (G R)ᵀ G R + 2 (α1 + α2) I and h = -2 α3 (G R)ᵀ F_des - 2 α2 Rᵀ f_prev keep
        # this order of operations and these BLAS products: f* is sensitive to H's and h's
        # last bits (one-ulp changes of their entries moved it by up to 1e-8 N on random
        # instances), so any reordering changes the solution by more than rounding. Each solve
        # writes (G R)ᵀ into _GR_T (one slice assignment) and H into _H in place.
        a1, a2, a3 = self.alpha
        self._ridge = 2.0 * (a1 + a2) * np.eye(n_y)
        self._scale_H, self._scale_F, self._scale_prev = 2.0 * a3, -2.0 * a3, 2.0 * a2
        self._GR_T_flat = np.zeros(6 * n_y)
        self._GR_T = self._GR_T_flat.reshape(n_y, 6)
        self._GR = self._GR_T.T
        self._H = np.zeros((n_y, n_y))
        # Bounds [y; facet rows] and constraint types (all inequalities). The simple bounds
        # change only with the active set, μ = 0 or not, f_min and f_max, the facet rows only
        # with μ: each is rewritten (and handed to DAQP) only when those change.
        self._lower = np.concatenate([np.full(n_y, -np.inf), np.zeros(n_rows)])
        self._upper = np.full(n_y + n_rows, np.inf)
        self._sense = np.zeros(n_y + n_rows, dtype=np.int32)
        self._bounds_key = self._facets_key = self._G_holding = None
        # The workspace is set up once (on a placeholder problem: H = I, μ = 1) and updated in
        # place by every solve.
        self._daqp = daqp.Model()
        if solver_options:
            self._daqp.settings = dict(solver_options)
        self._set_bounds([True] * N, 0.0, (), [1.0] * N)
        self._set_facets([1.0] * N)
        flag = self._daqp.setup(np.eye(n_y), np.zeros(n_y), self._A, self._upper, self._lower,
                                self._sense)[0]
        if flag < 0:
            raise RuntimeError(f"DAQP setup failed with exit flag {flag}")

    @property
    def f_prev(self) -> np.ndarray:
        """The previous solution's forces (N, 3), the f_prev of (12a); a copy."""
        return np.array(self._f_prev).reshape(self.n_contacts, 3)

    def reset(self) -> None:
        """Forget f_prev (the α2 term then pulls towards zero force)."""
        self._f_prev = [0.0] * (3 * self.n_contacts)  # f, flat
        self._lam_prev = [0.0] * (self.n_contacts * self.n_edges)

    def _failure(self, F_des, G: np.ndarray | None, f_prev: list | None) -> ForceQpSolution:
        self.failures += 1
        if f_prev is None:
            f, lam = self.f_prev, np.array(self._lam_prev)
        else:
            # The caller owns the memory and gave only forces: the λ behind them is unknown.
            f, lam = np.array(f_prev), np.full(self.n_contacts * self.n_edges, np.nan)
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

    def _checked_f_prev(self, f_prev) -> list | None:
        """f_prev as N lists of 3 floats (None stays None); ValueError on a wrong size."""
        if f_prev is None:
            return None
        N = self.n_contacts
        if type(f_prev) is np.ndarray and f_prev.dtype is _FLOAT:
            if f_prev.shape == (N, 3):
                return f_prev.tolist()
            if f_prev.shape == (3 * N,):
                values = f_prev.tolist()
                return [values[j:j + 3] for j in range(0, 3 * N, 3)]
        f_prev = np.array(f_prev, dtype=float)
        if f_prev.size != 3 * N:
            raise ValueError(f"f_prev must have {3 * N} entries, got {f_prev.size}")
        return f_prev.reshape(N, 3).tolist()

    def _set_bounds(self, holding: list, f_min: float, f_max, mus: list) -> None:
        """The simple bounds on y and G's force rows: all that changes only with the active
        set, f_min, f_max and whether μ is zero."""
        N = self.n_contacts
        # y_in in [min(f_min, f_max_i), f_max_i] (a cap below f_min wins; 0 when f_min <= 0,
        # see the class docstring); a frictionless finger's tangential force is zero, and a
        # breaking finger's whole force.
        upper = [max(b, 0.0) for b in f_max] if f_max else [math.inf] * N
        bounds_lower, bounds_upper = [], []
        for i in range(N):
            if not holding[i]:
                bounds_lower += (0.0, 0.0, 0.0)
                bounds_upper += (0.0, 0.0, 0.0)
                continue
            lower = min(f_min, upper[i]) if f_min > 0.0 else 0.0
            slip = math.inf if mus[i] > 0.0 else 0.0
            bounds_lower += (lower, -slip, -slip)
            bounds_upper += (upper[i], slip, slip)
        self._lower[: 3 * N] = bounds_lower
        self._upper[: 3 * N] = bounds_upper
        if holding != self._G_holding:
            self._G[:3] = np.tile(np.eye(3), N) * np.repeat(holding, 3)[None, :]
            self._G_holding = holding

    def _set_facets(self, mus: list) -> None:
        """The facet rows, which change only with μ, and each edge's scale sqrt(1 + μ²)."""
        rows = np.repeat(self._facet_rows[None], self.n_contacts, axis=0)  # (N, n_edges, 3)
        rows[:, :, 0] *= np.array(mus)[:, None]
        self._A.flat[self._A_index] = rows.ravel()
        self._edge_scales = [math.sqrt(1.0 + m * m) for m in mus]

    def solve(
        self,
        F_des: np.ndarray,
        p_WC: np.ndarray,
        n_W: np.ndarray,
        p_WO: np.ndarray,
        mu: float | np.ndarray,
        active: np.ndarray,
        f_min: float,
        f_prev: np.ndarray | None = None,
        f_max: np.ndarray | None = None,
    ) -> ForceQpSolution:
        """Solves (12) for this tick; without ``f_prev``, remembers the result as the next f_prev.

        Measured on this project's 2-core machine (shared with a simulation campaign, so
        absolute times drift by tens of per cent between runs), call by call against the
        previous version of this method, whose f, λ and Δ this one reproduces bit for bit:
        warm (four contacts on the 3 cm cylinder, f_prev the previous solution), 75-84 µs
        median against 99-111 µs (-24 %); inside the closed loop (cylinder.yaml, the two
        alternating tick by tick), 117-156 µs against 148-195 µs (-20 %). DAQP's update and
        solve are ~14 µs of the warm time and ~55 µs of the in-loop time, the float code
        another ~60 µs in the loop; around them the solve makes 20 numpy calls and
        operations (a tolist per input array and one of DAQP's answer, four for H, three for
        h, six for Δ and the returned arrays) where that version made 38, and 22 other C calls
        (math, sum) where it made 67.
        Drake's OsqpSolver, used before DAQP, took 0.27-0.38 ms warm.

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
        N = self.n_contacts
        f_prev = self._checked_f_prev(f_prev)
        G = None
        # The inputs become Python floats, each float array with one tolist() (the usual
        # case; anything else is converted as np.asarray would), and are checked in floats.
        try:
            if type(F_des) is not np.ndarray or F_des.dtype is not _FLOAT or F_des.shape != (6,):
                F_des = np.asarray(F_des, dtype=float).reshape(-1)
                if F_des.shape != (6,):
                    raise ValueError(f"F_des must have 6 entries, got {F_des.size}")
            if type(active) is np.ndarray and active.dtype is _BOOL and active.shape == (N,):
                holding = active.tolist()
            else:
                holding = np.asarray(active, dtype=bool).reshape(N).tolist()
            p_O = _float_list(p_WO, 3)
            points = _float_rows(p_WC, N)
            normals = _float_rows(n_W, N)
            if type(mu) is float:
                mus = [mu] * N
            else:
                mu = np.asarray(mu, dtype=float)
                mus = [float(mu)] * N if mu.ndim == 0 else np.broadcast_to(mu, (N,)).tolist()
            if False in holding:
                for i in range(N):
                    if not holding[i]:
                        # A breaking finger is out of contact: its tactile point, normal and
                        # friction may be undefined (NaN) and, with f_i = 0, do not matter.
                        points[i], normals[i], mus[i] = p_O, (0.0, 0.0, 1.0), 0.0
            f_min = float(f_min)
            f_max = () if f_max is None else _float_list(f_max, N)
            F = F_des.tolist()
            # A sum of floats is NaN or ±inf if any of them is (or if it overflows, ~1e308,
            # which would overflow G's products anyway): one check for many values.
            if not math.isfinite(sum(p_O) + sum(map(sum, points))):
                raise ValueError("non-finite contact point or object origin")
            if not (math.isfinite(sum(F) + f_min) and not (f_max and any(map(math.isnan, f_max)))):
                G = self._grasp_map(points, p_O, holding)
                raise ValueError("non-finite F_des or f_min, or NaN f_max")

            # Per finger, in floats: the contact frame R_i = [n t1 t2] (n normalised; a
            # non-finite or zero normal or a bad μ is a failure, as in friction_pyramid);
            # finger i's three rows of (G R)ᵀ, [e; p_OC_i × e] for e = n, t1, t2 (zero for a
            # breaking finger, whose columns of G the paper zeroes); Rᵀ f_prev, f_prev in the
            # contact frame; and finger i's columns of G's torque rows, [p_OC_i]×.
            if f_prev is None:
                it = iter(self._f_prev)
                prev = zip(it, it, it)
            else:
                prev = f_prev
            ox, oy, oz = p_O
            frames, rows, y_prev, t3, t4, t5 = [], [], [], [], [], []
            for (px, py, pz), (nx, ny, nz), m, held, (fx, fy, fz) in zip(
                    points, normals, mus, holding, prev):
                if not held:
                    frames += (None,)
                    rows += _ZEROS_18
                    y_prev += _ZEROS_3
                    t3 += _ZEROS_3
                    t4 += _ZEROS_3
                    t5 += _ZEROS_3
                    continue
                norm = _sqrt(nx * nx + ny * ny + nz * nz)
                if not 1e-9 <= norm < _INF:  # (False for NaN)
                    raise ValueError(
                        f"contact normals must be finite nonzero 3-vectors, got {[nx, ny, nz]}")
                if not 0.0 <= m < _INF:
                    raise ValueError(f"friction coefficients must be finite and >= 0, got {m}")
                n = nx, ny, nz = nx / norm, ny / norm, nz / norm
                t1, t2 = _tangent_basis(n)
                (ax, ay, az), (bx, by, bz) = t1, t2
                frames += ((n, t1, t2),)
                x, y, z = px - ox, py - oy, pz - oz
                rows += (nx, ny, nz, y * nz - z * ny, z * nx - x * nz, x * ny - y * nx,
                         ax, ay, az, y * az - z * ay, z * ax - x * az, x * ay - y * ax,
                         bx, by, bz, y * bz - z * by, z * bx - x * bz, x * by - y * bx)
                y_prev += (nx * fx + ny * fy + nz * fz, ax * fx + ay * fy + az * fz,
                           bx * fx + by * fy + bz * fz)
                t3 += (0.0, -z, y)
                t4 += (z, 0.0, -x)
                t5 += (-y, x, 0.0)
        except (ValueError, TypeError):
            return self._failure(F_des, G, f_prev)

        if f_prev is not None and not math.isfinite(sum(map(sum, f_prev))):
            return self._failure(F_des, self._grasp_map(points, p_O, holding), f_prev)
        # (The bounds depend on μ only through μ > 0; μ itself rarely changes.)
        key = (holding, f_min, f_max, mus)
        bounds_changed = key != self._bounds_key
        if bounds_changed:
            self._set_bounds(holding, f_min, f_max, mus)
            self._bounds_key = key
        facets_changed = mus != self._facets_key
        if facets_changed:
            self._set_facets(mus)
            self._facets_key = mus

        # H and h bit for bit as written in __init__: np.dot(a, a.T) is BLAS's syrk, as
        # a @ a.T is, and h's scaling and subtraction round in floats exactly as numpy's
        # elementwise operations would, without two more numpy calls.
        GR_T, H = self._GR_T, self._H
        self._GR_T_flat[:] = rows
        np.dot(GR_T, self._GR, out=H)
        H *= self._scale_H
        H += self._ridge
        scale_F, scale_prev = self._scale_F, self._scale_prev
        g = np.dot(GR_T, F_des).tolist()
        if scale_prev != 0.0:
            h = np.array([gj * scale_F - scale_prev * pj for gj, pj in zip(g, y_prev)])
        else:
            h = np.array([gj * scale_F for gj in g])

        try:
            # sense resets the active set: every solve starts cold (see the class docstring).
            flag = self._daqp.update(
                H=H, f=h, A=self._A if facets_changed else None,
                bupper=self._upper if bounds_changed else None,
                blower=self._lower if bounds_changed else None, sense=self._sense)
            if flag >= 0:
                y, _, flag, _ = self._daqp.solve()
                y = y.tolist()
        except (ValueError, RuntimeError):
            flag = -1
        # DAQP returns NaN with a success flag for NaN data (checked as the inputs were).
        if flag < 1 or not math.isfinite(sum(y)):
            self._bounds_key = self._facets_key = None  # the workspace may be stale
            return self._failure(F_des, self._grasp_map(points, p_O, holding), f_prev)

        lam, f = self._pyramid_coordinates(y, frames, mus)
        if f_prev is None:
            self._f_prev, self._lam_prev = f, lam
        # Δ with numpy's product, as F_des - grasp_map(...) @ f computes it: a sum in floats
        # would round differently, and Δ's entries are often near zero.
        self._G_torque[:] = t3 + t4 + t5
        f = np.array(f)
        delta = F_des - np.dot(self._G, f)
        return ForceQpSolution(True, f.reshape(N, 3), np.array(lam), delta)

    def _pyramid_coordinates(self, y: list, frames: list, mus: list) -> tuple[list, list]:
        """λ >= 0 of (12d) for the solver's y (3N floats, the forces in the contact frames),
        and f = B λ (3N floats); ``frames[i]`` is None for a breaking finger.

        On the plane n·f = 1 finger i's pyramid is the regular polygon with vertices
        ``n + mu t_k`` (edge k scaled by sqrt(1 + mu²)) around its centre n; ``p = f / (n·f)``
        lies in the triangle (centre, vertex k, vertex k+1) of the sector k its tangential
        angle falls in, and its barycentric coordinates (c, a, b) there, with the centre
        spread evenly over all edges (Σ_k t_k = 0), give λ. Coordinates that rounding or the
        solver's tolerance made negative are clipped, which moves f onto the pyramid: B λ is
        returned as f.
        """
        n_edges, sectors, per_radian = self.n_edges, self._sectors, self._per_radian
        inv_sin_sector, two_pi = self._inv_sin_sector, 2.0 * math.pi
        zeros = [0.0] * n_edges
        lam, f = [], []
        it = iter(y)
        for frame, m, scale, normal, q1, q2 in zip(frames, mus, self._edge_scales, it, it, it):
            if frame is None or normal <= 0.0:
                lam += zeros  # f_i = 0, λ_i = 0
                f += _ZEROS_3
                continue
            (nx, ny, nz), (ax, ay, az), (bx, by, bz) = frame
            weight = normal * scale
            if m <= 0.0:  # frictionless: the pyramid is the ray along n
                lam += [weight / n_edges] * n_edges
                f += (normal * nx, normal * ny, normal * nz)
                continue
            k = int((math.atan2(q2, q1) % two_pi) * per_radian)
            if k >= n_edges:
                k = n_edges - 1
            k1, c0, s0, c1, s1 = sectors[k]
            # p's tangential part (q1, q2) / (normal mu) = a t_k + b t_k+1.
            r = inv_sin_sector / (normal * m)
            a = (q1 * s1 - q2 * c1) * r
            b = (q2 * c0 - q1 * s0) * r
            a = a if a > 0.0 else 0.0
            b = b if b > 0.0 else 0.0
            if a + b > 1.0:  # just outside the facet: back onto it
                a, b = a / (a + b), b / (a + b)
            centre = 1.0 - a - b
            part = [weight * (centre if centre > 0.0 else 0.0) / n_edges] * n_edges
            part[k] += weight * a  # (centre clipped: a + b may round above 1)
            part[k1] += weight * b
            lam += part
            # f = B λ = normal (n + mu (a t_k + b t_k+1)).
            u1, u2 = normal * m * (a * c0 + b * c1), normal * m * (a * s0 + b * s1)
            f += (normal * nx + u1 * ax + u2 * bx,
                  normal * ny + u1 * ay + u2 * by,
                  normal * nz + u1 * az + u2 * bz)
        return lam, f
