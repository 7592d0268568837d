"""One grasp's graph optimisation as a ``MathematicalProgram`` (no plant): costs, constraints and the SCP.

Terms (weights in ``AdaptationConfig``, limits in this module and ``adaptation.config``):

- follow: ``w_follow * |p_i - p_target_i|^2`` at the free nodes, ``X_WG_target = X_WH (X_OH^-1 X_OG)``;
- base: ``w_base * |b_i - b_nom_i|^2 + w_yaw * (yaw_i - yaw_nom_i)^2``; ``b_nom`` is the teacher's torso moved by
  one constant offset (in the torso frame) that puts the manipulate-phase gripper at the robot's nominal reach
  (``RingModel.nominal_reach`` ahead of the shoulder), ``yaw_nom`` the torso heading;
- smoothness: ``w_smooth_gripper`` and ``w_smooth_base`` times ``dt * |a_i|^2`` with ``a_i`` the finite-difference
  acceleration at node ``i`` (second differences of unequal spacing);
- torso: ``w_torso * (torso - torso_nominal)^2``;
- grasp (hard): the reach ends and the release starts at ``X_WO X_OG``; during manipulation every gripper node is
  ``X_WO_i X_OG`` exactly (bounding-box equalities), so the object moves as demonstrated (doors: the arc);
- base speed (hard, linear): per segment an octagon circumscribing the ``BASE_SPEED * dt`` disc shrunk by
  ``cos(pi/8)`` (so the true speed is <= BASE_SPEED), and ``|dyaw| <= BASE_YAW_RATE * dt``;
- furniture (hard, linear, softened by the SCP slack; ``footprint_rows``): each robot part (``ROBOT_PARTS``: the
  base body, and the spine behind the torso, which meets table tops) stays ``footprint_margin`` outside each
  furniture footprint (``furniture_footprints``) whose heights it overlaps, on the side of the face that
  separates them at the current base iterate (so a base beside a table leg may slide under the top);
- reachable ring (hard, ``RingModel``): horizontal shoulder-gripper distance in ``[r_min, r_max]`` (interpolated
  between the side- and top-approach bands by the approach's downward component), the gripper's bearing from
  the shoulder within ``[bearing_min, bearing_max]`` of the base heading, gripper height above the shoulder pan
  axis in ``[dz_min, dz_max]`` (the torso variable moves the shoulder), and for horizontal-ish approaches the
  approach heading within ``heading_max`` of the base yaw.

Repaired nodes (``repair``) hold their IK-verified base and gripper instead of the ring, height and heading.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from pydrake.solvers import ClarabelSolver, IpoptSolver, MathematicalProgram, SnoptSolver
from pydrake.symbolic import cos, sin

from tai_drake.learning.adaptation.config import (
    BASE_SPEED,
    BASE_YAW_RATE,
    RING,
    AdaptationConfig,
    RingModel,
)
from tai_drake.learning.adaptation.graph import Nodes
from tai_drake.learning.adaptation.targets import Targets
from tai_drake.poses import planar_rotation

# a stiff quadratic holds the reach's start at the ready pose (stiff against the follow terms)
_W_READY = 1e5  # per m^2 / rad^2 off the ready start
# repaired nodes are held at the IK-verified pose (``adaptation.repair``)
_W_IK_BASE = 1e4  # per m^2 of base off the IK-verified base
_W_IK_YAW = 1e3  # per rad^2 of heading off it
_W_IK_GRIPPER = 1e4  # per m^2 of a free gripper node off the position the repair was solved for
# the PR2 seen from above (base_footprint frame, our model's base_link collision boxes): the base body
# (0.668 m square up to 0.30 m, top trim to 0.312 m) and the spine behind the torso (0.274 x 0.26 m,
# centre 0.197 m behind the base centre, 0.30-0.70 m high: it meets table tops). Each part: centre
# offset (x, y), half sizes (x, y), height range; an obstacle only counts against the parts whose height
# range it overlaps, so the base may slide under a table top between its legs as far as the spine lets it.
# Parts above the floor meet only what starts above their bottom (table tops): tall furniture is the base
# body's. The arms are not parts: the working arm is the ring's and the repair's business; the idle LEFT arm
# parked beside its shoulder (``pr2.PARKED_ARM``) is not a part either: as one it kept the base so far from
# the table that top grasps near a rim failed.
ROBOT_PARTS: tuple[tuple[tuple[float, float], tuple[float, float], tuple[float, float]], ...] = (
    ((0.0, 0.0), (0.334, 0.334), (0.0, 0.312)), ((-0.197, 0.0), (0.137, 0.13), (0.312, 0.70)))
_FOOTPRINT_RANGE = 0.35  # m: footprints farther than this from a part at the base iterate are ignored
_SCP_ITERATIONS = 30
_SCP_TOLERANCE = 1e-5  # m / rad: step and ring violation at convergence
_SCP_TRUST = 0.3  # m / rad: largest base step per iterate
_SCP_SLACK_WEIGHT = 1e4  # per m of ring violation in an iterate
_SYMBOLIC_RING = False  # NLP solvers: the ring as symbolic expressions instead of small Python bindings


@dataclass(frozen=True, eq=False)
class Solution:
    success: bool
    cost: float
    P: np.ndarray  # (N, 3)
    B: np.ndarray  # (N, 3)
    torso: float
    time: float


def _accel_rows(times: np.ndarray) -> list[tuple[int, float, float, float, float]]:
    """(i, c_prev, c_mid, c_next, weight dt) of the finite-difference acceleration at interior nodes."""
    rows = []
    for i in range(1, len(times) - 1):
        h0, h1 = times[i] - times[i - 1], times[i + 1] - times[i]
        a, c = 2.0 / (h0 * (h0 + h1)), 2.0 / (h1 * (h0 + h1))
        rows.append((i, a, -(a + c), c, 0.5 * (h0 + h1)))
    return rows


def _ring_linearisation(ring: RingModel, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``d = R(-yaw)(p - b) - s_B`` and its Jacobian wrt ``(px, py, bx, by, yaw)`` at ``v`` (N, 5)."""
    sx, sy = ring.shoulder_xy
    c, s = np.cos(v[:, 4]), np.sin(v[:, 4])
    ex, ey = v[:, 0] - v[:, 2], v[:, 1] - v[:, 3]
    dx = c * ex + s * ey - sx
    dy = -s * ex + c * ey - sy
    J = np.zeros((len(v), 2, 5))
    J[:, 0, :4] = np.stack([c, s, -c, -s], axis=1)
    J[:, 1, :4] = np.stack([-s, c, s, -c], axis=1)
    J[:, 0, 4] = dy + sy
    J[:, 1, 4] = -(dx + sx)
    return np.stack([dx, dy], axis=1), J


def ring_violation(ring: RingModel, tg: Targets, P: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Per node: how far (m) the ring band and bearing wedge are violated (0 = satisfied)."""
    d, _ = _ring_linearisation(ring, np.column_stack([P[:, :2], B]))
    r = np.linalg.norm(d, axis=1)
    bearing = np.arctan2(d[:, 1], d[:, 0])
    out = np.maximum.reduce([tg.r_min - r, r - tg.r_max, np.zeros(len(r))])
    over = np.maximum(bearing - ring.bearing_max, 0) + np.maximum(ring.bearing_min - bearing, 0)
    return np.where(tg.repaired(), 0.0, out + r * np.sin(np.minimum(over, np.pi / 2)))


def solve_program(nodes: Nodes, tg: Targets, cfg: AdaptationConfig,
                  initial: Solution | None = None) -> Solution:
    """One graph optimisation for fixed grasp, orientations and ring bands (``cfg.solver``: scp/snopt/ipopt)."""
    t0 = time.perf_counter()
    N = len(nodes.times)
    prog = MathematicalProgram()
    P = prog.NewContinuousVariables(N, 3, "p")
    B = prog.NewContinuousVariables(N, 3, "b")
    tau = prog.NewContinuousVariables(1, "torso")[0]
    torso_lo, torso_hi, torso_nom = _add_bounds(prog, P, B, tau, tg, cfg)
    _add_costs(prog, P, B, tau, nodes, tg, cfg, torso_nom)
    _add_limits(prog, P, B, tau, nodes, tg)
    P0, B0, tau0 = _initial_guess(tg, cfg, initial, torso_lo, torso_hi)
    if cfg.solver == "scp":
        return _solve_scp(prog, P, B, tau, tg, cfg, P0, B0, tau0, t0)
    _add_ring_nonlinear(prog, P, B, tg)
    for row in footprint_rows(tg, B0, cfg):
        _add_footprint_row(prog, B, row)
    guess = np.zeros(prog.num_vars())
    prog.SetDecisionVariableValueInVector(P, P0, guess)
    prog.SetDecisionVariableValueInVector(B, B0, guess)
    prog.SetDecisionVariableValueInVector(np.array([tau]), np.array([tau0]), guess)
    solver = IpoptSolver() if cfg.solver == "ipopt" else SnoptSolver()
    result = solver.Solve(prog, guess)
    return Solution(bool(result.is_success()), float(result.get_optimal_cost()), result.GetSolution(P),
                    result.GetSolution(B), float(result.GetSolution(tau)), time.perf_counter() - t0)


def _add_bounds(prog, P, B, tau, tg: Targets, cfg: AdaptationConfig) -> tuple[float, float, float]:
    """Variable bounds (IPOPT needs them; the others converge faster with them), the torso's range, the
    ready start and the base cuts; returns the torso's bounds and nominal."""
    ring = RING
    N = len(P)
    p_t = tg.gripper[:, :3, 3]
    for i in range(N):
        if tg.fixed[i]:
            prog.AddBoundingBoxConstraint(p_t[i], p_t[i], P[i])
        else:
            prog.AddBoundingBoxConstraint(p_t[i] - 1.0, p_t[i] + 1.0, P[i])
    lo_xy = p_t[:, :2].min(axis=0) - 2.5
    hi_xy = p_t[:, :2].max(axis=0) + 2.5
    yaw_n = tg.base_nom[:, 2]
    prog.AddBoundingBoxConstraint(np.tile(lo_xy, (N, 1)).ravel(), np.tile(hi_xy, (N, 1)).ravel(),
                                  B[:, :2].ravel())
    prog.AddBoundingBoxConstraint(yaw_n - np.pi, yaw_n + np.pi, B[:, 2])
    torso_nom = 0.15 if cfg.torso_nominal is None else float(cfg.torso_nominal)
    torso_lo = min(max(ring.torso_min, tg.torso_floor), ring.torso_max)
    torso_hi = ring.torso_max
    if cfg.fix_torso:
        torso_lo = torso_hi = float(np.clip(max(torso_nom, tg.torso_floor), ring.torso_min, ring.torso_max))
    if tg.torso_fixed is not None:  # repairs were verified at this torso: a new one would void them
        torso_lo = torso_hi = float(tg.torso_fixed)
    prog.AddBoundingBoxConstraint(torso_lo, torso_hi, tau)
    if tg.ready_start is not None:  # the reach starts at the ready tool pose relative to the base
        # a stiff quadratic, not equalities: Clarabel reported the equalities together with the bounding
        # boxes as infeasible although the program is feasible (any two of the three alone solve)
        xy, z_off = tg.ready_start
        y0 = float(tg.base_nom[0, 2])
        off = planar_rotation(y0) @ xy
        W = _W_READY
        prog.AddQuadraticCost(W * (B[0, 2] - y0) ** 2, is_convex=True)
        for k in range(2):
            prog.AddQuadraticCost(W * (P[0, k] - B[0, k] - off[k]) ** 2, is_convex=True)
        prog.AddQuadraticCost(W * (P[0, 2] - tau - z_off) ** 2, is_convex=True)
    for i, u, bound in tg.cuts:  # base push-backs learned from collisions
        prog.AddLinearConstraint(u[0] * B[i, 0] + u[1] * B[i, 1] <= bound)
    return torso_lo, torso_hi, torso_nom


def _add_costs(prog, P, B, tau, nodes: Nodes, tg: Targets, cfg: AdaptationConfig, torso_nom: float) -> None:
    """Follow the human, base near its nominal, repaired nodes held, torso nominal, smoothness."""
    N = len(P)
    p_t = tg.gripper[:, :3, 3]
    repaired = tg.repaired()
    for i in np.flatnonzero(~tg.fixed):
        prog.AddQuadraticErrorCost(cfg.w_follow * np.eye(3), p_t[i], P[i])
    Wb = np.diag([cfg.w_base, cfg.w_base, cfg.w_yaw])
    for i in range(N):
        prog.AddQuadraticErrorCost(Wb, tg.base_nom[i], B[i])
    # repaired nodes: base (and free gripper) held at the IK-verified pose
    Wk = np.diag([_W_IK_BASE, _W_IK_BASE, _W_IK_YAW])
    for i in np.flatnonzero(repaired):
        prog.AddQuadraticErrorCost(Wk, tg.base_ik[i], B[i])
        if not tg.fixed[i]:
            prog.AddQuadraticErrorCost(_W_IK_GRIPPER * np.eye(3), tg.grip_ik[i], P[i])
    prog.AddQuadraticErrorCost(cfg.w_torso * np.eye(1), [torso_nom], [tau])
    # smoothness: finite-difference accelerations
    for i, a, b, c, w in _accel_rows(nodes.times):
        for k in range(3):
            if not (tg.fixed[i - 1] and tg.fixed[i] and tg.fixed[i + 1]):
                e = a * P[i - 1, k] + b * P[i, k] + c * P[i + 1, k]
                prog.AddQuadraticCost(cfg.w_smooth_gripper * w * e * e, is_convex=True)
            e = a * B[i - 1, k] + b * B[i, k] + c * B[i + 1, k]
            prog.AddQuadraticCost(cfg.w_smooth_base * w * e * e, is_convex=True)


def _add_limits(prog, P, B, tau, nodes: Nodes, tg: Targets) -> None:
    """Base speed limits; the height band and heading (linear) where no repair proves the node."""
    ring = RING
    N = len(P)
    dirs = [(np.cos(a), np.sin(a)) for a in np.arange(8) * np.pi / 4]
    for i in range(N - 1):
        dt = nodes.times[i + 1] - nodes.times[i]
        lim = BASE_SPEED * dt * np.cos(np.pi / 8)
        dx, dy = B[i + 1, 0] - B[i, 0], B[i + 1, 1] - B[i, 1]
        for ux, uy in dirs:
            prog.AddLinearConstraint(ux * dx + uy * dy <= lim)
        prog.AddLinearConstraint(B[i + 1, 2] - B[i, 2] <= BASE_YAW_RATE * dt)
        prog.AddLinearConstraint(B[i, 2] - B[i + 1, 2] <= BASE_YAW_RATE * dt)
    for i in np.flatnonzero(~tg.repaired()):
        prog.AddLinearConstraint(P[i, 2] - tau, ring.shoulder_z0 + ring.dz_min, ring.shoulder_z0 + ring.dz_max)
        if np.isfinite(tg.heading[i]):
            prog.AddBoundingBoxConstraint(tg.heading[i] - ring.heading_max, tg.heading[i] + ring.heading_max,
                                          B[i, 2])


def _initial_guess(tg: Targets, cfg: AdaptationConfig, initial: Solution | None, torso_lo: float,
                   torso_hi: float) -> tuple[np.ndarray, np.ndarray, float]:
    """The previous round's solution with the fixed and repaired nodes put in place, else the targets and
    base nominals pushed out of the furniture."""
    p_t = tg.gripper[:, :3, 3]
    repaired = tg.repaired()
    if initial is not None:
        P0, B0, tau0 = initial.P.copy(), initial.B.copy(), float(np.clip(initial.torso, torso_lo, torso_hi))
        P0[tg.fixed] = p_t[tg.fixed]
        B0[repaired] = tg.base_ik[repaired]
        free_rep = repaired & ~tg.fixed
        P0[free_rep] = tg.grip_ik[free_rep]
    else:
        P0, B0 = p_t.copy(), tg.base_nom.copy()
        tau0 = float(np.clip(np.median(p_t[:, 2]) - RING.shoulder_z0 + 0.05, torso_lo, torso_hi))
        B0 = _push_out_of_footprints(B0, tg, cfg)
    return P0, B0, tau0


def _add_ring_nonlinear(prog, P, B, tg: Targets) -> None:
    """The exact ring constraints for SNOPT/IPOPT: symbolic expressions or small Python bindings."""
    ring = RING
    sx, sy = ring.shoulder_xy
    sb_max, cb_max = np.sin(ring.bearing_max), np.cos(ring.bearing_max)
    sb_min, cb_min = np.sin(ring.bearing_min), np.cos(ring.bearing_min)

    def ring_fn(v):  # v = (px, py, bx, by, yaw): floats or AutoDiffXd
        c, s = np.cos(v[4]), np.sin(v[4])
        ex, ey = v[0] - v[2], v[1] - v[3]
        dx = c * ex + s * ey - sx
        dy = -s * ex + c * ey - sy
        return np.array([dx * dx + dy * dy, -sb_max * dx + cb_max * dy, sb_min * dx - cb_min * dy])

    for i in range(len(P)):
        if _SYMBOLIC_RING:
            c, s = cos(B[i, 2]), sin(B[i, 2])
            ex, ey = P[i, 0] - B[i, 0], P[i, 1] - B[i, 1]
            dx = c * ex + s * ey - sx
            dy = -s * ex + c * ey - sy
            prog.AddConstraint(dx * dx + dy * dy, tg.r_min[i] ** 2, tg.r_max[i] ** 2)
            prog.AddConstraint(-sb_max * dx + cb_max * dy, -np.inf, 0.0)
            prog.AddConstraint(sb_min * dx - cb_min * dy, -np.inf, 0.0)
        else:
            prog.AddConstraint(ring_fn, [tg.r_min[i] ** 2, -np.inf, -np.inf], [tg.r_max[i] ** 2, 0.0, 0.0],
                               np.array([P[i, 0], P[i, 1], B[i, 0], B[i, 1], B[i, 2]]))


def footprint_rows(tg: Targets, Bk: np.ndarray, cfg: AdaptationConfig) -> list[tuple]:
    """Base keep-out, linearised at the base iterate ``Bk``: per node, robot part and nearby footprint one
    half-plane.

    A robot part (rectangle, offset ``o``, half sizes ``hx, hy`` in the base frame) reaches
    ``f = hx |cos phi| + hy |sin phi| - (o_x cos phi - o_y sin phi)`` beyond ``n . b`` along a footprint face
    normal ``n`` (``phi`` = yaw - heading of ``n``). The face is the separating one AT THE ITERATE: of the four
    faces, the one the part is farthest beyond (least inside, if it overlaps), so a base beside a table leg keeps
    to that side of the leg -- it may slide under the table top between the legs -- instead of one face's
    half-plane ruling out everything behind the leg. Footprints the part is more than ``_FOOTPRINT_RANGE``
    away from at the iterate are left out (the trust region keeps the next iterate within ``_SCP_TRUST``).
    Linearised in yaw: ``n . b - f'(yaw_k) yaw >= n . c + h_n + margin + f(yaw_k) - f'(yaw_k) yaw_k``; exact at
    an SCP fixed point.
    """
    rows = []
    if not ROBOT_PARTS or not tg.footprints:
        return rows
    reach = max(np.hypot(abs(ox) + hx, abs(oy) + hy) for (ox, oy), (hx, hy), _ in ROBOT_PARTS)
    for fp in tg.footprints:
        parts = [p for p in ROBOT_PARTS  # a part above the floor meets only what starts above its bottom
                 if not (fp.z_range[1] < p[2][0] or fp.z_range[0] > p[2][1]
                         or (p[2][0] > 0.0 and fp.z_range[0] < p[2][0]))]
        if not parts:
            continue
        far = np.max(np.abs((Bk[:, :2] - fp.centre) @ fp.axes) - fp.half, axis=1) > _FOOTPRINT_RANGE + reach
        for i in np.flatnonzero(~far):
            b, yaw = Bk[i, :2], float(Bk[i, 2])
            d = fp.axes.T @ (b - fp.centre)
            for (ox, oy), (hx, hy), _ in parts:
                best = None
                for k in range(2):
                    n = (1.0 if d[k] >= 0.0 else -1.0) * fp.axes[:, k]
                    phi = yaw - float(np.arctan2(n[1], n[0]))
                    c, s_ = np.cos(phi), np.sin(phi)
                    f = hx * abs(c) + hy * abs(s_) - (ox * c - oy * s_)  # reach of the part along n beyond b
                    gap = abs(float(d[k])) - fp.half[k] - f
                    if best is None or gap > best[0]:
                        df = -hx * np.sign(c) * s_ + hy * np.sign(s_) * c + (ox * s_ + oy * c)
                        best = (gap, n, f, df, k)
                gap, n, f, df, k = best
                if gap > _FOOTPRINT_RANGE:
                    continue
                bound = float(n @ fp.centre + fp.half[k] + cfg.footprint_margin + f - df * yaw)
                rows.append((i, n, df, bound))
    return rows


def _add_footprint_row(prog, B, row, sigma=None):
    i, n, k_yaw, bound = row
    if sigma is None:  # numeric coefficients: no symbolic expression to parse (many rows per SCP iterate)
        return prog.AddLinearConstraint(np.array([[n[0], n[1], -k_yaw]]), [bound], [np.inf], B[i])
    return prog.AddLinearConstraint(np.array([[n[0], n[1], -k_yaw, 1.0]]), [bound], [np.inf],
                                    np.array([B[i, 0], B[i, 1], B[i, 2], sigma[i]]))


def _push_out_of_footprints(B0: np.ndarray, tg: Targets, cfg: AdaptationConfig) -> np.ndarray:
    """Initial guess: each nominal base moved out along the violated half-planes (a feasible-ish start)."""
    B = B0.copy()
    for _ in range(3):
        for i, n, k_yaw, bound in footprint_rows(tg, B, cfg):
            gap = bound - (n @ B[i, :2] - k_yaw * B[i, 2])
            if gap > 0.0:
                B[i, :2] += gap * n
    return B


def _solve_scp(prog, P, B, tau, tg: Targets, cfg: AdaptationConfig, P0, B0, tau0, t0) -> Solution:
    """Sequential convex programming: the ring linearised about the last iterate, each iterate one SOCP.

    Per node, with ``d = R(-yaw)(p - b) - s_B`` linearised to ``d_lin``: ``|d_lin| <= r_max`` (Lorentz cone),
    ``n . d_lin >= r_min`` with ``n`` the last iterate's direction of ``d`` (a half-plane outside the inner
    circle: conservative), the bearing wedge as two half-planes, all softened by a slack ``sigma_i >= 0``
    (cost ``_SCP_SLACK_WEIGHT * sigma``) so every iterate is solvable; a trust region bounds each step. At a
    fixed point the linearisation is exact, so the converged iterate satisfies the true ring.
    """
    ring = RING
    N = len(P)
    sb_max, cb_max = np.sin(ring.bearing_max), np.cos(ring.bearing_max)
    sb_min, cb_min = np.sin(ring.bearing_min), np.cos(ring.bearing_min)
    sigma = prog.NewContinuousVariables(N, "sigma")
    prog.AddBoundingBoxConstraint(0.0, np.inf, sigma)
    prog.AddLinearCost(_SCP_SLACK_WEIGHT * np.ones(N), 0.0, sigma)
    solver = ClarabelSolver()
    Pk, Bk, tk = P0.copy(), B0.copy(), tau0
    success, cost = False, np.inf
    trust = _SCP_TRUST
    for _ in range(_SCP_ITERATIONS):
        v = np.column_stack([Pk[:, :2], Bk])
        d, J = _ring_linearisation(ring, v)
        n = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-6)
        added = []
        for i in np.flatnonzero(~tg.repaired()):
            x = np.array([P[i, 0], P[i, 1], B[i, 0], B[i, 1], B[i, 2]])
            off = d[i] - J[i] @ v[i]
            dl = [sum(J[i, r, k] * x[k] for k in range(5)) + off[r] for r in range(2)]  # linear expressions
            added.append(prog.AddLorentzConeConstraint(np.array([tg.r_max[i] + sigma[i], dl[0], dl[1]])))
            added.append(prog.AddLinearConstraint(n[i, 0] * dl[0] + n[i, 1] * dl[1] + sigma[i] >= tg.r_min[i]))
            added.append(prog.AddLinearConstraint(-sb_max * dl[0] + cb_max * dl[1] - sigma[i] <= 0.0))
            added.append(prog.AddLinearConstraint(sb_min * dl[0] - cb_min * dl[1] - sigma[i] <= 0.0))
        added.append(prog.AddBoundingBoxConstraint((Bk - trust).ravel(), (Bk + trust).ravel(), B.ravel()))
        added += [_add_footprint_row(prog, B, row, sigma) for row in footprint_rows(tg, Bk, cfg)]
        result = solver.Solve(prog)
        for b in added:
            prog.RemoveConstraint(b)
        if not result.is_success():
            trust *= 2.0
            continue
        Pn, Bn, tn = result.GetSolution(P), result.GetSolution(B), float(result.GetSolution(tau))
        step = max(np.max(np.abs(Pn - Pk)), np.max(np.abs(Bn - Bk)), abs(tn - tk))
        Pk, Bk, tk = Pn, Bn, tn
        slack = float(np.max(result.GetSolution(sigma)))
        cost = float(result.get_optimal_cost()) - _SCP_SLACK_WEIGHT * float(np.sum(result.GetSolution(sigma)))
        viol = float(np.max(ring_violation(ring, tg, Pk, Bk)))
        if step < _SCP_TOLERANCE and viol < _SCP_TOLERANCE:
            success = slack < _SCP_TOLERANCE
            break
    return Solution(success, cost, Pk, Bk, tk, time.perf_counter() - t0)
