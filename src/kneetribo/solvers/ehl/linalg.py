"""Linear algebra of the Newton and chord iterations: LU factorisations (LAPACK), the JFO
Jacobian as its structured parts, and the Schur-complement solve through the film content with
Woodbury updates of changed complementarity rows (docs/solver.md).
"""

from __future__ import annotations

import dataclasses
import importlib.util
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.linalg import LinAlgWarning
from scipy.linalg.lapack import dgetrf as _getrf
from scipy.linalg.lapack import dgetrs as _getrs

#: JFO Schur: threshold pivoting of Q against theta (docs/solver.md, "Tuning constants").
JFO_SCHUR_PIVOT_THRESHOLD = 0.1

#: JFO Schur: diagonals of the theta block (+-2 kept, zero) (docs/solver.md, "Tuning constants").
JFO_SCHUR_THETA_OFFSETS = (-2, -1, 0, 1, 2)

#: JFO chord: weak asperity couplings left out of the factors (docs/solver.md, "Tuning constants").
JFO_COUPLING_DROP_FRACTION = 1e-2


@dataclass(frozen=True)
class JfoJacobian:
    """The JFO Jacobian (2N+1, unknowns ``(Q, theta, H0)``) as the parts of its structure.

    What :meth:`Factorisation.factorise_jfo` uses, without the dense (2N+1)² matrix
    (:meth:`full` assembles it, :meth:`from_full` takes it apart again, to the bit).

    Attributes
    ----------
    top : numpy.ndarray
        (N+1)×(N+1): the N Reynolds rows and the load row on ``(Q, H0)`` (laid out as the
        penalty's Jacobian).
    theta : dict[int, numpy.ndarray]
        The Reynolds rows' banded theta block ``T[i, i + o] = theta[o][i]`` (the nonzero
        bands of :data:`JFO_SCHUR_THETA_OFFSETS`; entries pointing outside the grid 0).
    pivot_q, pivot_theta : numpy.ndarray
        The complementarity rows' diagonals on ``Q`` (``a``) and on ``theta`` (``d``).
    asperity_slope : numpy.ndarray
        ``g = phi_P P_a'``: row ``N + i`` is ``-g_i K_ij`` off the diagonal on ``Q`` and
        ``-g_i`` on ``H0``.
    kernel : numpy.ndarray
        ``K`` (the discretisation's, not a copy).
    """

    top: np.ndarray
    theta: dict[int, np.ndarray]
    pivot_q: np.ndarray
    pivot_theta: np.ndarray
    asperity_slope: np.ndarray
    kernel: np.ndarray

    def full(self) -> np.ndarray:
        """The dense (2N+1)×(2N+1) Jacobian."""
        top, n = self.top, self.top.shape[0] - 1
        size = 2 * n + 1
        jac = np.zeros((size, size))
        jac[:n, :n] = top[:n, :n]
        jac[:n, -1] = top[:n, -1]
        jac[-1, :n] = top[-1, :n]
        jac[-1, -1] = top[-1, -1]
        flat = jac.reshape(-1)
        for o, band in self.theta.items():  # the block's entries (i, n + i + o)
            lo, hi = max(0, -o), n - max(0, o)
            flat[lo * (size + 1) + n + o :: size + 1][: hi - lo] += band[lo:hi]
        idx = np.arange(n)
        np.multiply(-self.asperity_slope[:, None], self.kernel, out=jac[n : 2 * n, :n])
        jac[n + idx, idx] = self.pivot_q
        jac[n + idx, n + idx] = self.pivot_theta
        jac[n : 2 * n, -1] = -self.asperity_slope
        return jac

    @classmethod
    def from_full(cls, jac: np.ndarray, kernel: np.ndarray) -> JfoJacobian:
        """The parts of a dense JFO Jacobian (:meth:`full`'s inverse)."""
        n = (jac.shape[0] - 1) // 2
        top = np.empty((n + 1, n + 1))
        top[:n, :n] = jac[:n, :n]
        top[:n, n] = jac[:n, -1]
        top[n, :n] = jac[-1, :n]
        top[n, n] = jac[-1, -1]
        theta = {}
        for o in JFO_SCHUR_THETA_OFFSETS:
            band = np.zeros(n)
            lo, hi = max(0, -o), n - max(0, o)
            band[lo:hi] = np.diagonal(jac[:n, n : 2 * n], o)
            if np.any(band):
                theta[o] = band
        idx = np.arange(n)
        return cls(
            top=top,
            theta=theta,
            pivot_q=jac[n + idx, idx],
            pivot_theta=jac[n + idx, n + idx],
            asperity_slope=-jac[n : 2 * n, -1],
            kernel=kernel,
        )


def resolve_kernels(kind: str) -> str:
    """:attr:`SolverSettings.kernels` resolved: ``"auto"`` is ``"numba"`` where numba is
    installed, else ``"numpy"``."""
    if kind != "auto":
        return kind
    return "numba" if importlib.util.find_spec("numba") is not None else "numpy"


def kernel_module(kind: str):
    """The compiled kernels (:mod:`kneetribo.solvers.ehl.kernels`) for ``kind``, or None
    (``"numpy"``). Imported here, on the first run that uses them: numba stays out of the
    import of the package."""
    if resolve_kernels(kind) == "numpy":
        return None
    try:
        from kneetribo.solvers.ehl import kernels
    except ImportError as exc:
        raise ImportError(
            "SolverSettings(kernels='numba') needs numba: pip install 'kneetribo[fast]' "
            "(or kernels='numpy')"
        ) from exc
    return kernels


def schur_state(
    parts: JfoJacobian,
    cav: np.ndarray,
    g: np.ndarray,
    pivot: np.ndarray,
    y_diag: np.ndarray,
    c1: np.ndarray,
    fg: np.ndarray,
    k_c1,
    k_fg,
    c1_lu,
    y_c1,
    y_fg,
) -> dict:
    """:meth:`Factorisation.factorise_jfo`'s elimination as its solve uses it (the
    ``schur`` dict): ``g`` the factored asperity slopes, ``pivot`` D's diagonal."""
    n = cav.size
    d = parts.pivot_theta
    dense = g != 0.0
    idx = np.arange(n)
    kept_of = np.where(cav, n + idx, idx)  # the kept unknown of node i ...
    elim_of = np.where(cav, idx, n + idx)  # ... and the eliminated one
    # the solve stacks (kept (N+1) | eliminated (N)) and permutes it into the unknowns'
    # order with one take: order[j] is the stacked row of unknown j
    order = np.empty(2 * n + 1, dtype=np.intp)
    order[kept_of] = idx
    order[elim_of] = n + 1 + idx
    order[-1] = n
    # everything the solve uses that depends on the factors only, made here once (the
    # chord iteration solves several times per factorisation): the column vectors
    # ([:, None]) and the theta bands' slices
    return {
        "parts": parts,
        "cav": cav,
        "c1": c1,
        "fg": fg,
        "pivot_col": pivot[:, None],
        "c0_mask_col": (cav & ~dense).astype(float)[:, None],
        "full_mask_col": (~cav).astype(float)[:, None],
        "y_diag_col": y_diag[:, None],
        "g_c1_col": g[c1, None],
        "g_over_d_fg_col": (g[fg] / d[fg])[:, None],
        "k_c1": k_c1,
        "k_fg": k_fg,
        "c1_lu": c1_lu,
        "y_c1": y_c1,
        "y_fg": y_fg,
        # the Reynolds rows and the load row of the right-hand side
        "top_rows": np.append(idx, 2 * n),
        # the reduced right-hand side's theta bands: rows lo:hi, t's rows lo+o:hi+o
        "bands": [
            (max(0, -o), n - max(0, o), band[max(0, -o) : n - max(0, o), None], o)
            for o, band in parts.theta.items()
        ],
        "order": order,
    }


class Factorisation:
    """Row-equilibrated LU factors of a Jacobian, reused while the chord iteration contracts.

    The rows of the EHL Jacobian differ by many orders of magnitude (penalised cavitated
    nodes, thick-film far field, the load row); scaling each row by its largest entry before
    the partial-pivoting LU keeps the pivots meaningful.
    """

    def __init__(self, kernels=None) -> None:
        #: :mod:`ehl.kernels` (the JFO solve of one right-hand side compiled) or None
        self.kernels = kernels
        self.lu: tuple[np.ndarray, np.ndarray] | None = None
        self.row_scale: np.ndarray | None = None
        #: JFO Schur complement (:meth:`factorise_jfo`): the arrays of the elimination, or None
        self.schur: dict[str, np.ndarray] | None = None
        self._row_max: tuple[np.ndarray, np.ndarray] | None = None  # _kernel_row_max's

    def factorise(self, jac: np.ndarray) -> None:
        self.schur = None
        self._factorise(jac)

    def _factorise(self, jac: np.ndarray) -> None:
        self.row_scale = 1.0 / np.max(np.abs(jac), axis=1)
        # LAPACK getrf directly, as scipy.linalg.lu_factor calls it but without its argument
        # handling (~30 us a call here), on the scaled matrix made in Fortran order so that
        # getrf factors it in place instead of copying it: the same factors to the bit
        scaled = np.multiply(jac, self.row_scale[:, None], order="F")
        self._getrf_scaled(scaled)

    def _getrf_scaled(self, scaled: np.ndarray) -> None:
        """The LU of the row-scaled matrix (Fortran order, factored in place)."""
        lu, piv, info = _getrf(scaled, overwrite_a=True)
        if info < 0:
            raise ValueError(f"illegal value in {-info}th argument of internal getrf")
        if info > 0:  # as lu_factor: a warning (the solve then gives a non-finite correction)
            warnings.warn(
                f"Diagonal number {info} is exactly zero. Singular matrix.",
                LinAlgWarning,
                stacklevel=2,
            )
        self.lu = (lu, piv)

    def _solve(self, rhs: np.ndarray) -> np.ndarray:
        lu, piv = self.lu
        scale = self.row_scale if rhs.ndim == 1 else self.row_scale[:, None]
        x, info = _getrs(lu, piv, rhs * scale, overwrite_b=True)  # as lu_solve
        if info != 0:
            raise ValueError(f"illegal value in {-info}th argument of internal getrs")
        return x

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        if self.schur is None:
            return self._solve(rhs)
        return self._solve_jfo(rhs)

    def clear(self) -> None:
        self.lu = None
        self.schur = None

    def _kernel_row_max(self, kernel: np.ndarray) -> np.ndarray:
        """``max_j |K_ij|``, kept for the last kernel (the discretisation's: fixed, and the
        same array at every factorisation of a solve)."""
        if self._row_max is None or self._row_max[0] is not kernel:
            self._row_max = (kernel, np.max(np.abs(kernel), axis=1))
        return self._row_max[1]

    # -- JFO: the film content eliminated per node (a pivoted Schur complement) -----------
    def factorise_jfo(self, parts: JfoJacobian, exact: bool = False) -> None:
        """Factors of the JFO Jacobian (2N+1) through an N+1 Schur complement.

        ``exact``: factor ``parts`` as they are, without dropping the negligible asperity
        couplings (:data:`JFO_COUPLING_DROP_FRACTION`): the damped full Newton of the steady
        solves, whose quadratic convergence needs the exact Jacobian.

        Unknowns ``(Q, theta, H0)``; rows: N Reynolds rows, N complementarity rows
        ``phi_i(P_i, 1 - theta_i)``, the load row (``parts``: :class:`JfoJacobian`). Row
        ``N + i`` has ``theta`` only on its diagonal ``d_i``; on ``Q`` it has ``a_i`` on the
        diagonal and ``-g_i K_ij`` elsewhere, on ``H0`` ``-g_i`` (``g = phi_P P_a'``; the
        row is diagonal where ``g_i = 0``). Per node one of ``theta_i`` (full-film side) and
        ``Q_i`` (cavitated side: ``|d_i|`` below :data:`JFO_SCHUR_PIVOT_THRESHOLD`
        ``|a_i|``) is eliminated with that row. The eliminated block D (complementarity rows
        × eliminated columns) is block triangular: diagonal ``a`` for the cavitated nodes
        without asperity slope (``c0``), dense for those with (``c1``, LU-factored),
        diagonal ``d`` for the full-film nodes, whose rows with ``g != 0`` (``fg``) couple
        to the cavitated ``Q``. With ``x_elim = y - Y x_kept`` (``y = D^-1 r``,
        ``Y = D^-1`` (rows on the kept columns)) the Schur complement on the kept
        unknowns (``Q_F``, ``theta_c``, ``H0``: N + 1, the kept unknown of node ``i`` at
        position ``i``) is ``S = A_kept - A_elim Y``; ``Y`` is diagonal but for its
        ``c1`` and ``fg`` rows, so ``S`` is the Reynolds/load block ``top`` with its columns
        scaled, the banded theta block ``T`` with its columns scaled, and two products:
        ``top[:, c1] Y_c1`` and ``T[:, fg] Y_fg`` (banded). Only those dense rows of ``Y``
        are kept for the solve (:meth:`_solve_jfo`). ``S`` is factored as :meth:`factorise`
        does. This is Gaussian elimination in another pivot order: the full solve's
        corrections to round-off (``test_ehl_jfo.py``) of the factored matrix, which is
        ``parts`` with the negligible asperity couplings dropped
        (:data:`JFO_COUPLING_DROP_FRACTION`; 0: ``parts`` exactly). The factored parts are
        ``self.schur["parts"]`` (the chord row updates replace rows of that matrix).
        """
        if self.kernels is not None:
            self._factorise_jfo_compiled(parts, exact)
            return
        top, kernel = parts.top, parts.kernel
        n = top.shape[0] - 1
        a, d, g = parts.pivot_q, parts.pivot_theta, parts.asperity_slope
        cav = np.abs(d) < JFO_SCHUR_PIVOT_THRESHOLD * np.abs(a)
        pivot = np.where(cav, a, d)  # D's diagonal
        if JFO_COUPLING_DROP_FRACTION > 0.0 and not exact:  # negligible couplings dropped
            weak = np.abs(g) * self._kernel_row_max(kernel) < JFO_COUPLING_DROP_FRACTION * np.abs(
                pivot
            )
            if weak.any():
                g = np.where(weak, 0.0, g)
                parts = dataclasses.replace(parts, asperity_slope=g)  # what is factored
        dense = g != 0.0  # the row is dense in Q (and has H0)
        # c0 (cavitated, no asperity slope): diagonal, handled through y_diag below
        c1 = np.flatnonzero(cav & dense)
        fg = np.flatnonzero(~cav & dense)
        with np.errstate(divide="ignore", invalid="ignore"):  # the other side's pivot: unused
            # each quotient once (-d/a is -(d/a) to the bit: division rounds sign-symmetrically)
            d_over_a, a_over_d = d / a, a / d
            y_diag = np.where(cav, d_over_a, a_over_d)  # Y's diagonal (c0, full); 0 on c1
            # S's columns: top's scaled by 1 (Q kept: full, H0), -d/a (c0), 0 (c1) ...
            w_q = np.where(cav, -d_over_a, 1.0)
            # ... T's by 1 (theta kept: cavitated), -a/d (full)
            w_theta = np.where(cav, 1.0, -a_over_d)
        y_diag[c1] = 0.0
        w_q[c1] = 0.0
        schur = top * np.append(w_q, 1.0)
        flat = schur.reshape(-1)
        for o, band in parts.theta.items():  # S[i, i + o] += T[i, i + o] w_theta[i + o]
            lo, hi = max(0, -o), n - max(0, o)
            flat[lo * (n + 2) + o :: n + 2][: hi - lo] += band[lo:hi] * w_theta[lo + o : hi + o]
        y_c1 = y_fg = k_c1 = k_fg = c1_lu = None
        if c1.size:
            # Y_c1 = C1^-1 B1: C1 the c1 rows on Q_c1; B1 their kept columns less the c0
            # columns' elimination: -g (K w_q | 1), d on theta_c1
            k_c1 = kernel[c1]
            block = -g[c1, None] * k_c1.take(c1, axis=1)
            block.flat[:: c1.size + 1] = a[c1]
            c1_lu = _getrf(block, overwrite_a=True)[:2]
            if np.any(np.diag(c1_lu[0]) == 0.0):
                raise np.linalg.LinAlgError("singular cavitated block of the JFO Jacobian")
            rows = np.empty((c1.size, n + 1), order="F")  # getrs works in place
            np.multiply(k_c1, w_q, out=rows[:, :n])
            rows[:, n] = 1.0
            rows *= -g[c1, None]
            rows[np.arange(c1.size), c1] = d[c1]
            y_c1 = _getrs(*c1_lu, rows, overwrite_b=True)[0]
            schur -= top.take(c1, axis=1) @ y_c1
        if fg.size:
            # Y_fg = (a e_i - g ((K w_q | 1) without K_ii - K[:, c1] Y_c1)) / d, less its
            # diagonal a/d (in y_diag)
            k_fg = kernel[fg]
            rows = np.empty((fg.size, n + 1))
            np.multiply(k_fg, w_q, out=rows[:, :n])
            rows[np.arange(fg.size), fg] = 0.0
            rows[:, n] = 1.0
            if c1.size:
                rows -= k_fg.take(c1, axis=1) @ y_c1
            rows *= -(g[fg] / d[fg])[:, None]
            y_fg = rows
            for o, band in parts.theta.items():  # T[:, f] is band[f - o] at row f - o
                inside = (fg - o >= 0) & (fg - o < n)
                r = fg[inside] - o
                schur[r] -= band[r, None] * y_fg[inside]
        self.schur = schur_state(
            parts, cav, g, pivot, y_diag, c1, fg, k_c1, k_fg, c1_lu, y_c1, y_fg
        )
        self._factorise(schur)

    def _factorise_jfo_compiled(self, parts: JfoJacobian, exact: bool) -> None:
        """:meth:`factorise_jfo` by :func:`schur_kernels.schur_prepare` and
        :func:`schur_kernels.schur_finish` around LAPACK's getrf and getrs: the same
        elimination, the same ``schur`` state."""
        top, kernel = parts.top, parts.kernel
        n = top.shape[0] - 1
        bands = np.zeros((len(JFO_SCHUR_THETA_OFFSETS), n))
        for k, o in enumerate(JFO_SCHUR_THETA_OFFSETS):
            if o in parts.theta:
                bands[k] = parts.theta[o]
        cav, g, c1, fg, y_diag, w_q, schur, block, rows = self.kernels.schur_prepare(
            top,
            bands,
            parts.pivot_q,
            parts.pivot_theta,
            parts.asperity_slope,
            kernel,
            self._kernel_row_max(kernel),
            JFO_SCHUR_PIVOT_THRESHOLD,
            0.0 if exact else JFO_COUPLING_DROP_FRACTION,
        )
        if not np.array_equal(g, parts.asperity_slope):  # what is factored
            parts = dataclasses.replace(parts, asperity_slope=g)
        c1_lu = None
        y_c1 = np.empty((0, n + 1), order="F")
        if c1.size:
            c1_lu = _getrf(block, overwrite_a=True)[:2]
            if np.any(np.diag(c1_lu[0]) == 0.0):
                raise np.linalg.LinAlgError("singular cavitated block of the JFO Jacobian")
            y_c1 = _getrs(*c1_lu, rows, overwrite_b=True)[0]
        scaled, row_scale, y_fg, k_c1, k_fg = self.kernels.schur_finish(
            schur, top, bands, kernel, c1, y_c1, fg, w_q, g, parts.pivot_theta
        )
        pivot = np.where(cav, parts.pivot_q, parts.pivot_theta)
        self.schur = schur_state(
            parts,
            cav,
            g,
            pivot,
            y_diag,
            c1,
            fg,
            k_c1 if c1.size else None,
            k_fg if fg.size else None,
            c1_lu,
            y_c1 if c1.size else None,
            y_fg if fg.size else None,
        )
        self.row_scale = row_scale
        self._getrf_scaled(scaled)

    def _solve_jfo(self, rhs: np.ndarray) -> np.ndarray:
        """The solve with :meth:`factorise_jfo`'s factors: ``y = D^-1 r_c``, the Schur
        system for the kept unknowns, ``x_elim = y - Y x_kept``.

        The operations (and the shapes of the products: the same BLAS calls) are those of
        the plain form, so the result is the same to the bit; what depends on the factors
        only is precomputed by :meth:`factorise_jfo`.
        """
        s = self.schur
        if self.kernels is not None:
            compiled = s.get("compiled")
            if compiled is None:
                compiled = s["compiled"] = self.kernels.schur_arrays(s, self.row_scale)
            if rhs.ndim == 1:
                reduced, y = self.kernels.schur_reduce(rhs, *compiled[0])
            else:
                reduced, y = self.kernels.schur_reduce_columns(
                    np.ascontiguousarray(rhs, dtype=float), *compiled[0]
                )
            kept, info = _getrs(*self.lu, reduced, overwrite_b=True)
            if info != 0:
                raise ValueError(f"illegal value in {-info}th argument of internal getrs")
            if rhs.ndim == 1:
                return self.kernels.schur_complete(kept, y, *compiled[1])
            return self.kernels.schur_complete_columns(kept, y, *compiled[1])
        top = s["parts"].top
        n = top.shape[0] - 1
        vector = rhs.ndim == 1
        rhs = rhs.reshape(rhs.shape[0], -1)
        m = rhs.shape[1]
        # the stacked solution (kept unknowns, N + 1 | eliminated, N): y is its lower part
        stacked = np.empty((2 * n + 1, m))
        y = stacked[n + 1 :]
        r_c = rhs[n : 2 * n]
        np.divide(r_c, s["pivot_col"], out=y)
        q = np.zeros((n + 1, m))  # y on the cavitated nodes (eliminated Q), H0: 0
        np.multiply(y, s["c0_mask_col"], out=q[:n])
        c1, fg = s["c1"], s["fg"]
        if c1.size:
            rhs_c1 = s["g_c1_col"] * (s["k_c1"] @ q[:n])
            rhs_c1 += r_c[c1]  # r_c[c1] + that (addition commutes, to the bit)
            y[c1] = q[c1] = _getrs(*s["c1_lu"], rhs_c1, overwrite_b=True)[0]
        if fg.size:
            y[fg] += s["g_over_d_fg_col"] * (s["k_fg"] @ q[:n])
        t = y * s["full_mask_col"]  # the eliminated theta (full-film nodes)
        reduced = rhs.take(s["top_rows"], axis=0)
        reduced -= top @ q
        for lo, hi, band, o in s["bands"]:
            reduced[lo:hi] -= band * t[lo + o : hi + o]
        kept = self._solve(reduced)
        y -= s["y_diag_col"] * kept[:n]
        if c1.size:
            y[c1] -= s["y_c1"] @ kept
        if fg.size:
            y[fg] -= s["y_fg"] @ kept
        stacked[: n + 1] = kept
        x = stacked.take(s["order"], axis=0)
        return x[:, 0] if vector else x
