"""The path planner's equations as pure numpy functions (paper §4 eq. (5)-(13), §5 eq. (14)-(15)).

Notation (DESIGN.md §3): ``X_RC`` is the camera pose in the reference tcp frame of one
time step (paper's rT_c, its matrix elements T[i, j] are rT_cij); ``p_RN`` the nominal
line point (rx_n, 0, rz_n); a line in the image is ``xi = f(eta)``, eq. (5), in
normalized coordinates; ``z`` is the depth cz_s of the sensed line point along the
optical axis, eq. (6). The correction is the translation (x_d, 0, z_d) of the desired
tcp pose in the reference frame, eq. (3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
from pydrake.math import RigidTransform

from systems.interfaces import ImmutableValue, LinePolynomial


class SolveFailure(StrEnum):
    """Why a correction could not be computed. ``NONE`` for a good result."""

    NONE = ""
    SINGULAR = "singular Jacobian"
    NO_CONVERGENCE = "no convergence"
    OUT_OF_RANGE = "eta outside the polynomial's fitted range"
    BEHIND_CAMERA = "line point behind the camera"
    NOT_FINITE = "non-finite values"


@dataclass(frozen=True)
class SolverOptions:
    """Newton's method settings and the validity checks of a solution."""

    max_iterations: int = 10
    # Converged when every residual is below this: normalized units for eq. (5), metres else.
    tolerance: float = 1e-9
    # Jacobians with a larger condition number count as singular.
    max_condition: float = 1e10
    # How far (normalized units) eta may lie outside [eta_min, eta_max] of the fit.
    eta_margin: float = 0.02
    # A sensed point must be at least this far in front of the camera (m).
    min_depth_m: float = 1e-3


@dataclass(frozen=True)
class CorrectionResult:
    """The sensor correction of one reference pose, with what it took to get it.

    ``x_d``/``z_d`` are NaN unless ``ok``. ``xi``, ``eta``, ``z`` are the unknowns per line
    (the last iterate when the solve failed).
    """

    ok: bool
    x_d: float
    z_d: float
    xi: np.ndarray
    eta: np.ndarray
    z: np.ndarray
    iterations: int
    residual: float
    failure: SolveFailure = SolveFailure.NONE
    detail: str = ""

    @property
    def reason(self) -> str:
        return self.failure.value if not self.detail else f"{self.failure.value}: {self.detail}"

    @property
    def correction(self) -> np.ndarray:
        return np.array([self.x_d, self.z_d])


def _matrix(X_RC) -> np.ndarray:
    if isinstance(X_RC, RigidTransform):
        return X_RC.GetAsMatrix4()
    T = np.asarray(X_RC, dtype=float)
    if T.shape != (4, 4):
        raise ValueError(f"X_RC must be a RigidTransform or 4x4, got shape {T.shape}")
    return T


def _point3(p) -> np.ndarray:
    p = np.asarray(p, dtype=float).reshape(-1)
    if p.shape == (2,):  # (x_n, z_n)
        return np.array([p[0], 0.0, p[1]])
    if p.shape != (3,):
        raise ValueError(f"a nominal point needs (x, y, z) or (x, z), got {p}")
    return p


def nominal_start(T: np.ndarray, p_RN: np.ndarray) -> tuple[float, float, float]:
    """The nominal point projected into the camera: (xi, eta, z), eq. (6)."""
    p_CN = T[:3, :3].T @ (p_RN - T[:3, 3])
    z = p_CN[2]
    if abs(z) < 1e-12:
        z = 1e-12
    return p_CN[0] / z, p_CN[1] / z, p_CN[2]


def _finish(T, polys, xi, eta, z, p_RN, iterations, residual, failure, detail, opts):
    xi, eta, z = np.atleast_1d(xi), np.atleast_1d(eta), np.atleast_1d(z)
    nan = float("nan")
    if failure is SolveFailure.NONE:
        if not (np.all(np.isfinite(xi)) and np.all(np.isfinite(eta)) and np.all(np.isfinite(z))):
            failure, detail = SolveFailure.NOT_FINITE, ""
        elif np.any(z < opts.min_depth_m):
            failure, detail = SolveFailure.BEHIND_CAMERA, f"depth {np.min(z):.4g} m"
        else:
            for i, (poly, e) in enumerate(zip(polys, eta, strict=True)):
                if not poly.covers(float(e), opts.eta_margin):
                    failure = SolveFailure.OUT_OF_RANGE
                    detail = (
                        f"line {i}: eta {e:.4f} not in [{poly.eta_min:.4f}, {poly.eta_max:.4f}]"
                    )
                    break
    if failure is not SolveFailure.NONE:
        return CorrectionResult(False, nan, nan, xi, eta, z, iterations, residual, failure, detail)
    # Eq. (10) and (12) evaluated on line 0 (any line gives the same at the solution).
    d = T[:3, :3] @ np.array([xi[0], eta[0], 1.0])
    x_d = d[0] * z[0] + T[0, 3] - p_RN[0][0]
    z_d = d[2] * z[0] + T[2, 3] - p_RN[0][2]
    return CorrectionResult(True, float(x_d), float(z_d), xi, eta, z, iterations, residual)


def _condition_number(J: np.ndarray) -> float:
    """np.linalg.cond(J) (2-norm; inf when singular) without its per-call overhead."""
    s = np.linalg.svd(J, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0.0 else math.inf


def _newton(residual_and_jacobian, u0, opts):
    """Newton's method. Returns (u, iterations, residual_norm, failure, detail)."""
    u = np.array(u0, dtype=float)
    r, J = residual_and_jacobian(u)
    norm = float(np.abs(r).max())
    iterations = 0
    while norm > opts.tolerance:
        if iterations >= opts.max_iterations:
            return u, iterations, norm, SolveFailure.NO_CONVERGENCE, f"after {iterations}"
        if not (np.isfinite(J).all() and np.isfinite(r).all()):
            return u, iterations, norm, SolveFailure.NOT_FINITE, ""
        cond = _condition_number(J)
        if not cond < opts.max_condition:
            return u, iterations, norm, SolveFailure.SINGULAR, f"condition {cond:.3g}"
        u = u - np.linalg.solve(J, r)
        iterations += 1
        r, J = residual_and_jacobian(u)
        norm = float(np.abs(r).max())
    return u, iterations, norm, SolveFailure.NONE, ""


def solve_two_lines(
    X_RC,
    poly0: LinePolynomial,
    poly1: LinePolynomial,
    p_RN0,
    p_RN1,
    options: SolverOptions | None = None,
) -> CorrectionResult:
    """Horizontal and vertical correction from two lines.

    Unknowns u = (xi0, xi1, eta0, eta1, z0, z1); equations (5) and (8) for each line,
    (11) and (13); Newton's method from the nominal points projected with X_RC; then
    x_d from (10) and z_d from (12).
    """
    opts = options or SolverOptions()
    T = _matrix(X_RC)
    R, t = T[:3, :3], T[:3, 3]
    n0, n1 = _point3(p_RN0), _point3(p_RN1)
    s0, s1 = nominal_start(T, n0), nominal_start(T, n1)
    u0 = [s0[0], s1[0], s0[1], s1[1], s0[2], s1[2]]

    def rj(u):
        xi0, xi1, eta0, eta1, z0, z1 = u
        d0 = R @ np.array([xi0, eta0, 1.0])
        d1 = R @ np.array([xi1, eta1, 1.0])
        r = np.array(
            [
                xi0 - poly0.xi(eta0),  # (5)
                xi1 - poly1.xi(eta1),  # (5)
                d0[1] * z0 + t[1],  # (8)
                d1[1] * z1 + t[1],  # (8)
                (d0[0] * z0 - n0[0]) - (d1[0] * z1 - n1[0]),  # (11)
                (d0[2] * z0 - n0[2]) - (d1[2] * z1 - n1[2]),  # (13)
            ]
        )
        J = np.zeros((6, 6))
        J[0, 0], J[0, 2] = 1.0, -poly0.dxi_deta(eta0)
        J[1, 1], J[1, 3] = 1.0, -poly1.dxi_deta(eta1)
        J[2, [0, 2, 4]] = R[1, 0] * z0, R[1, 1] * z0, d0[1]
        J[3, [1, 3, 5]] = R[1, 0] * z1, R[1, 1] * z1, d1[1]
        for row, a in ((4, 0), (5, 2)):
            J[row] = [R[a, 0] * z0, -R[a, 0] * z1, R[a, 1] * z0, -R[a, 1] * z1, d0[a], -d1[a]]
        return r, J

    u, it, norm, failure, detail = _newton(rj, u0, opts)
    return _finish(
        T, (poly0, poly1), u[0:2], u[2:4], u[4:6], (n0, n1), it, norm, failure, detail, opts
    )


def solve_one_line(
    X_RC, poly: LinePolynomial, p_RN, options: SolverOptions | None = None
) -> CorrectionResult:
    """Horizontal correction from one line lying in the plane z_R = z_n (z_d = 0).

    Unknowns u = (xi, eta, z); equations (5), (8) and (12) with z_d = 0; x_d from (10).
    """
    opts = options or SolverOptions()
    T = _matrix(X_RC)
    R, t = T[:3, :3], T[:3, 3]
    n = _point3(p_RN)

    def rj(u):
        xi, eta, z = u
        d = R @ np.array([xi, eta, 1.0])
        r = np.array([xi - poly.xi(eta), d[1] * z + t[1], d[2] * z + t[2] - n[2]])
        J = np.array(
            [
                [1.0, -poly.dxi_deta(eta), 0.0],
                [R[1, 0] * z, R[1, 1] * z, d[1]],
                [R[2, 0] * z, R[2, 1] * z, d[2]],
            ]
        )
        return r, J

    u, it, norm, failure, detail = _newton(rj, nominal_start(T, n), opts)
    result = _finish(T, (poly,), u[0], u[1], u[2], (n,), it, norm, failure, detail, opts)
    if result.ok:  # (12) holds with z_d = 0 by construction; report it exactly.
        return CorrectionResult(
            True, result.x_d, 0.0, result.xi, result.eta, result.z, it, norm, SolveFailure.NONE
        )
    return result


@dataclass(frozen=True)
class PdErrorResult:
    """Eq. (15) at the image centre row: ``e_x`` (m), NaN unless ``ok``."""

    ok: bool
    e_x: float
    reason: str = ""


def pd_servo_error(
    X_TC, poly: LinePolynomial, x_n: float, z_n: float, eta_center: float = 0.0, margin=0.0
) -> PdErrorResult:
    """The lateral control error of classical visual servoing, eq. (15).

    The line's point in the image centre row ``eta_center`` is intersected with the
    plane z_T = z_n using the constant tcp-to-camera transform X_TC (paper's aT_c); the
    error is its x minus the nominal x_n. No camera pose, no prediction.
    """
    T = _matrix(X_TC)
    if not poly.covers(eta_center, margin):
        return PdErrorResult(False, float("nan"), "line does not reach the centre row")
    xi = float(poly.xi(eta_center))
    num = T[0, 0] * xi + T[0, 1] * eta_center + T[0, 2]
    den = T[2, 0] * xi + T[2, 1] * eta_center + T[2, 2]
    depth = (z_n - T[2, 3]) / den if abs(den) > 1e-12 else -1.0
    if not depth > 0:
        return PdErrorResult(False, float("nan"), "the ray does not reach the plane z = z_n")
    return PdErrorResult(True, float((z_n - T[2, 3]) * num / den + (T[0, 3] - x_n)))


def pd_update(x_prev: float, e: float, e_prev: float, kp: float, kd: float) -> float:
    """Eq. (14): x_cx(k) = x_cx(k-1) + K_P e(k) + K_D (e(k) - e(k-1))."""
    return x_prev + kp * e + kd * (e - e_prev)


def accel_limited_step(
    x: float, v: float, target: float, dt: float, a_max: float, v_max: float
) -> tuple[float, float]:
    """One step of a second-order follower of ``target`` with |a| <= a_max, |v| <= v_max.

    The speed aims at the discrete braking curve (the fastest speed from which the
    target can still be reached at rest with steps of a_max·dt), never at more than
    reaching the target this step, then changes by at most a_max·dt.
    """
    e = target - x
    a_dt = a_max * dt
    v_brake = a_dt * (np.sqrt(0.25 + 2.0 * abs(e) / (a_dt * dt)) - 0.5)
    v_goal = np.sign(e) * min(v_brake, abs(e) / dt, v_max)
    v_new = v + float(np.clip(v_goal - v, -a_max * dt, a_max * dt))
    return x + v_new * dt, v_new


@dataclass(frozen=True)
class CorrectionPolynomials(ImmutableValue):
    """Corrections (x_d, z_d) over time as polynomials, the paper's horizon trick (§4).

    Time enters as tau = (t - t0) / scale. Outside [t_lo, t_hi] (where it was fitted) the
    polynomial is continued along its end tangent: the line beyond the image is predicted
    to go on as it leaves it, which is what a predictive interface needs (a held value
    would tell the feedforward that the correction stops), without the blow-up of a
    cubic's extrapolation.
    """

    t0: float
    scale: float
    coeffs_x: np.ndarray
    coeffs_z: np.ndarray
    t_lo: float
    t_hi: float
    residual_max: float = 0.0
    sample_count: int = field(default=0)

    def rates(self, times) -> np.ndarray:
        """d/dt of (x_d, z_d) at ``times`` (inside the fitted times; the end slope outside)."""
        tau = (
            np.clip(np.atleast_1d(np.asarray(times, dtype=float)), self.t_lo, self.t_hi) - self.t0
        ) / self.scale
        columns = []
        for coeffs in (self.coeffs_x, self.coeffs_z):
            d = np.polyval(np.polyder(coeffs), tau) if len(coeffs) > 1 else np.zeros_like(tau)
            columns.append(d / self.scale)
        return np.column_stack(columns)

    def evaluate(self, times) -> np.ndarray:
        times = np.atleast_1d(np.asarray(times, dtype=float))
        clipped = np.clip(times, self.t_lo, self.t_hi)
        tau = (clipped - self.t0) / self.scale
        dtau = (times - clipped) / self.scale
        columns = []
        for coeffs in (self.coeffs_x, self.coeffs_z):
            slope = np.polyval(np.polyder(coeffs), tau) if len(coeffs) > 1 else 0.0
            columns.append(np.polyval(coeffs, tau) + slope * dtau)
        return np.column_stack(columns)


def fit_correction_polynomials(times, corrections, degree: int) -> CorrectionPolynomials:
    """Least-squares fit of x_d(t) and z_d(t); the degree drops to (samples - 1) if needed."""
    times = np.asarray(times, dtype=float).reshape(-1)
    corrections = np.asarray(corrections, dtype=float).reshape(-1, 2)
    if len(times) == 0 or len(times) != len(corrections):
        raise ValueError("fit_correction_polynomials needs matching, non-empty samples")
    if degree < 0:
        raise ValueError(f"degree must be >= 0, got {degree}")
    deg = min(degree, len(times) - 1)
    t0 = float(times[0])
    scale = float(max(times[-1] - times[0], 1e-9))
    tau = (times - t0) / scale
    cx = (
        np.polyfit(tau, corrections[:, 0], deg) if deg > 0 else np.array([corrections[:, 0].mean()])
    )
    cz = (
        np.polyfit(tau, corrections[:, 1], deg) if deg > 0 else np.array([corrections[:, 1].mean()])
    )
    fitted = np.column_stack([np.polyval(cx, tau), np.polyval(cz, tau)])
    return CorrectionPolynomials(
        t0=t0,
        scale=scale,
        coeffs_x=cx,
        coeffs_z=cz,
        t_lo=float(times.min()),
        t_hi=float(times.max()),
        residual_max=float(np.max(np.abs(fitted - corrections))),
        sample_count=len(times),
    )


def fuse_corrections(
    new: CorrectionPolynomials,
    previous: CorrectionPolynomials,
    times: np.ndarray,
    weight: float,
    degree: int,
) -> CorrectionPolynomials:
    """``new`` averaged with ``previous`` over the horizon steps both were fitted on.

    At the steps of ``times`` inside new's fitted times, the corrections are
    weight · new + (1 - weight) · previous where ``previous`` was fitted too (else new's),
    then fitted again with ``degree``. weight 1 (or no common step) returns ``new``.
    """
    if weight >= 1.0:
        return new
    steps = times[(times >= new.t_lo - 1e-9) & (times <= new.t_hi + 1e-9)]
    both = (steps >= previous.t_lo - 1e-9) & (steps <= previous.t_hi + 1e-9)
    if not np.any(both):
        return new
    values = new.evaluate(steps)
    values[both] = weight * values[both] + (1.0 - weight) * previous.evaluate(steps[both])
    return fit_correction_polynomials(steps, values, degree)


def oblique_nominal_lines(
    nominal: list[np.ndarray], guide_x: float, heading_slope: float
) -> list[np.ndarray]:
    """Nominal line points where the reference plane cuts the workpiece obliquely.

    The paper neglects rotations between the nominal and the real workpiece (§4). Where
    the line runs at a slope dx_d/ds to the reference path, the plane y_R = 0 cuts the
    workpiece obliquely, and the lines' lateral distances from its guide grow by
    sqrt(1 + slope²): a 35 mm tube at a slope of 0.17 looks 0.5 mm wider, which two-line
    mode (eq. 11, 13) reads as several millimetres of height.
    """
    k = float(np.sqrt(1.0 + heading_slope**2))
    return [np.array([guide_x + (p[0] - guide_x) * k, 0.0, p[2]]) for p in nominal]


def silhouette_nominal_lines(
    p_RG,
    radius: float,
    sides,
    p_RC,
    slope_x: float = 0.0,
    slope_z: float = 0.0,
    axis_offset=(0.0, 0.0),
) -> list[np.ndarray]:
    """Nominal line points of a tube's boundaries for the cut y_R = 0 at the line's slope.

    An extension of the paper's rigid nominal points (§4, eq. 9 and 12), which hold for a
    tube along y_R seen from the nominal camera. Here the tube's axis runs through the
    nominal guide point ``p_RG`` along (slope_x, 1, slope_z) (dx_d/ds, dz_d/ds: lateral and
    vertical slope against the reference path); each boundary is the silhouette generator
    seen from the camera at ``p_RC`` (the camera pose of the solve, X_RC), the tangency
    line of a plane through the camera (as systems.workpiece). The view is that of the
    axis displaced by ``axis_offset`` (x_d, z_d: the estimated correction), the points are
    those of the undisplaced tube: where its generators cross y_R = 0, so that eq. (11)
    and (13) give the displacement. ``sides``: +1 for a boundary on the +x_R side of the
    axis, -1 for the other. With zero slopes and offset and the nominal camera this is the
    workpiece's nominal silhouette.
    """
    p_RG = np.array([float(p_RG[0]), 0.0, float(p_RG[-1])])
    t = np.array([slope_x, 1.0, slope_z], dtype=float)
    t /= np.linalg.norm(t)
    w = np.asarray(p_RC, dtype=float) - (
        p_RG + np.array([float(axis_offset[0]), 0.0, float(axis_offset[1])])
    )
    w -= (w @ t) * t
    d = float(np.linalg.norm(w))
    if not d > radius:
        raise ValueError(f"the camera ({d:.4g} m from the axis) is inside the tube (r {radius})")
    w_hat = w / d
    n = np.cross(t, w_hat)
    rho = radius / d
    out = []
    for side in sides:
        sign = float(np.sign(side)) * (1.0 if n[0] >= 0.0 else -1.0)
        p = p_RG + radius * (rho * w_hat + sign * np.sqrt(1.0 - rho**2) * n)
        q = p - (p[1] / t[1]) * t
        q[1] = 0.0
        out.append(q)
    return out


def horizon_sample_indices(n_d: int, samples: int) -> np.ndarray:
    """Which of the n_d + 1 horizon steps are solved: evenly spread, both ends included."""
    samples = max(1, min(samples, n_d + 1))
    if samples == 1:
        return np.array([0])
    return np.unique(np.round(np.linspace(0, n_d, samples)).astype(int))
