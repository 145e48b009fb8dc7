"""Compiled kernels of the JFO Newton and chord iterations (numba): the work of
:func:`kneetribo.solvers.ehl.newton.newton_chord` and of the steady damped Newton between
the LAPACK calls.

The NumPy code of :mod:`kneetribo.solvers.ehl` spends most of a transient run in
interpreter overhead: some 200 array operations per Newton iteration on arrays of 201-403
entries, each costing more to dispatch than to compute (docs/solver.md, "How far from the
floor"). These kernels do the same arithmetic in loops compiled by numba:

- :func:`jfo_residual` — :meth:`LineContactDiscretisation.residual` with JFO cavitation
  (film, Greenwood–Tripp asperity pressure, face fluxes, cell balances, Fischer–Burmeister
  rows, load row) and the fields the Jacobian and the stop use;
- :func:`jfo_jacobian_parts` — :meth:`LineContactDiscretisation.jfo_jacobian` (the
  Reynolds bands, the banded-times-kernel block and the complementarity pivots);
- :func:`schur_reduce`, :func:`schur_complete` — :meth:`Factorisation._solve_jfo` (the
  Schur-complement solve) before and after LAPACK's ``getrs`` on the Schur complement,
  and :func:`schur_reduce_columns`, :func:`schur_complete_columns` for several
  right-hand sides (the row updates' columns);
- :func:`changed_complementarity_rows`, :func:`woodbury_correction` — the Woodbury update
  of the complementarity rows that changed (:func:`newton.solve_with_fresh_complementarity`);
- :func:`schur_prepare`, :func:`schur_finish` — :meth:`Factorisation.factorise_jfo` (the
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

This module imports numba; :mod:`kneetribo.solvers.ehl` imports it only when a run
uses the kernels.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from kneetribo.solvers.ehl.schur_kernels import (
    changed_complementarity_rows,
    lu_solve_inplace,
    schur_arrays,
    schur_complete,
    schur_complete_columns,
    schur_finish,
    schur_prepare,
    schur_reduce,
    schur_reduce_columns,
    woodbury_correction,
)


@njit(cache=True, boundscheck=False, error_model="numpy")
def f52_with_derivative(lam, table, lam0, step, log_f0, dlog_f0):  # pragma: no cover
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
        pa, dpa = f52_with_derivative(lam, table, lam0, step, log_f0, dlog_f0)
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


#: The kernels a run calls through this module (those of the Schur solves are
#: :mod:`kneetribo.solvers.ehl.schur_kernels`'s).
__all__ = [
    "changed_complementarity_rows",
    "chord_update",
    "f52_with_derivative",
    "jfo_jacobian_parts",
    "jfo_residual",
    "lu_solve_inplace",
    "schur_arrays",
    "schur_complete",
    "schur_complete_columns",
    "schur_finish",
    "schur_prepare",
    "schur_reduce",
    "schur_reduce_columns",
    "woodbury_correction",
]
