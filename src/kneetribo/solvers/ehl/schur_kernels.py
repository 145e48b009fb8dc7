"""Compiled kernels of the Schur-complement solves and the Woodbury row updates (numba).

The part of :mod:`kneetribo.solvers.ehl.kernels` that eliminates and solves through the
Schur complement of the film content
(:meth:`kneetribo.solvers.ehl.linalg.Factorisation.factorise_jfo` and its solves), with the
dense LU solve of the cavitated block. A run reaches them through
:mod:`kneetribo.solvers.ehl.kernels`, which re-exports them; numba is imported only there.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, boundscheck=False, error_model="numpy")
def lu_solve_inplace(lu, piv, b):  # pragma: no cover - compiled
    """Solve ``A x = b`` in place from getrf's ``(lu, piv)`` (0-based pivots), ``b`` (n, m).

    The substitutions run down the columns of the Fortran-ordered factors (contiguous) and
    update all right-hand sides at once (rows of ``b``).
    """
    n = lu.shape[0]
    m = b.shape[1]
    for i in range(n):
        p = piv[i]
        if p != i:
            for c in range(m):
                t = b[i, c]
                b[i, c] = b[p, c]
                b[p, c] = t
    # the right-hand sides innermost (contiguous rows of b), the factors' columns outside
    for j in range(n):
        for i in range(j + 1, n):
            lij = lu[i, j]
            for c in range(m):
                b[i, c] -= lij * b[j, c]
    for j in range(n - 1, -1, -1):
        ujj = lu[j, j]
        for c in range(m):
            b[j, c] /= ujj
        for i in range(j):
            uij = lu[i, j]
            for c in range(m):
                b[i, c] -= uij * b[j, c]


@njit(cache=True, boundscheck=False, error_model="numpy")
def schur_reduce(
    rhs,
    top,
    pivot,
    c0_mask,
    full_mask,
    c1,
    g_c1,
    k_c1,
    c1_lu,
    c1_piv,
    fg,
    g_over_d_fg,
    k_fg,
    band_offsets,
    bands,
    row_scale,
):  # pragma: no cover - compiled
    """The first half of :meth:`Factorisation._solve_jfo` for one right-hand side (2N+1):
    ``y = D^-1 r_c`` (the eliminated unknowns' part, N) and the Schur system's scaled
    right-hand side (N+1), which LAPACK's getrs solves (:func:`schur_complete` follows).

    :func:`schur_reduce_columns` does the same for several; this one-vector form (dense
    gemv, no loops over columns) is kept beside it because the chord iteration's solves
    are single: through the other with one column a solve took 74 µs instead of 62 µs.
    """
    n = top.shape[0] - 1
    y = np.empty(n)  # the eliminated unknowns
    for i in range(n):
        y[i] = rhs[n + i] / pivot[i]
    q = np.zeros(n + 1)  # y on the eliminated Q (cavitated nodes); H0: 0
    for i in range(n):
        if c0_mask[i] != 0.0:
            q[i] = y[i]
    if c1.size:
        rhs_c1 = np.empty((c1.size, 1))
        coupling = k_c1 @ q[:n]
        for k in range(c1.size):
            rhs_c1[k, 0] = g_c1[k] * coupling[k] + rhs[n + c1[k]]
        lu_solve_inplace(c1_lu, c1_piv, rhs_c1)
        for k in range(c1.size):
            y[c1[k]] = rhs_c1[k, 0]
            q[c1[k]] = rhs_c1[k, 0]
    if fg.size:
        add = k_fg @ q[:n]
        for k in range(fg.size):
            y[fg[k]] += g_over_d_fg[k] * add[k]
    product = top @ q
    reduced = np.empty((n + 1, 1))
    for i in range(n):
        reduced[i, 0] = rhs[i] - product[i]
    reduced[n, 0] = rhs[2 * n] - product[n]
    for b in range(band_offsets.size):
        o = band_offsets[b]
        lo = max(0, -o)
        hi = n - max(0, o)
        for i in range(lo, hi):
            if full_mask[i + o] != 0.0:
                reduced[i, 0] -= bands[b, i] * y[i + o]
    for i in range(n + 1):
        reduced[i, 0] *= row_scale[i]
    return reduced, y


@njit(cache=True, boundscheck=False, error_model="numpy")
def schur_complete(kept, y, y_diag, c1, y_c1, fg, y_fg, order):  # pragma: no cover
    """The second half of :meth:`Factorisation._solve_jfo`: ``x_elim = y - Y x_kept`` and
    the solution (2N+1) in the unknowns' order from the Schur solution ``kept`` (N+1, 1)."""
    n = y.size
    k = kept[:, 0].copy()
    for i in range(n):
        y[i] -= y_diag[i] * k[i]
    if c1.size:
        sub = y_c1 @ k
        for j in range(c1.size):
            y[c1[j]] -= sub[j]
    if fg.size:
        sub = y_fg @ k
        for j in range(fg.size):
            y[fg[j]] -= sub[j]
    x = np.empty(2 * n + 1)
    for j in range(2 * n + 1):
        s = order[j]
        x[j] = k[s] if s <= n else y[s - n - 1]
    return x


@njit(cache=True, boundscheck=False, error_model="numpy")
def schur_reduce_columns(
    rhs,
    top,
    pivot,
    c0_mask,
    full_mask,
    c1,
    g_c1,
    k_c1,
    c1_lu,
    c1_piv,
    fg,
    g_over_d_fg,
    k_fg,
    band_offsets,
    bands,
    row_scale,
):  # pragma: no cover - compiled
    """:func:`schur_reduce` for several right-hand sides ``rhs`` (2N+1, m): the scaled
    Schur right-hand sides (N+1, m, Fortran order, for getrs) and ``y`` (N, m).

    ``top @ q`` runs over the rows of ``q`` that are not zero only: for the update
    columns' unit right-hand sides (:func:`newton.update_columns`) those are the
    cavitated block and the column's own node, a fraction of the N+1.
    """
    n = top.shape[0] - 1
    m = rhs.shape[1]
    y = np.empty((n, m))
    for i in range(n):
        for c in range(m):
            y[i, c] = rhs[n + i, c] / pivot[i]
    q = np.zeros((n + 1, m))
    for i in range(n):
        if c0_mask[i] != 0.0:
            for c in range(m):
                q[i, c] = y[i, c]
    if c1.size:
        rhs_c1 = k_c1 @ q[:n]
        for k in range(c1.size):
            for c in range(m):
                rhs_c1[k, c] = g_c1[k] * rhs_c1[k, c] + rhs[n + c1[k], c]
        lu_solve_inplace(c1_lu, c1_piv, rhs_c1)
        for k in range(c1.size):
            for c in range(m):
                y[c1[k], c] = rhs_c1[k, c]
                q[c1[k], c] = rhs_c1[k, c]
    if fg.size:
        add = k_fg @ q[:n]
        for k in range(fg.size):
            for c in range(m):
                y[fg[k], c] += g_over_d_fg[k] * add[k, c]
    nonzero = np.empty(n + 1, dtype=np.intp)
    count = 0
    for i in range(n + 1):
        for c in range(m):
            if q[i, c] != 0.0:
                nonzero[count] = i
                count += 1
                break
    top_nz = np.empty((n + 1, count))
    q_nz = np.empty((count, m))
    for k in range(count):
        for c in range(m):
            q_nz[k, c] = q[nonzero[k], c]
    for i in range(n + 1):
        for k in range(count):
            top_nz[i, k] = top[i, nonzero[k]]
    product = top_nz @ q_nz
    reduced = np.empty((m, n + 1)).T  # Fortran order
    for c in range(m):
        for i in range(n):
            reduced[i, c] = rhs[i, c] - product[i, c]
        reduced[n, c] = rhs[2 * n, c] - product[n, c]
    for b in range(band_offsets.size):
        o = band_offsets[b]
        for i in range(max(0, -o), n - max(0, o)):
            if full_mask[i + o] != 0.0:
                for c in range(m):
                    reduced[i, c] -= bands[b, i] * y[i + o, c]
    for c in range(m):
        for i in range(n + 1):
            reduced[i, c] *= row_scale[i]
    return reduced, y


@njit(cache=True, boundscheck=False, error_model="numpy")
def schur_complete_columns(kept, y, y_diag, c1, y_c1, fg, y_fg, order):  # pragma: no cover
    """:func:`schur_complete` for several right-hand sides: the solutions (2N+1, m)."""
    n, m = y.shape
    k = np.ascontiguousarray(kept)
    for i in range(n):
        for c in range(m):
            y[i, c] -= y_diag[i] * k[i, c]
    if c1.size:
        sub = y_c1 @ k
        for j in range(c1.size):
            for c in range(m):
                y[c1[j], c] -= sub[j, c]
    if fg.size:
        sub = y_fg @ k
        for j in range(fg.size):
            for c in range(m):
                y[fg[j], c] -= sub[j, c]
    x = np.empty((2 * n + 1, m))
    for j in range(2 * n + 1):
        s = order[j]
        for c in range(m):
            x[j, c] = k[s, c] if s <= n else y[s - n - 1, c]
    return x


@njit(cache=True, boundscheck=False, error_model="numpy")
def changed_complementarity_rows(
    fb_p, fb_b, dpa, kernel_diagonal, a_ref, d_ref, change_threshold
):  # pragma: no cover - compiled
    """The nodes whose complementarity pivots moved by more than ``change_threshold`` since
    the factorisation (:func:`newton.solve_with_fresh_complementarity`).

    ``fb_p``, ``fb_b``: the complementarity slopes with the end rows set (``theta = 1``);
    ``a_ref``, ``d_ref``: the factored pivots on ``Q`` and ``theta``.
    """
    n = fb_p.size
    changed = np.empty(n, dtype=np.intp)
    count = 0
    for i in range(n):
        a_new = fb_p[i] * (1.0 - dpa[i] * kernel_diagonal[i])
        d_new = -fb_b[i]
        if abs(a_new - a_ref[i]) + abs(d_new - d_ref[i]) > change_threshold:
            changed[count] = i
            count += 1
    return changed[:count]


@njit(cache=True, boundscheck=False, error_model="numpy")
def woodbury_correction(
    x0, changed, columns, fb_p, fb_b, dpa, kernel, a_ref, d_ref, slope_ref
):  # pragma: no cover - compiled
    """The chord correction with the ``changed`` complementarity rows taken at the current
    iterate, from the plain one ``x0`` and the solves ``columns[:, i] = J^-1 e_{N+i}``
    (:func:`newton.solve_with_fresh_complementarity`'s Woodbury formula)."""
    n = fb_p.size
    size = 2 * n + 1
    count = changed.size
    # v: the current complementarity rows of the changed nodes less the factored ones
    v = np.zeros((count, size))
    for k in range(count):
        i = changed[k]
        slope = fb_p[i] * dpa[i]
        for col in range(n):
            v[k, col] = -slope * kernel[i, col] - -slope_ref[i] * kernel[i, col]
        v[k, i] = (fb_p[i] - slope * kernel[i, i]) - a_ref[i]
        v[k, n + i] = -fb_b[i] - d_ref[i]
        v[k, size - 1] = -slope - -slope_ref[i]
    w = np.empty((size, count))
    for row in range(size):
        for k in range(count):
            w[row, k] = columns[row, changed[k]]
    capacitance = v @ w
    for k in range(count):
        capacitance[k, k] += 1.0
    rhs = v @ x0
    # non-finite solves (a singular factorisation): a non-finite correction, as the NumPy
    # code's gesv gives, which the chord iteration rejects; numba's solve would raise
    if not (np.all(np.isfinite(capacitance)) and np.all(np.isfinite(rhs))):
        return np.full(size, np.nan)
    solution = np.linalg.solve(capacitance, rhs)
    return x0 - w @ solution


def schur_arrays(schur: dict, row_scale: np.ndarray) -> tuple[tuple, tuple]:
    """The arguments of :func:`schur_reduce` (after ``rhs``) and of :func:`schur_complete`
    (after ``kept, y``) from :meth:`Factorisation.factorise_jfo`'s ``schur`` dict: made
    once per factorisation, as contiguous arrays of fixed types (one compiled
    specialisation)."""
    top = schur["parts"].top
    n = top.shape[0] - 1
    c1, fg = schur["c1"].astype(np.intp), schur["fg"].astype(np.intp)
    if c1.size:
        c1_lu, c1_piv = schur["c1_lu"]
        k_c1 = np.ascontiguousarray(schur["k_c1"])
        y_c1 = np.ascontiguousarray(schur["y_c1"])
    else:
        c1_lu, c1_piv = np.empty((0, 0), order="F"), np.empty(0, dtype=np.int32)
        k_c1, y_c1 = np.empty((0, n)), np.empty((0, n + 1))
    if fg.size:
        k_fg, y_fg = np.ascontiguousarray(schur["k_fg"]), np.ascontiguousarray(schur["y_fg"])
    else:
        k_fg, y_fg = np.empty((0, n)), np.empty((0, n + 1))
    bands = np.zeros((len(schur["bands"]), n))
    offsets = np.empty(len(schur["bands"]), dtype=np.intp)
    for k, (lo, hi, band, o) in enumerate(schur["bands"]):
        bands[k, lo:hi] = band[:, 0]
        offsets[k] = o
    reduce_args = (
        np.ascontiguousarray(top),
        schur["pivot_col"][:, 0].copy(),
        schur["c0_mask_col"][:, 0].copy(),
        schur["full_mask_col"][:, 0].copy(),
        c1,
        schur["g_c1_col"][:, 0].copy(),
        k_c1,
        np.asfortranarray(c1_lu),
        c1_piv.astype(np.int32),
        fg,
        schur["g_over_d_fg_col"][:, 0].copy(),
        k_fg,
        offsets,
        bands,
        np.ascontiguousarray(row_scale),
    )
    complete_args = (
        schur["y_diag_col"][:, 0].copy(),
        c1,
        y_c1,
        fg,
        y_fg,
        schur["order"].astype(np.intp),
    )
    return reduce_args, complete_args


@njit(cache=True, boundscheck=False, error_model="numpy")
def schur_prepare(
    top, theta_bands, a, d, g, kernel, kernel_row_max, pivot_threshold, drop_fraction
):  # pragma: no cover - compiled
    """The first part of :meth:`Factorisation.factorise_jfo`, up to the dense cavitated
    block's LU.

    ``theta_bands`` (5, N): the Reynolds rows' theta block, offsets -2..2 (zero bands
    allowed); ``drop_fraction``: :data:`linalg.JFO_COUPLING_DROP_FRACTION` (0: exact).
    Returns ``(cav, g, c1, fg, y_diag, w_q, schur, block, rows)``: ``g`` with the dropped
    couplings 0, ``schur`` the Schur complement without the ``c1`` and ``fg`` products,
    ``block`` the ``c1`` block (Fortran order, for getrf) and ``rows`` its right-hand sides
    (Fortran order, for getrs).
    """
    n = a.size
    cav = np.empty(n, dtype=np.bool_)
    g_used = g.copy()
    n_c1 = 0
    n_fg = 0
    for i in range(n):
        cav[i] = abs(d[i]) < pivot_threshold * abs(a[i])
        pivot = a[i] if cav[i] else d[i]
        if drop_fraction > 0.0 and abs(g[i]) * kernel_row_max[i] < drop_fraction * abs(pivot):
            g_used[i] = 0.0
        if g_used[i] != 0.0:
            if cav[i]:
                n_c1 += 1
            else:
                n_fg += 1
    c1 = np.empty(n_c1, dtype=np.intp)
    fg = np.empty(n_fg, dtype=np.intp)
    k1 = 0
    kf = 0
    y_diag = np.empty(n)
    w_q = np.empty(n)
    w_theta = np.empty(n)
    for i in range(n):
        if cav[i]:
            y_diag[i] = d[i] / a[i]
            w_q[i] = -(d[i] / a[i])
            w_theta[i] = 1.0
        else:
            y_diag[i] = a[i] / d[i]
            w_q[i] = 1.0
            w_theta[i] = -(a[i] / d[i])
        if g_used[i] != 0.0:
            if cav[i]:
                c1[k1] = i
                k1 += 1
                y_diag[i] = 0.0
                w_q[i] = 0.0
            else:
                fg[kf] = i
                kf += 1
    schur = np.empty((n + 1, n + 1))
    for i in range(n + 1):
        for j in range(n):
            schur[i, j] = top[i, j] * w_q[j]
        schur[i, n] = top[i, n]
    for b in range(5):
        o = b - 2
        for i in range(max(0, -o), n - max(0, o)):
            schur[i, i + o] += theta_bands[b, i] * w_theta[i + o]
    block = np.empty((n_c1, n_c1), dtype=np.float64).T  # Fortran order
    rows = np.empty((n + 1, n_c1), dtype=np.float64).T
    for k in range(n_c1):
        i = c1[k]
        gi = -g_used[i]
        for m in range(n_c1):
            block[k, m] = gi * kernel[i, c1[m]]
        block[k, k] = a[i]
        for j in range(n):
            rows[k, j] = gi * (kernel[i, j] * w_q[j])
        rows[k, n] = gi
        rows[k, i] = d[i]
    return cav, g_used, c1, fg, y_diag, w_q, schur, block, rows


@njit(cache=True, boundscheck=False, error_model="numpy")
def schur_finish(
    schur, top, theta_bands, kernel, c1, y_c1, fg, w_q, g, d
):  # pragma: no cover - compiled
    """The second part of :meth:`Factorisation.factorise_jfo`: the ``c1`` and ``fg``
    products, the rows' scaling and the scaled complement in Fortran order (for getrf).

    Returns ``(scaled, row_scale, y_fg, k_c1, k_fg)``.
    """
    n = w_q.size
    n_c1 = c1.size
    if n_c1:
        top_c1 = np.empty((n + 1, n_c1))
        for i in range(n + 1):
            for k in range(n_c1):
                top_c1[i, k] = top[i, c1[k]]
        schur -= top_c1 @ np.ascontiguousarray(y_c1)
    k_c1 = np.empty((n_c1, n))
    for k in range(n_c1):
        k_c1[k] = kernel[c1[k]]
    n_fg = fg.size
    k_fg = np.empty((n_fg, n))
    y_fg = np.empty((n_fg, n + 1))
    for k in range(n_fg):
        k_fg[k] = kernel[fg[k]]
    if n_fg:
        for k in range(n_fg):
            for j in range(n):
                y_fg[k, j] = k_fg[k, j] * w_q[j]
            y_fg[k, fg[k]] = 0.0
            y_fg[k, n] = 1.0
        if n_c1:
            k_fg_c1 = np.empty((n_fg, n_c1))
            for k in range(n_fg):
                for m in range(n_c1):
                    k_fg_c1[k, m] = k_fg[k, c1[m]]
            y_fg -= k_fg_c1 @ np.ascontiguousarray(y_c1)
        for k in range(n_fg):
            factor = -(g[fg[k]] / d[fg[k]])
            for j in range(n + 1):
                y_fg[k, j] *= factor
        for b in range(5):
            o = b - 2
            for k in range(n_fg):
                r = fg[k] - o
                if 0 <= r < n:
                    band = theta_bands[b, r]
                    if band != 0.0:
                        for j in range(n + 1):
                            schur[r, j] -= band * y_fg[k, j]
    row_scale = np.empty(n + 1)
    scaled = np.empty((n + 1, n + 1)).T  # Fortran order
    for i in range(n + 1):
        largest = 0.0
        for j in range(n + 1):
            largest = max(largest, abs(schur[i, j]))
        row_scale[i] = 1.0 / largest
    for j in range(n + 1):
        for i in range(n + 1):
            scaled[i, j] = schur[i, j] * row_scale[i]
    return scaled, row_scale, y_fg, k_c1, k_fg
