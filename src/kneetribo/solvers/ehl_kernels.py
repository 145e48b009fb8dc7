"""Compiled kernels of the JFO Newton and chord iterations (numba): the work of
:func:`kneetribo.solvers.ehl_line._newton_chord` and of the steady damped Newton between
the LAPACK calls.

The NumPy code of :mod:`kneetribo.solvers.ehl_line` spends most of a transient run in
interpreter overhead: some 200 array operations per Newton iteration on arrays of 201-403
entries, each costing more to dispatch than to compute (docs/solver.md, "How far from the
floor"). These kernels do the same arithmetic in loops compiled by numba:

- :func:`jfo_residual` — :meth:`LineContactDiscretisation.residual` with JFO cavitation
  (film, Greenwood–Tripp asperity pressure, face fluxes, cell balances, Fischer–Burmeister
  rows, load row) and the fields the Jacobian and the stop use;
- :func:`jfo_jacobian_parts` — :meth:`LineContactDiscretisation.jfo_jacobian` (the
  Reynolds bands, the banded-times-kernel block and the complementarity pivots);
- :func:`schur_reduce`, :func:`schur_complete` — :meth:`_Factorisation._solve_jfo` (the
  Schur-complement solve) before and after LAPACK's ``getrs`` on the Schur complement,
  and :func:`schur_reduce_columns`, :func:`schur_complete_columns` for several
  right-hand sides (the row updates' columns);
- :func:`changed_complementarity_rows`, :func:`woodbury_correction` — the Woodbury update
  of the complementarity rows that changed (:func:`ehl_line._solve_with_fresh_complementarity`);
- :func:`schur_prepare`, :func:`schur_finish` — :meth:`_Factorisation.factorise_jfo` (the
  elimination) around LAPACK's ``getrf`` and ``getrs`` of the dense cavitated block;
- :func:`chord_update` — the damped update, its film and the correction norm.

The LU factorisations and the triangular solves with the Schur complement stay LAPACK's
(called between the kernels); :func:`schur_arrays` hands the factorisation's arrays to the
solves. The NumPy code stays the reference: the kernels agree with it to rounding (not to
the bit: some sums run in another order, the dense cavitated block's small solves are
:func:`lu_solve_inplace`'s loops), which ``tests/unit/solvers/test_ehl_kernels.py`` checks
piece by piece and on whole runs. ``SolverSettings(kernels="numpy")`` runs without them.

Compiled on first use and cached on disk (``cache=True``: ``__pycache__`` next to this
file, or numba's user-wide cache where that is read-only), so a process pays the
compilation once per installation and machine (~15 s), then ~1 s to load.

The kernels use NumPy's floating-point error model (``error_model="numpy"``): a division
by zero gives inf or NaN, as in the NumPy code, not a ZeroDivisionError, so a degenerate
iterate fails the same way (a non-finite residual or correction, then a shorter step).

This module imports numba; :mod:`kneetribo.solvers.ehl_line` imports it only when a run
uses the kernels.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# ----------------------------------------------------------------------------------------
# Dense LU solve with LAPACK getrf's factors (column sweeps on the Fortran-ordered factors)
# ----------------------------------------------------------------------------------------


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


# ----------------------------------------------------------------------------------------
# Residual
# ----------------------------------------------------------------------------------------


@njit(cache=True, boundscheck=False, error_model="numpy")
def _f52_with_derivative(lam, table, lam0, step, log_f0, dlog_f0):  # pragma: no cover
    """:func:`kneetribo.physics.greenwood_tripp.f52_with_derivative` for one array.

    ``table``: (5, cells) rows ``c0, c1, c2, c3, 2 c2`` of the Hermite cells."""
    cells = table.shape[1]
    last = cells  # the table's last node index
    value = np.empty(lam.size)
    slope = np.empty(lam.size)
    for k in range(lam.size):
        u = (lam[k] - lam0) / step
        if u != u:  # NaN (a diverged iterate): NaN out, as the NumPy code; no table index
            value[k] = np.nan
            slope[k] = np.nan
            continue
        if u > last:  # beyond the table: no asperity contact
            value[k] = 0.0
            slope[k] = 0.0
            continue
        if u < 0.0:  # linear extrapolation of log F
            log_f = log_f0 + (lam[k] - lam0) * dlog_f0
            dlog_f = dlog_f0
        else:
            cell = np.floor(u)
            if cell > last - 1:
                cell = last - 1
            t = u - cell
            if t > 1.0:
                t = 1.0
            i = int(cell)
            c1 = table[1, i]
            c3 = table[3, i]
            log_f = ((c3 * t + table[2, i]) * t + c1) * t + table[0, i]
            dlog_f = ((3.0 * t) * c3 + table[4, i]) * t + c1
            dlog_f /= step
        f = np.exp(log_f)
        value[k] = f
        slope[k] = dlog_f * f
    return value, slope


@njit(cache=True, boundscheck=False, error_model="numpy")
def jfo_residual(
    z,
    kernel,
    rigid_gap,
    spacing,
    volumes,
    weight_pos,
    weight_neg,
    eps,
    entrainment,
    rate_coefficient,
    rate_history,
    load_weights,
    load,
    asperity_scale,
    sigma,
    table,
    lam0,
    step,
    log_f0,
    dlog_f0,
    smoothing,
):  # pragma: no cover - compiled
    """The JFO residual (2N+1) and its fields ``(h, p, pa, dpa, fb_p, fb_b, flux, rate)``.

    ``spacing`` (N-1) the node spacings, ``volumes`` (N-2) the interior cell widths,
    ``weight_pos``/``weight_neg`` the second-order upwind weights ``r/2`` of the faces
    1..N-2 (``U >= 0``) and 0..N-3 (``U < 0``); ``rate_history`` (N).
    """
    n = rigid_gap.size
    q = z[:n]
    h = kernel @ q
    h0 = z[2 * n]
    for i in range(n):
        h[i] = h0 + rigid_gap[i] + h[i]
    if asperity_scale != 0.0:
        lam = np.empty(n)
        for i in range(n):
            lam[i] = h[i] / sigma
        pa, dpa = _f52_with_derivative(lam, table, lam0, step, log_f0, dlog_f0)
        for i in range(n):
            pa[i] *= asperity_scale
            dpa[i] = asperity_scale * dpa[i] / sigma
    else:
        pa = np.zeros(n)
        dpa = np.zeros(n)
    p = np.empty(n)
    for i in range(n):
        p[i] = q[i] - pa[i]
    theta = z[n : 2 * n]
    rate = np.empty(n)
    for i in range(n):
        rate[i] = rate_coefficient * theta[i] * h[i] + rate_history[i]
    # face fluxes: eps <H³> dP/dX - U theta_up H_face
    flux = np.empty(n - 1)
    u = entrainment
    for f in range(n - 1):
        h3 = 0.5 * (h[f] ** 3 + h[f + 1] ** 3)
        poiseuille = eps * h3 * (p[f + 1] - p[f]) / spacing[f]
        if u >= 0.0:
            if f == 0:
                face = h[0]
            else:
                face = h[f] + weight_pos[f - 1] * (h[f] - h[f - 1])
            couette = face * theta[f]
        else:
            if f == n - 2:
                face = h[n - 1]
            else:
                face = h[f + 1] + weight_neg[f] * (h[f + 1] - h[f + 2])
            couette = face * theta[f + 1]
        flux[f] = poiseuille - u * couette
    r = np.empty(2 * n + 1)
    for i in range(1, n - 1):
        r[i] = flux[i] - flux[i - 1] - volumes[i - 1] * rate[i]
    r[0] = p[0]
    r[n - 1] = p[n - 1]
    fb_p = np.empty(n)
    fb_b = np.empty(n)
    s2 = smoothing * smoothing
    for i in range(n):
        a = p[i]
        b = 1.0 - theta[i]
        root = np.sqrt(a * a + b * b + s2)
        r[n + i] = a + b - root
        fb_p[i] = 1.0 - a / root
        fb_b[i] = 1.0 - b / root
    r[n] = theta[0] - 1.0
    r[2 * n - 1] = theta[n - 1] - 1.0
    total = 0.0
    for i in range(n):
        total += load_weights[i] * q[i]
    r[2 * n] = total - load
    return r, h, p, pa, dpa, fb_p, fb_b, flux, rate


# ----------------------------------------------------------------------------------------
# Jacobian
# ----------------------------------------------------------------------------------------


@njit(cache=True, boundscheck=False, error_model="numpy")
def _node_bands(c, out):  # pragma: no cover - compiled
    """:func:`kneetribo.physics.reynolds._face_bands` into ``out`` (5, N; offsets -2..2)
    from the face partials ``c[f, k+1] = dPhi_f/dY_{f+k}``; the boundary rows stay 0."""
    n = out.shape[1]
    for i in range(1, n - 1):
        out[0, i] = -c[i - 1, 0]
        for o in range(-1, 2):
            out[o + 2, i] = c[i, o + 1] - c[i - 1, o + 2]
        out[4, i] = c[i, 3]
    out[0, 1] = 0.0
    out[4, n - 2] = 0.0


@njit(cache=True, boundscheck=False, error_model="numpy")
def jfo_jacobian_parts(
    p,
    h,
    theta,
    dpa,
    fb_p,
    fb_b,
    kernel,
    kernel_diagonal,
    load_weights,
    spacing,
    volumes,
    weight_pos,
    weight_neg,
    eps,
    entrainment,
    rate_coefficient,
):  # pragma: no cover - compiled
    """:meth:`LineContactDiscretisation.jfo_jacobian`'s parts: ``(top, theta_bands,
    pivot_q, pivot_theta, asperity_slope)``, ``theta_bands`` (5, N) the offsets -2..2.

    ``fb_p``, ``fb_b``: the complementarity slopes with the end rows set (``theta = 1``).
    """
    n = h.size
    faces = n - 1
    u = entrainment
    g = np.empty(faces)
    ch = np.zeros((faces, 4))  # dPhi_f/dH_{f+k}, column k+1
    ct = np.zeros((faces, 4))  # dPhi_f/dtheta_{f+k}
    for f in range(faces):
        h3 = 0.5 * (h[f] ** 3 + h[f + 1] ** 3)
        dp = (p[f + 1] - p[f]) / spacing[f]
        g[f] = eps * h3 / spacing[f]
        ch[f, 1] = 1.5 * eps * h[f] ** 2 * dp
        ch[f, 2] = 1.5 * eps * h[f + 1] ** 2 * dp
    if u >= 0.0:
        ch[0, 1] -= u * theta[0]
        ct[0, 1] = -u * h[0]
        for f in range(1, faces):
            r = weight_pos[f - 1]
            ch[f, 1] -= (1.0 + r) * u * theta[f]
            ch[f, 0] += r * u * theta[f]
            ct[f, 1] = -u * (h[f] + r * (h[f] - h[f - 1]))
    else:
        ch[faces - 1, 2] -= u * theta[n - 1]
        ct[faces - 1, 2] = -u * h[n - 1]
        for f in range(faces - 1):
            r = weight_neg[f]
            ch[f, 2] -= (1.0 + r) * u * theta[f + 1]
            ch[f, 3] += r * u * theta[f + 1]
            ct[f, 2] = -u * (h[f + 1] + r * (h[f + 1] - h[f + 2]))
    bh = np.zeros((5, n))
    bt = np.zeros((5, n))
    _node_bands(ch, bh)
    _node_bands(ct, bt)
    for i in range(1, n - 1):
        bh[2, i] -= volumes[i - 1] * rate_coefficient * theta[i]
        bt[2, i] -= volumes[i - 1] * rate_coefficient * h[i]
    # the pressure bands dR/dP (boundary rows P = 0) and M = J_H - J_P diag(P_a')
    bp = np.zeros((3, n))
    bp[1, 0] = 1.0
    bp[1, n - 1] = 1.0
    for i in range(1, n - 1):
        bp[0, i] = g[i - 1]
        bp[2, i] = g[i]
        bp[1, i] = -(g[i] + g[i - 1])
    m = bh.copy()
    for o in range(-1, 2):
        for i in range(max(0, -o), n - max(0, o)):
            m[o + 2, i] -= bp[o + 1, i] * dpa[i + o]
    top = np.zeros((n + 1, n + 1))
    for i in range(n):
        row_sum = 0.0
        for o in range(-2, 3):
            j = i + o
            if 0 <= j < n:
                w = m[o + 2, i]
                row_sum += w
                if w != 0.0:
                    for col in range(n):
                        top[i, col] += w * kernel[j, col]
        for o in range(-1, 2):
            j = i + o
            if 0 <= j < n:
                top[i, j] += bp[o + 1, i]
        top[i, n] = row_sum  # dH/dH0 = 1
    for col in range(n):
        top[n, col] = load_weights[col]
    pivot_q = np.empty(n)
    pivot_theta = np.empty(n)
    slope = np.empty(n)
    for i in range(n):
        slope[i] = fb_p[i] * dpa[i]
        pivot_q[i] = fb_p[i] - slope[i] * kernel_diagonal[i]
        pivot_theta[i] = -fb_b[i]
    return top, bt, pivot_q, pivot_theta, slope


# ----------------------------------------------------------------------------------------
# The Schur-complement solve and its Woodbury update
# ----------------------------------------------------------------------------------------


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
    """The first half of :meth:`_Factorisation._solve_jfo` for one right-hand side (2N+1):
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
    """The second half of :meth:`_Factorisation._solve_jfo`: ``x_elim = y - Y x_kept`` and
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
    columns' unit right-hand sides (:func:`ehl_line._update_columns`) those are the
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
    the factorisation (:func:`ehl_line._solve_with_fresh_complementarity`).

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
    (:func:`ehl_line._solve_with_fresh_complementarity`'s Woodbury formula)."""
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
    (after ``kept, y``) from :meth:`_Factorisation.factorise_jfo`'s ``schur`` dict: made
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


# ----------------------------------------------------------------------------------------
# The Schur factorisation (around LAPACK's getrf and getrs) and its solve for several
# right-hand sides
# ----------------------------------------------------------------------------------------


@njit(cache=True, boundscheck=False, error_model="numpy")
def schur_prepare(
    top, theta_bands, a, d, g, kernel, kernel_row_max, pivot_threshold, drop_fraction
):  # pragma: no cover - compiled
    """The first part of :meth:`_Factorisation.factorise_jfo`, up to the dense cavitated
    block's LU.

    ``theta_bands`` (5, N): the Reynolds rows' theta block, offsets -2..2 (zero bands
    allowed); ``drop_fraction``: :data:`ehl_line.JFO_COUPLING_DROP_FRACTION` (0: exact).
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
    """The second part of :meth:`_Factorisation.factorise_jfo`: the ``c1`` and ``fg``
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


# ----------------------------------------------------------------------------------------
# The chord update
# ----------------------------------------------------------------------------------------


@njit(cache=True, boundscheck=False, error_model="numpy")
def chord_update(z, dz, h, kernel, thinning_limit, norm_floor):  # pragma: no cover
    """The damped update of one chord iteration (JFO unknowns ``(Q, theta, H0)``).

    Returns ``(z_new, size, damping)``: the damping keeps every node's film above
    ``1 - thinning_limit`` of its value; ``size`` is
    :meth:`LineContactDiscretisation.correction_norm` of ``dz`` at ``z_new`` with the
    thinnest film of the damped update.
    """
    n = h.size
    change = kernel @ dz[:n]
    dh0 = dz[2 * n]
    damping = 1.0
    for i in range(n):
        change[i] = -change[i] - dh0
        if change[i] < 0.0:
            limit = -thinning_limit * h[i] / change[i]
            if limit < damping:
                damping = limit
    z_new = np.empty(z.size)
    if damping == 1.0:
        for j in range(z.size):
            z_new[j] = z[j] - dz[j]
    else:
        for j in range(z.size):
            z_new[j] = z[j] - damping * dz[j]
    thinnest = np.inf
    q_scale = 0.0
    dq = 0.0
    dtheta = 0.0
    for i in range(n):
        film = h[i] + damping * change[i] if damping != 1.0 else h[i] + change[i]
        if film < thinnest:
            thinnest = film
        q_scale = max(q_scale, abs(z_new[i]))
        dq = max(dq, abs(dz[i]))
        dtheta = max(dtheta, abs(dz[n + i]))
    q_scale = max(q_scale, norm_floor)
    h_scale = max(thinnest, norm_floor)
    size = max(max(dq / q_scale, abs(dh0) / h_scale), dtheta)
    return z_new, size, damping
