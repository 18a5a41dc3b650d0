"""Exact dipole response of two equal dielectric spheres in a uniform field, and the pair force functions.

Convention (used by ersim.electro.evaluate):
two charge-free spheres of radius a and permittivity eps_p in a fluid of permittivity eps, centres a
distance r = s a apart (s >= 2; s = 2 is contact), in a uniform applied field E. By linearity and symmetry
each sphere carries the same total dipole

    P = 4 pi eps a^3 beta E [p_par(s) (e.d) d + p_perp(s) (e - (e.d) d)],   beta = (eps_p - eps)/(eps_p + 2 eps),

with e = E/|E| and d the unit vector along the line of centres. p_par, p_perp are in units of the isolated
sphere's dipole 4 pi eps a^3 beta E (both -> 1 as s -> infinity). "Exact" means the full twin-multipole
solution of Laplace's equation (Jeffrey 1973, Proc. R. Soc. A 335, 355; method in _two_sphere_series.py);
"far field" means two point dipoles with mutual induction, p_par = 1/(1 - 2b), p_perp = 1/(1 + b),
b = beta / s^3 (each point dipole sees E plus the other's dipole field).

Energy and force: at fixed field the pair energy is W = -1/2 sum P.E (paper Eq. 16), i.e.

    W = -(p_par cos^2 th + p_perp sin^2 th)   in units of 4 pi eps a^3 beta E^2,   cos th = e.d,

and the force on sphere 1, with d pointing from sphere 1 to sphere 2, is F_1 = +grad_(x_2 - x_1) W. In the
force unit 12 pi eps a^2 (beta E)^2 (a factor 1/(3 beta) from the energy unit per length a) this is paper
Eq. 34,

    F_1 = (a/r)^4 [(2 f_par cos^2 th - f_perp sin^2 th) e_r + f_r sin 2th e_th],   e_r = d,

    f_par = -s^4 (dp_par/ds) / (6 beta),  f_perp = s^4 (dp_perp/ds) / (3 beta),  f_r = s^3 (p_par - p_perp) / (3 beta),

so that point dipoles (p_par = 1 + 2b, p_perp = 1 - b) give f = 1: aligned spheres attract, side-by-side
spheres repel, and the torque turns the line of centres towards the field. The far-field closed forms are
f_par = 1/(1-2b)^2, f_perp = 1/(1+b)^2, f_r = 1/((1-2b)(1+b)).

Truncation rule (_two_sphere_series.converged_dipole): the number of multipoles L grows by x1.5 from 8 until
p changes by <= 1e-11 and dp/ds by <= 1e-8 max(1, |dp/ds|). The series converges faster than geometrically in L
(roughly exp(-c sqrt(L)) at contact), so the error left is far below those tolerances: against a solve with 2L
multipoles it is <= 1e-14 in p and <= 1e-11 (relative) in dp/ds at s = 2, 2.01, 2.2 for eps_p/eps = 2 ... 40.
L at contact (field parallel): 93 (eps 2), 140 (eps 4), 473 (eps 10), 1598 (eps 40); at
s = 2.01: 62 ... 210; for s >= 2.2 and for the perpendicular field L <= 41 (for eps_p/eps < 1 the roles of
the two orientations swap).
benchmarks/two_sphere_convergence.py prints the full study.

Table: the exact response is tabulated once per eps ratio (cached as .npz under ersim._cache.cache_dir())
as its excess over the far field, Delta p = p - p_far, with the exact d(Delta p)/ds (from the differentiated
linear system) at nodes uniform in u = log(s - 2 + delta), delta = grid_offset(eps_ratio) <= 1e-3, step
U_STEP, from contact to s = S_MAX. Each interval is interpolated by the cubic Hermite polynomial in s next to
contact (within 2 delta, where p is smooth in s) and in u beyond (where the excess varies on the scale of the
gap); the interpolant is C^1 and its returned derivative is the exact derivative of the returned value.
Beyond the last node (s >= S_MAX) the excess is below 1e-13 and the far field is returned.
Interpolation error against the direct series (random s from contact to 60): |p| <= 1e-9; dp/ds relative to
max(1, |dp/ds|) <= 5e-8 (eps 2, 1/4, 1/10), <= 3e-7 (eps 4, 10, 40), largest at gaps 0.1 ... 1; within 1e-3
of contact below 1e-8 for eps <= 10 and 2e-7 at eps 40.
Build time from an empty cache, one core, measured on the shared 2-core machine at load average ~4: 0.4 s
(eps 4), 0.5 s (eps 10), 4.9 s (eps 40), 2.6 s (eps 1/40); benchmarks/two_sphere_convergence.py prints them.
"""

from __future__ import annotations

import contextlib
import math
import os
import tempfile
import threading
import warnings

import numpy as np

from .._cache import cache_dir
from . import _two_sphere_series as series
from ._two_sphere_kernels import far_field_response, lookup_response
from .ewald import beta_from_eps_ratio

try:  # single-threaded BLAS: the many small solves of a table build are slowed down by thread contention
    from threadpoolctl import threadpool_limits
except ImportError:  # pragma: no cover - optional
    threadpool_limits = None

#: Version of the cached table format and numerics; bump when either changes.
TABLE_VERSION = 4
#: Largest grid offset and the step in u = log(s - 2 + delta) (delta: grid_offset); largest tabulated separation.
DELTA_MAX = 1e-3
U_STEP = 0.05
S_MAX = 62.0
#: Intervals ending within LINEAR_GAPS * delta of contact are interpolated in s, the others in u.
LINEAR_GAPS = 2.0
#: Contact truncation above which the nodes next to contact are solved by the preconditioned sweep.
SWEEP_MIN_TERMS = 200
#: Permittivity ratios for which the exact near field is available: the multipoles needed at contact grow
#: about linearly with the contrast max(eps_ratio, 1/eps_ratio) (1598 at 40, 2397 at 50, 3596 at 100) and the
#: table build time about as its cube, so the range stops at a contrast of 40.
EPS_RATIO_MIN = 1.0 / 40.0
EPS_RATIO_MAX = 40.0
#: Separations this far inside contact (rounding of |x_a - x_b|) are treated as contact.
CONTACT_SLACK = 1e-9

_TABLES: dict[float, _DipoleTable] = {}
_TABLES_LOCK = threading.Lock()


def _validate_eps_ratio(eps_ratio, exact: bool) -> float:
    """Return eps_ratio as float; ValueError for non-finite, non-positive, unit or (exact) out-of-range values."""
    beta_from_eps_ratio(eps_ratio)  # the checks shared with the far field
    value = float(eps_ratio)
    if exact and not EPS_RATIO_MIN <= value <= EPS_RATIO_MAX:
        raise ValueError(
            f"exact two-sphere near field available for {EPS_RATIO_MIN} <= eps_ratio <= {EPS_RATIO_MAX}, "
            f"got {value}: beyond that the twin-multipole series needs too many multipoles near contact "
            f"(use near_field=False)"
        )
    return value


def _validate_separation(s) -> np.ndarray:
    """Return s as a float64 array (contact rounding clipped to 2); ValueError for NaN or overlap (s < 2)."""
    arr = np.asarray(s, dtype=np.float64)
    if not np.isfinite(arr).all():
        raise ValueError("separations s = r/a must be finite")
    if (arr < 2.0 - CONTACT_SLACK).any():
        raise ValueError(f"separations s = r/a must be >= 2 (spheres overlap), got min {arr.min():.12g}")
    return np.maximum(arr, 2.0)


def _blas_single_thread():
    """Context limiting BLAS to one thread when threadpoolctl is available."""
    if threadpool_limits is None:
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def grid_offset(eps_ratio: float) -> float:
    """Offset delta of the table variable u = log(s - 2 + delta): DELTA_MAX, reduced as 10 / max(eps, 1/eps)
    beyond a contrast of 10, because the near-contact structure of p(s) narrows as the contrast grows."""
    contrast = max(eps_ratio, 1.0 / eps_ratio)
    return DELTA_MAX * min(1.0, 10.0 / contrast)


class _DipoleTable:
    """Tabulated excess of the exact pair response over the far field for one eps ratio (module docstring)."""

    def __init__(self, eps_ratio: float, nodes: np.ndarray, n_terms: np.ndarray):
        self.eps_ratio = eps_ratio
        self.beta = series.beta_of(eps_ratio)
        self.delta = grid_offset(eps_ratio)
        self.u_first = math.log(self.delta)
        self.nodes = np.ascontiguousarray(nodes)
        self.n_terms = n_terms
        self.s_nodes = self.grid(self.delta)
        self.s_end = float(self.s_nodes[-1])
        self.n_linear = int(np.count_nonzero(self.s_nodes[1:] - 2.0 <= LINEAR_GAPS * self.delta))

    @staticmethod
    def grid(delta: float) -> np.ndarray:
        """Separations s_i of the nodes, uniform in u = log(s - 2 + delta), from contact to >= S_MAX."""
        u_first = math.log(delta)
        n_nodes = math.ceil((math.log(S_MAX - 2.0 + delta) - u_first) / U_STEP) + 1
        u = u_first + U_STEP * np.arange(n_nodes)
        return np.maximum(2.0 + np.exp(u) - delta, 2.0)

    @classmethod
    def build(cls, eps_ratio: float) -> _DipoleTable:
        """Solve the twin-multipole series at every node.

        Far to near, each node by the truncation rule (starting from the previous node's L), until the rule
        needs more than half the L_c of contact (when L_c > SWEEP_MIN_TERMS); the remaining nodes, the expensive
        ones next to contact, are all solved with L_c multipoles by the preconditioned sweep
        (_two_sphere_series.dipole_series_sweep). L_c suffices there: the series converges faster with the gap.
        """
        beta = series.beta_of(eps_ratio)
        delta = grid_offset(eps_ratio)
        s_nodes = cls.grid(delta)
        values = np.empty((s_nodes.size, 2))
        slopes = np.empty((s_nodes.size, 2))
        n_terms = np.empty((s_nodes.size, 2), dtype=np.int64)
        with _blas_single_thread():
            for m in (0, 1):
                n_contact = series.converged_dipole(2.0, eps_ratio, m)[2]
                start = series.N_TERMS_MIN
                i = s_nodes.size - 1
                while i >= 0:
                    p, dp, used = series.converged_dipole(float(s_nodes[i]), eps_ratio, m, n_start=start)
                    if n_contact > SWEEP_MIN_TERMS and 2 * used > n_contact:
                        break
                    values[i, m], slopes[i, m], n_terms[i, m] = p, dp, used
                    start = int(used / series.GROWTH)
                    i -= 1
                if i >= 0:
                    n_sweep = max(n_contact, used)
                    values[: i + 1, m], slopes[: i + 1, m] = series.dipole_series_sweep(
                        s_nodes[: i + 1], eps_ratio, m, n_sweep
                    )
                    n_terms[: i + 1, m] = n_sweep
        far = np.array([far_field_response(float(s), beta) for s in s_nodes])
        nodes = np.empty((s_nodes.size, 4))
        for m in (0, 1):
            nodes[:, 2 * m] = values[:, m] - far[:, m]
            nodes[:, 2 * m + 1] = slopes[:, m] - far[:, 2 + m]
        return cls(eps_ratio, nodes, n_terms)

    def __call__(self, s: np.ndarray) -> np.ndarray:
        """(len(s), 4) array of p_par, p_perp, dp_par/ds, dp_perp/ds for a flat float64 array s."""
        out = np.empty((s.shape[0], 4))
        lookup_response(s, self.beta, self.u_first, U_STEP, self.delta, self.n_linear, self.s_nodes, self.nodes, out)
        return out

    # -- cache -----------------------------------------------------------------------------------
    @staticmethod
    def path(eps_ratio: float):
        """Cache file of the table for eps_ratio (keyed by TABLE_VERSION and the exact eps_ratio)."""
        return cache_dir() / f"two_sphere_dipole_v{TABLE_VERSION}_eps{eps_ratio:.17g}.npz"

    def save(self) -> None:
        """Write atomically (temporary file + rename), so that concurrent processes never read half a file."""
        target = self.path(self.eps_ratio)
        fd, tmp = tempfile.mkstemp(dir=target.parent, suffix=".npz.tmp")
        os.close(fd)
        try:
            with open(tmp, "wb") as handle:
                np.savez(handle, nodes=self.nodes, n_terms=self.n_terms, meta=self._meta())
            os.replace(tmp, target)
        finally:
            if os.path.exists(tmp):
                os.remove(tmp)

    def _meta(self) -> np.ndarray:
        """Parameters a cached table must match to be reused."""
        return np.array([TABLE_VERSION, self.eps_ratio, self.delta, U_STEP, S_MAX, series.P_TOL, series.DP_TOL])

    @classmethod
    def load(cls, eps_ratio: float) -> _DipoleTable | None:
        """The cached table, or None if absent, unreadable or built with other parameters."""
        try:
            with np.load(cls.path(eps_ratio)) as data:
                table = cls(eps_ratio, data["nodes"], data["n_terms"])
                meta = data["meta"]
        except (OSError, KeyError, ValueError):
            return None
        if meta.shape != table._meta().shape or not np.array_equal(meta, table._meta()):
            return None
        if table.nodes.shape != (cls.grid(table.delta).size, 4):
            return None
        return table


def _table(eps_ratio: float) -> _DipoleTable:
    """The table for eps_ratio: from memory, else from the on-disk cache, else built and cached."""
    table = _TABLES.get(eps_ratio)
    if table is None:
        with _TABLES_LOCK:
            table = _TABLES.get(eps_ratio)
            if table is None:
                table = _DipoleTable.load(eps_ratio)
                if table is None:
                    table = _DipoleTable.build(eps_ratio)
                    try:
                        table.save()
                    except OSError as error:  # a read-only cache costs a rebuild per process, nothing else
                        warnings.warn(f"two-sphere table not cached ({error})", RuntimeWarning, stacklevel=3)
                _TABLES[eps_ratio] = table
    return table


def pair_dipole_response(s, eps_ratio):
    """Exact dipole of each sphere of an equal pair, field parallel / perpendicular to the line of centres.

    From the cached, interpolated twin-multipole table (module docstring; Jeffrey 1973). Units: the isolated
    sphere's dipole 4 pi eps a^3 beta E.

    Args:
        s: separations r/a >= 2 (contact allowed), any shape.
        eps_ratio: eps_p / eps, in [EPS_RATIO_MIN, EPS_RATIO_MAX], != 1.

    Returns:
        (p_par, p_perp, dp_par_ds, dp_perp_ds), arrays shaped like s.
    """
    eps_value = _validate_eps_ratio(eps_ratio, exact=True)
    arr = _validate_separation(s)
    out = _table(eps_value)(np.ascontiguousarray(arr.ravel()))
    return tuple(out[:, c].reshape(arr.shape) for c in range(4))


def pair_dipole_response_far_field(s, eps_ratio):
    """Far-field pair response: two point dipoles with mutual induction.

    Each point dipole P = 4 pi eps a^3 beta (E + field of the other), which for the two orientations gives
    p_par = 1/(1 - 2b), p_perp = 1/(1 + b), b = beta / s^3 (derivation: module docstring).

    Args:
        s: separations r/a >= 2, any shape.
        eps_ratio: eps_p / eps > 0, != 1.

    Returns:
        (p_par, p_perp, dp_par_ds, dp_perp_ds), arrays shaped like s, units of 4 pi eps a^3 beta E.
    """
    beta = series.beta_of(_validate_eps_ratio(eps_ratio, exact=False))
    arr = _validate_separation(s)
    b = beta / arr**3
    db_ds = -3.0 * b / arr
    p_par = 1.0 / (1.0 - 2.0 * b)
    p_perp = 1.0 / (1.0 + b)
    return p_par, p_perp, 2.0 * db_ds * p_par**2, -db_ds * p_perp**2


def pair_dipole_response_series(s: float, eps_ratio: float):
    """Exact pair response at one separation directly from the converged twin-multipole series (no table).

    Truncation rule (_two_sphere_series.converged_dipole): the number of multipoles grows by 1.5 until
    p changes by <= P_TOL and dp/ds by <= DP_TOL max(1, |dp/ds|).

    Returns:
        (p_par, p_perp, dp_par_ds, dp_perp_ds, n_terms_par, n_terms_perp).
    """
    eps_value = _validate_eps_ratio(eps_ratio, exact=True)
    s_value = float(_validate_separation(float(s)))
    with _blas_single_thread():
        p_par, dp_par, n_par = series.converged_dipole(s_value, eps_value, 0)
        p_perp, dp_perp, n_perp = series.converged_dipole(s_value, eps_value, 1)
    return p_par, p_perp, dp_par, dp_perp, n_par, n_perp


def force_functions_from_response(s, eps_ratio, p_par, p_perp, dp_par_ds, dp_perp_ds):
    """Paper Eq. 34 force functions from a pair response: f_par = -s^4 p_par'/(6 beta),
    f_perp = s^4 p_perp'/(3 beta), f_r = s^3 (p_par - p_perp)/(3 beta) (derivation: module docstring)."""
    beta = series.beta_of(float(eps_ratio))
    s = np.asarray(s, dtype=np.float64)
    f_par = -(s**4) * dp_par_ds / (6.0 * beta)
    f_perp = s**4 * dp_perp_ds / (3.0 * beta)
    f_r = s**3 * (p_par - p_perp) / (3.0 * beta)
    return f_par, f_perp, f_r


def two_sphere_force_functions(r_over_a, eps_ratio, near_field=True):
    """Two-sphere electrostatic force functions (f_par, f_perp, f_r) of paper Eq. 34.

    F = 12 pi eps a^2 (beta E)^2 (a/r)^4 [(2 f_par cos^2 th - f_perp sin^2 th) e_r + f_r sin 2th e_th]
    (force on the sphere from which e_r points to the other; point dipoles give f = 1).

    Args:
        r_over_a: centre separations r/a >= 2, any shape.
        eps_ratio: eps_p / eps.
        near_field: True for the exact two-sphere solution (paper Table I, columns K/NF); False for point
            dipoles with mutual induction (column FF): f_par = 1/(1-2b)^2, f_perp = 1/(1+b)^2,
            f_r = 1/((1-2b)(1+b)), b = beta (a/r)^3.

    Returns:
        (f_par, f_perp, f_r), arrays shaped like r_over_a.
    """
    response = pair_dipole_response if near_field else pair_dipole_response_far_field
    p_par, p_perp, dp_par, dp_perp = response(r_over_a, eps_ratio)
    s = _validate_separation(r_over_a)
    return force_functions_from_response(s, eps_ratio, p_par, p_perp, dp_par, dp_perp)
