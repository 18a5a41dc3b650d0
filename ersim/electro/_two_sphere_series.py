"""Twin-multipole solution for two equal dielectric spheres in a uniform field (private to two_sphere.py).

Geometry (lengths in units of the radius a): sphere 1 centred at the origin, sphere 2 at s e_z, s = r/a >= 2.
Field E_0 along e_z (azimuthal order m = 0) or along e_x (m = 1). With the charge-free exterior expansion

    phi = phi_0 + sum_{n>=1} A_n r_1^-(n+1) P_n^m(cos th_1) e^{i m ph}
                + sum_{n>=1} B_n r_2^-(n+1) P_n^m(cos th_2) e^{i m ph},

the mirror symmetry z -> s - z of the pair gives B_n = (-1)^(n+1) A_n for both m (the induced potential is
odd under the mirror for m = 0, even for m = 1, and P_n^m(-x) = (-1)^(n+m) P_n^m(x); twin-multipole method of
Jeffrey 1973, Proc. R. Soc. A 335, 355). The axial addition theorem for irregular solid harmonics,

    r_2^-(n+1) P_n^m(cos th_2) = sum_{k>=m} (-1)^(n+m) (n+k)! / ((n-m)! (k+m)!) r_1^k / s^(n+k+1) P_k^m(cos th_1),

re-expands sphere 2's multipoles about centre 1 (checked by the boundary-condition test, which evaluates
sphere 2's multipoles directly). Continuity of phi and of eps dphi/dr on r_1 = 1 then give,
order by order (eps = eps_p / eps_fluid),

    A_k + alpha_k sum_n (-1)^(m+1) (n+k)! / ((n-m)! (k+m)!) s^-(n+k+1) A_n = alpha_k delta_k1 (-g),
    alpha_k = (eps - 1) k / ((eps + 1) k + 1),

with g the coefficient of the applied potential g r P_1^m; alpha_1 = beta. The isolated sphere has
A_1 = -beta g, so the dipole in units of the isolated-sphere dipole is p = A_1 / (-beta g).

Scaling the unknowns by w_k = sqrt((k+m)!/(k-m)!) makes the system symmetric:
(D_alpha^-1 + S) y = w_1 e_1 with S_kn = (-1)^(m+1) (n+k)! / sqrt((n+m)!(n-m)!(k+m)!(k-m)!) s^-(n+k+1),
A_n = y_n / w_n, so p = y_1 / (w_1 beta) for g = -1; it is solved by a symmetric-indefinite LAPACK
factorisation (dsytrf), built from log-factorials so that no binomial overflows. Differentiating the system
in s gives (D_alpha^-1 + S) y' = -S' y with S'_kn = -(n+k+1) S_kn / s, solved with the same factors.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt
from scipy.linalg import lapack

from ._two_sphere_kernels import twin_multipole_matrix
from .dielectric import beta_from_eps_ratio


def _log_factorials(n_max: int) -> np.ndarray:
    """log(j!) for j = 0 ... n_max."""
    return np.concatenate(([0.0], np.cumsum(np.log(np.arange(1.0, n_max + 1.0)))))


def alpha_coefficients(eps_ratio: float, n_terms: int) -> np.ndarray:
    """alpha_k = (eps - 1) k / ((eps + 1) k + 1), k = 1 ... n_terms (alpha_1 = beta)."""
    k = np.arange(1.0, n_terms + 1.0)
    return (eps_ratio - 1.0) * k / ((eps_ratio + 1.0) * k + 1.0)


def order_weights(m: int, n_terms: int) -> np.ndarray:
    """w_k = sqrt((k+m)! / (k-m)!), the symmetrising scale of the unknowns."""
    lf = _log_factorials(n_terms + m)
    k = np.arange(1, n_terms + 1)
    return np.exp(0.5 * (lf[k + m] - lf[k - m]))


def _system(s: float, eps_ratio: float, m: int, n_terms: int) -> np.ndarray:
    """The symmetric matrix D_alpha^-1 + S (module docstring), (n_terms, n_terms)."""
    matrix = np.empty((n_terms, n_terms))
    inv_alpha = 1.0 / alpha_coefficients(eps_ratio, n_terms)
    twin_multipole_matrix(float(s), m, inv_alpha, _log_factorials(2 * n_terms + 1), matrix)
    return matrix


def _ds_product(matrix: np.ndarray, s: float, eps_ratio: float, y: np.ndarray) -> np.ndarray:
    """S' y with S'_kn = -(n+k+1) S_kn / s, from S = matrix - D_alpha^-1 without forming S'."""
    order = np.arange(1.0, y.size + 1.0)
    inv_alpha = 1.0 / alpha_coefficients(eps_ratio, y.size)
    s_y = matrix @ y - inv_alpha * y
    s_ny = matrix @ (order * y) - inv_alpha * order * y
    return -((order + 1.0) * s_y + s_ny) / s


def _factorise(matrix: np.ndarray, s: float, m: int) -> Callable[[np.ndarray], np.ndarray]:
    """Symmetric-indefinite (Bunch-Kaufman) factors of matrix, as a function applying its inverse."""
    factors, pivots, info = lapack.dsytrf(matrix, lower=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"twin-multipole system singular (s = {s}, m = {m}, info = {info})")
    return lambda rhs: lapack.dsytrs(factors, pivots, rhs, lower=1)[0]


def _rhs(m: int, n_terms: int) -> np.ndarray:
    """Right-hand side w_1 e_1 of the symmetrised system (unit applied field, g = -1)."""
    rhs = np.zeros(n_terms)
    rhs[0] = order_weights(m, 1)[0]
    return rhs


def multipole_coefficients(s: float, eps_ratio: float, m: int, n_terms: int) -> tuple[np.ndarray, np.ndarray]:
    """Exterior coefficients A_n (n = 1 ... n_terms) of sphere 1 and dA_n/ds, for g = -1 (unit applied field).

    Returns (A, dA_ds), each of shape (n_terms,); B_n = (-1)^(n+1) A_n for sphere 2.
    """
    matrix = _system(s, eps_ratio, m, n_terms)
    solve = _factorise(matrix, s, m)
    y = solve(_rhs(m, n_terms))
    dy = solve(-_ds_product(matrix, s, eps_ratio, y))
    weights = order_weights(m, n_terms)
    return y / weights, dy / weights


def dipole_series(s: float, eps_ratio: float, m: int, n_terms: int) -> tuple[float, float]:
    """Dipole p of each sphere (units of the isolated dipole) and dp/ds with n_terms multipoles."""
    coeff, dcoeff = multipole_coefficients(s, eps_ratio, m, n_terms)
    beta = beta_from_eps_ratio(eps_ratio)
    return coeff[0] / beta, dcoeff[0] / beta


#: Truncation rule: accept L' = ceil(1.5 L) when |p(L') - p(L)| <= P_TOL and
#: |p'(L') - p'(L)| <= DP_TOL max(1, |p'(L')|).
P_TOL = 1e-11
DP_TOL = 1e-8
GROWTH = 1.5
N_TERMS_MIN = 8
N_TERMS_MAX = 6000


def converged_dipole(s: float, eps_ratio: float, m: int, n_start: int = N_TERMS_MIN) -> tuple[float, float, int]:
    """Dipole and dp/ds converged by the truncation rule above; returns (p, dp_ds, n_terms used).

    Raises RuntimeError when N_TERMS_MAX multipoles do not meet the rule.
    """
    n_terms = max(int(n_start), N_TERMS_MIN)
    p_prev, dp_prev = dipole_series(s, eps_ratio, m, n_terms)
    while True:
        n_next = int(np.ceil(GROWTH * n_terms))
        if n_next > N_TERMS_MAX:
            raise RuntimeError(
                f"twin-multipole series not converged with {N_TERMS_MAX} terms (s = {s}, eps_ratio = {eps_ratio})"
            )
        p, dp = dipole_series(s, eps_ratio, m, n_next)
        if abs(p - p_prev) <= P_TOL and abs(dp - dp_prev) <= DP_TOL * max(1.0, abs(dp)):
            return p, dp, n_next
        n_terms, p_prev, dp_prev = n_next, p, dp


#: Preconditioned sweep: GMRES relative residual, and the iteration count beyond which the preconditioner
#: (the factorised system of an earlier node) is renewed.
SWEEP_RTOL = 1e-15
SWEEP_MAX_ITERATIONS = 25


def dipole_series_sweep(
    s_values: npt.ArrayLike, eps_ratio: float, m: int, n_terms: int
) -> tuple[np.ndarray, np.ndarray]:
    """Dipole p and dp/ds at each of the close separations s_values (ascending), all with n_terms multipoles.

    Near contact the systems of neighbouring separations differ little, so each is solved by GMRES
    preconditioned with the factorised system of an earlier separation, which is renewed (factorised at the
    current separation) whenever GMRES needs more than SWEEP_MAX_ITERATIONS iterations or does not reach a
    relative residual of 10 SWEEP_RTOL. Same results as dipole_series to rounding, at O(L^2) instead of O(L^3)
    per separation. Returns (p, dp_ds), arrays shaped like s_values.
    """
    s_values = np.asarray(s_values, dtype=np.float64)
    beta = beta_from_eps_ratio(eps_ratio)
    rhs = _rhs(m, n_terms)
    p = np.empty(s_values.shape)
    dp = np.empty(s_values.shape)
    preconditioner = None
    for i, s in enumerate(s_values):
        matrix = _system(float(s), eps_ratio, m, n_terms)
        y = dy = None
        if preconditioner is not None:
            y = _preconditioned_gmres(matrix, rhs, preconditioner)
            if y is not None:
                dy = _preconditioned_gmres(matrix, -_ds_product(matrix, float(s), eps_ratio, y), preconditioner)
        if y is None or dy is None:
            preconditioner = _factorise(matrix, float(s), m)
            y = preconditioner(rhs)
            dy = preconditioner(-_ds_product(matrix, float(s), eps_ratio, y))
        weight = rhs[0]
        p[i] = y[0] / weight / beta
        dp[i] = dy[0] / weight / beta
    return p, dp


def _preconditioned_gmres(
    matrix: np.ndarray, rhs: np.ndarray, preconditioner: Callable[[np.ndarray], np.ndarray]
) -> np.ndarray | None:
    """Solution of matrix x = rhs by right-preconditioned GMRES (no restart), or None if it needs more than
    SWEEP_MAX_ITERATIONS iterations to reach the relative residual SWEEP_RTOL."""
    n = rhs.size
    basis = np.zeros((n, SWEEP_MAX_ITERATIONS + 1))
    hessenberg = np.zeros((SWEEP_MAX_ITERATIONS + 1, SWEEP_MAX_ITERATIONS))
    norm_rhs = np.linalg.norm(rhs)
    basis[:, 0] = rhs / norm_rhs
    for j in range(SWEEP_MAX_ITERATIONS):
        w = matrix @ preconditioner(basis[:, j])
        for _ in range(2):  # Gram-Schmidt, repeated once for orthogonality to rounding
            h = basis[:, : j + 1].T @ w
            w -= basis[:, : j + 1] @ h
            hessenberg[: j + 1, j] += h
        hessenberg[j + 1, j] = np.linalg.norm(w)
        e1 = np.zeros(j + 2)
        e1[0] = norm_rhs
        coeffs = np.linalg.lstsq(hessenberg[: j + 2, : j + 1], e1, rcond=None)[0]
        residual = np.linalg.norm(hessenberg[: j + 2, : j + 1] @ coeffs - e1)
        if residual <= SWEEP_RTOL * norm_rhs or hessenberg[j + 1, j] == 0.0:
            x = preconditioner(basis[:, : j + 1] @ coeffs)
            if np.linalg.norm(matrix @ x - rhs) <= 10.0 * SWEEP_RTOL * norm_rhs:
                return x
            return None
        basis[:, j + 1] = w / hessenberg[j + 1, j]
    return None
