"""The discrete mixed-EHL line contact: unknowns, residual and exact Jacobian.

The unknowns on a grid of ``N`` nodes (uniform, or the non-uniform ``core`` and ``graded``
grids) are the total pressure ``Q = P + P_a`` at every node, with the default mass-conserving
(JFO) cavitation the film content ``theta`` at every node, and the rigid-body separation
``H0``; everything else follows from them:

    H   = H0 + X²/2 + K Q                       (film: rigid gap + elastic deformation)
    P_a = A F_{5/2}(H / Sigma)                  (Greenwood–Tripp asperity pressure)
    P   = Q - P_a                               (fluid pressure)

and the equations are the finite-volume Reynolds balance of each interior node
(:mod:`kneetribo.physics.reynolds`; the Couette and squeeze terms of ``theta H``), the
complementarity ``P (1 - theta) = 0``, ``P >= 0``, ``theta <= 1`` per node (a smoothed
Fischer–Burmeister function), ``P = 0`` and ``theta = 1`` at the two ends, and the load
balance ``integral Q dX = W`` (``2N + 1``); with ``SolverSettings(cavitation="penalty")`` the
Reynolds balances carry a penalty on negative pressure instead (Wu 1986; ``N + 1``
unknowns, not mass conserving). They are solved together by Newton's method (the
"full-system" approach of Habchi 2018) with the exact Jacobian

    dR/dQ = J_P + (J_H - J_P diag(P_a')) K,     dR/dH0 = (J_H - J_P diag(P_a')) 1,

where ``J_P`` and ``J_H`` are the tridiagonal Reynolds partials: the Jacobian is a tridiagonal
matrix times the dense influence matrix plus a tridiagonal one, assembled in O(N²) without
re-assembling ``K``. In time the solver uses a simplified (chord) Newton iteration that keeps
the LU factorisation of the Jacobian across iterations and time steps while the iteration
contracts fast, and refactors only when it does not — the "reused factorisations" that make a
gait cycle of 500+ steps cost about as much as a few dozen steady solves.

The Newton and chord iterations are :mod:`kneetribo.solvers.ehl.newton`'s, their linear algebra
:mod:`kneetribo.solvers.ehl.linalg`'s, the steady and transient solvers
:mod:`kneetribo.solvers.ehl.steady` and :mod:`kneetribo.solvers.ehl.transient`.

Variables are dimensionless on the Hertz values at a reference time ``t_ref``
(docs/specification.md):
``X = x/a``, ``P = p/p_H``, ``H = h R/a²``, ``T = t u_ref/a``. The time integrator is the
variable-step, second-order backward differentiation formula (BDF2), started with one backward
Euler step from the converged initial state, with a local error estimate from the difference of
the corrector and a quadratic predictor and step-size control; a step whose Newton iteration
fails is retried with a quarter of the step.

References
----------
Habchi, W. (2018). *Finite Element Modeling of Elastohydrodynamic Lubrication Problems*.
Wiley. Hairer, E., Wanner, G. (1996). *Solving Ordinary Differential Equations II*, Springer,
sec. IV.8 (simplified Newton iterations and their stopping criterion) and III.5 (variable-step
BDF). Marian, M. et al. (2021). Towards the understanding of lubrication mechanisms in total
knee replacements. *Tribol. Int.* 156, 106809.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy import sparse

from kneetribo.physics import greenwood_tripp, reynolds
from kneetribo.physics.elasticity import (
    line_contact_influence_matrix,
    nonuniform_influence_matrix,
)
from kneetribo.solvers.ehl.contact import (
    Conditions,
    LineContact,
    Scales,
    SolverSettings,
    moes_central_film_dimensionless,
)
from kneetribo.solvers.ehl.grid import CORE_GRID_HALF_WIDTH, core_grid, graded_grid
from kneetribo.solvers.ehl.linalg import JFO_SCHUR_THETA_OFFSETS, JfoJacobian, kernel_module

#: Floors of the correction norm's pressure and film scales (docs/solver.md, "Tuning constants").
CORRECTION_NORM_FLOOR = 1e-12

#: JFO: the chord stop needs the cell imbalances below it too (docs/solver.md, "Tuning constants").
JFO_MASS_TOLERANCE = 1e-7

#: Core grid: wide enough for this many zone widths of a film (docs/solver.md, "Tuning constants").
CORE_GRID_FILM_ZONES = 4.0


@dataclass(frozen=True)
class KernelConstants:
    """What the residual and Jacobian kernels (:mod:`ehl.kernels`) take from a
    discretisation besides its state: the grid as arrays (the uniform grid's scalar spacing
    too) and the asperity table."""

    spacing: np.ndarray  # N-1 node spacings
    volumes: np.ndarray  # N-2 interior cell widths
    weight_pos: np.ndarray  # upwind weights r/2 of faces 1..N-2 (U >= 0) ...
    weight_neg: np.ndarray  # ... and 0..N-3 (U < 0)
    table: np.ndarray  # (5, cells): c0, c1, c2, c3, 2 c2 of the F_{5/2} Hermite table
    lam0: float
    step: float
    log_f0: float
    dlog_f0: float

    @classmethod
    def of(cls, spacing, n: int) -> KernelConstants:
        s = np.ascontiguousarray(np.broadcast_to(np.asarray(spacing, dtype=float), (n - 1,)))
        if np.ndim(spacing) == 1:
            weight_pos = reynolds.upwind_weight(s, 1.0)
            weight_neg = reynolds.upwind_weight(s, -1.0)
        else:  # the uniform scheme's 1.5 H_up - 0.5 H_upup
            weight_pos = weight_neg = np.full(n - 2, 0.5)
        table = greenwood_tripp.f52_table()
        return cls(
            spacing=s,
            volumes=np.ascontiguousarray(
                np.broadcast_to(reynolds.cell_volumes(spacing), (n - 2,)), dtype=float
            ),
            weight_pos=weight_pos,
            weight_neg=weight_neg,
            table=np.vstack([table.c0, table.c1, table.c2, table.c3, table.c2_twice]),
            lam0=table.lam0,
            step=table.step,
            log_f0=float(table.log_f[0]),
            dlog_f0=float(table.dlog_f[0]),
        )


@functools.lru_cache(maxsize=1)
def log_f52_grid() -> tuple[np.ndarray, np.ndarray]:
    """``(lambda, log F_{5/2}(lambda))`` on the table's range, ``log F`` ascending."""
    lam = np.linspace(greenwood_tripp.TABLE_LAMBDA_MIN, greenwood_tripp.TABLE_LAMBDA_MAX, 1101)
    return lam[::-1].copy(), np.log(greenwood_tripp.f52(lam))[::-1].copy()


class LineContactDiscretisation:
    """The discrete full-system EHL equations of one contact on one grid.

    Built once per (contact, grid, scales); holds the influence matrix and evaluates residuals
    and Jacobians. Not for direct use; see :func:`solve_steady` and :func:`solve_transient`.
    """

    def __init__(
        self,
        contact: LineContact,
        settings: SolverSettings,
        scales: Scales,
        film_hint_m: float | None = None,
        edges: tuple[float, float] = (1.0, 1.0),
    ):
        self.contact = contact
        self.settings = settings
        self.scales = scales
        r = contact.radius_m
        self.eps = (
            scales.half_width_m**3
            * scales.pressure_Pa
            / (12.0 * contact.viscosity_Pa_s * r**2 * scales.velocity_m_per_s)
        )
        if settings.grid == "auto":
            raise ValueError(
                "grid 'auto' is resolved by solve_steady or the transient stepper, which know "
                "the loads; a discretisation needs 'core', 'graded' or 'uniform'"
            )
        #: a non-uniform grid (graded or core): per-cell spacings, the general matrix
        self.nonuniform = settings.grid != "uniform"
        if self.nonuniform:
            film = moes_central_film_dimensionless(math.pi / 2, 1.0, self.eps)
            if contact.rough:  # a rough film is set by the roughness too
                film = max(film, contact.roughness_rms_m / scales.film_m)
            # a run from a given (thick) separation: its pressure zone first
            film = max(film, (film_hint_m or 0.0) / scales.film_m)
            if settings.grid == "core":
                core = max(CORE_GRID_HALF_WIDTH, CORE_GRID_FILM_ZONES * math.sqrt(2.0 * film))
                self.x = core_grid(
                    settings.nodes, settings.domain_start, settings.domain_end, core
                )
            else:
                self.x = graded_grid(
                    settings.nodes, settings.domain_start, settings.domain_end, film, edges
                )
            #: node spacings (N-1) on a non-uniform grid; the scalar dX on a uniform one
            self.spacing = np.diff(self.x)
            self.dx = float(np.min(self.spacing))
        else:
            self.x = np.linspace(settings.domain_start, settings.domain_end, settings.nodes)
            self.dx = float(self.x[1] - self.x[0])
            self.spacing = self.dx
        self.n = settings.nodes
        #: mass-conserving cavitation: the state is (Q, theta, H0), else (Q, H0)
        self.jfo = settings.cavitation == "jfo" and contact.lubricated
        self.size = 2 * self.n + 1 if self.jfo else self.n + 1
        self.rigid_gap = 0.5 * self.x**2
        self.kernel = self._influence_matrix()
        self._band_offsets = (-2, -1, 0, 1, 2)
        index = np.arange(self.n)
        self._band_rows = {o: index[max(0, -o) : self.n - max(0, o)] for o in self._band_offsets}
        self._band_cols = {o: r + o for o, r in self._band_rows.items()}
        #: the banded M of :meth:`jacobian` as a CSR matrix of fixed sparsity (row i: columns
        #: i-2..i+2 inside the grid, ascending — the canonical order scipy gives the matrix
        #: built from the bands, so ``M K`` sums in the same order); :meth:`jacobian` refills
        #: its data from the (5, N) stacked bands through ``_band_take`` instead of building
        #: a CSR matrix per call (0.12 -> 0.06 ms at N = 201, 1.2 -> 1.1 ms at N = 801)
        rows = np.concatenate([self._band_rows[o] for o in self._band_offsets])
        cols = np.concatenate([self._band_cols[o] for o in self._band_offsets])
        stacked = np.concatenate(
            [k * self.n + self._band_rows[o] for k, o in enumerate(self._band_offsets)]
        )
        self._band_matrix = sparse.csr_matrix(
            (stacked.astype(float), (rows, cols)), shape=(self.n, self.n)
        )
        self._band_take = self._band_matrix.data.astype(np.intp)
        #: ... and each band's entries (rows ``lo:hi``) as flat strided views of the rows of
        #: the (N+1)-wide Reynolds/load block (the penalty's Jacobian, the JFO's
        #: :attr:`JfoJacobian.top`): ``(lo, hi, start)``, ``jac.ravel()[start::N+2][:hi-lo]``
        #: being the entries (i, i+o) of its top-left N×N block
        self._band_diagonals = {
            o: (max(0, -o), self.n - max(0, o), max(0, -o) * (self.n + 2) + o)
            for o in self._band_offsets
        }
        if self.nonuniform:  # trapezoid rule (the integral of the hat-function pressure)
            self.load_weights = np.zeros(self.n)
            self.load_weights[:-1] += 0.5 * self.spacing
            self.load_weights[1:] += 0.5 * self.spacing
        else:
            self.load_weights = np.full(self.n, self.dx)
            self.load_weights[[0, -1]] *= 0.5
        if contact.rough:
            self.sigma = contact.roughness_rms_m / scales.film_m
            self.asperity_scale = (
                contact.asperity.coefficient * contact.johnson_modulus_Pa / scales.pressure_Pa
            )
        else:
            self.sigma = 0.0
            self.asperity_scale = 0.0
        #: the compiled kernels of the JFO chord iteration (:attr:`SolverSettings.kernels`),
        #: or None: the NumPy code
        self.kernels = kernel_module(settings.kernels) if self.jfo else None
        if self.kernels is not None:
            self._kernel_constants = KernelConstants.of(self.spacing, self.n)
            self.kernel_diagonal = np.diagonal(self.kernel).copy()

    def _influence_matrix(self) -> np.ndarray:
        """``K`` of the contact's elastic model on this grid (zero for a rigid contact)."""
        contact = self.contact
        if not contact.elastic:
            return np.zeros((self.n, self.n))
        if contact.elasticity == "layer":
            from kneetribo.physics import layer_elasticity

            thickness = contact.layer_thickness_m / self.scales.half_width_m
            if self.nonuniform:  # hat-function pressure, as the half-space's below
                return layer_elasticity.bonded_layer_nonuniform_influence_matrix(
                    self.x,
                    thickness,
                    contact.layer_poisson_ratio,
                    contact.counterface_compliance_share,
                )
            return layer_elasticity.bonded_layer_influence_matrix(
                self.n,
                self.dx,
                thickness,
                contact.layer_poisson_ratio,
                contact.counterface_compliance_share,
            )
        if self.nonuniform:
            return nonuniform_influence_matrix(self.x)
        return line_contact_influence_matrix(self.n, self.dx)

    # -- pieces of the state -------------------------------------------------------------
    def film(self, unknowns: np.ndarray) -> np.ndarray:
        """``H = H0 + X²/2 + K Q``."""
        return unknowns[-1] + self.rigid_gap + self.kernel @ unknowns[: self.n]

    def content(self, unknowns: np.ndarray) -> np.ndarray:
        """Film content ``theta`` (JFO; 1 everywhere with the penalty)."""
        if self.jfo:
            return unknowns[self.n : 2 * self.n]
        return np.ones(self.n)

    def mass_film(self, unknowns: np.ndarray, fields: dict | None = None) -> np.ndarray:
        """The film whose rate is the squeeze term: ``H`` (penalty) or ``theta H`` (JFO).

        ``fields``: :meth:`residual`'s at ``unknowns`` if at hand (its ``h`` is
        :meth:`film`'s, its ``theta`` :meth:`content`'s: the same numbers).
        """
        film = self.film(unknowns) if fields is None else fields["h"]
        if self.jfo:
            content = self.content(unknowns) if fields is None else fields["theta"]
            return content * film
        return film

    def state(
        self, pressure: np.ndarray, separation: float, content: np.ndarray | None = None
    ) -> np.ndarray:
        """Unknowns from ``Q`` and ``H0`` (with JFO and ``content`` None a full film,
        ``theta = 1``)."""
        if self.jfo:
            theta = np.ones(self.n) if content is None else content
            return np.concatenate([pressure, theta, [separation]])
        return np.append(pressure, separation)

    def asperity(self, film: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``P_a(H)`` and ``dP_a/dH``."""
        if self.asperity_scale == 0.0:
            zero = np.zeros_like(film)
            return zero, zero
        f, df = greenwood_tripp.f52_with_derivative(film / self.sigma)
        return self.asperity_scale * f, self.asperity_scale * df / self.sigma

    # -- equations -----------------------------------------------------------------------
    def residual(self, unknowns: np.ndarray, cond: Conditions) -> tuple[np.ndarray, dict]:
        """Residual vector (N+1) and the intermediate fields used by the Jacobian."""
        if self.kernels is not None:
            return self._compiled_residual(unknowns, cond)
        q = unknowns[: self.n]
        h = self.film(unknowns)
        pa, dpa = self.asperity(h)
        p = q - pa
        r = np.empty(self.size)
        if self.jfo:
            n = self.n
            theta = unknowns[n : 2 * n]
            rate = cond.rate_coefficient * theta * h + cond.rate_history
            # reynolds.jfo_cell_residual in its two parts, the fluxes kept for the mass stop
            # (mass_residual_ratio)
            flux = reynolds.jfo_face_flux(p, h, theta, self.spacing, self.eps, cond.entrainment)
            r[1 : n - 1] = reynolds.jfo_cell_balance(flux, rate, self.spacing)  # rate: (N,)
            r[0], r[n - 1] = p[0], p[-1]
            fb, fb_p, fb_b = reynolds.fischer_burmeister(p, 1.0 - theta)
            r[n : 2 * n] = fb
            r[n], r[2 * n - 1] = theta[0] - 1.0, theta[-1] - 1.0  # flooded ends
            r[-1] = self.load_weights @ q - cond.load
            return r, {
                "h": h,
                "p": p,
                "pa": pa,
                "dpa": dpa,
                "theta": theta,
                "fb_p": fb_p,
                "fb_b": fb_b,
                "flux": flux,
                "rate": rate,
            }
        if self.contact.lubricated:
            rate = cond.rate_coefficient * h + cond.rate_history
            r[1:-2] = reynolds.cell_residual(
                p,
                h,
                rate,  # an (N,) array: h is
                self.spacing,
                self.eps,
                cond.entrainment,
                self.settings.cavitation_penalty,
            )
            r[0], r[-2] = p[0], p[-1]
        else:
            r[:-1] = p
        r[-1] = self.load_weights @ q - cond.load
        return r, {"h": h, "p": p, "pa": pa, "dpa": dpa}

    def _compiled_residual(
        self, unknowns: np.ndarray, cond: Conditions
    ) -> tuple[np.ndarray, dict]:
        """:meth:`residual` (JFO) by :func:`kernels.jfo_residual`: the same fields."""
        n, c = self.n, self._kernel_constants
        history = cond.rate_history
        history = (
            np.full(n, float(history))
            if np.ndim(history) == 0
            else np.ascontiguousarray(history, dtype=float)
        )
        r, h, p, pa, dpa, fb_p, fb_b, flux, rate = self.kernels.jfo_residual(
            np.ascontiguousarray(unknowns, dtype=float),
            self.kernel,
            self.rigid_gap,
            *self._kernel_flow_arguments(cond),
            history,
            self.load_weights,
            float(cond.load),
            self.asperity_scale,
            self.sigma,
            c.table,
            c.lam0,
            c.step,
            c.log_f0,
            c.dlog_f0,
            reynolds.JFO_SMOOTHING,
        )
        fields = {
            "h": h,
            "p": p,
            "pa": pa,
            "dpa": dpa,
            "theta": unknowns[n : 2 * n],
            "fb_p": fb_p,
            "fb_b": fb_b,
            "flux": flux,
            "rate": rate,
        }
        return r, fields

    def jacobian(self, fields: dict, cond: Conditions) -> np.ndarray:
        """Exact dense Jacobian (N+1)×(N+1) at the state whose ``fields`` are given
        ((2N+1)×(2N+1) with JFO: :meth:`jfo_jacobian` assembled)."""
        if self.jfo:
            return self.jfo_jacobian(fields, cond).full()
        n = self.n
        jac = np.zeros((self.size, self.size))
        if self.contact.lubricated:
            b = reynolds.cell_residual_bands(
                fields["p"],
                fields["h"],
                self.spacing,
                self.eps,
                cond.entrainment,
                self.settings.cavitation_penalty,
                cond.rate_coefficient,
            )
        else:
            zeros = np.zeros(n)
            b = reynolds.ReynoldsBands(
                p={-1: zeros, 0: np.ones(n), 1: zeros}, h={o: zeros for o in (-2, -1, 0, 1, 2)}
            )
        self._reynolds_rows(b, fields["dpa"], jac)
        return jac

    def jfo_jacobian(self, fields: dict, cond: Conditions) -> JfoJacobian:
        """The exact JFO Jacobian at the state whose ``fields`` are given, in its parts.

        The Reynolds rows on theta are banded; the complementarity rows
        ``phi(P_i, 1 - theta_i)`` have ``dP_i/dQ = e_i - P_a'_i K_i``,
        ``dP_i/dH0 = -P_a'_i``.
        """
        n = self.n
        dpa = fields["dpa"]
        if self.kernels is not None:
            return self._compiled_jfo_jacobian(fields, cond)
        b, theta_bands = reynolds.jfo_cell_residual_bands(
            fields["p"],
            fields["h"],
            fields["theta"],
            self.spacing,
            self.eps,
            cond.entrainment,
            cond.rate_coefficient,
        )
        top = np.zeros((n + 1, n + 1))
        self._reynolds_rows(b, dpa, top)
        theta = {}
        for o, band in theta_bands.items():
            lo, hi = max(0, -o), n - max(0, o)
            if np.any(band[lo:hi]):
                theta[o] = np.zeros(n)
                theta[o][lo:hi] = band[lo:hi]
        fb_p, fb_b = self._complementarity_slopes(fields)
        slope = fb_p * dpa
        return JfoJacobian(
            top=top,
            theta=theta,
            pivot_q=fb_p - slope * np.diagonal(self.kernel),
            pivot_theta=-fb_b,
            asperity_slope=slope,
            kernel=self.kernel,
        )

    def _kernel_flow_arguments(self, cond: Conditions) -> tuple:
        """The grid and flow arguments the residual and Jacobian kernels share: spacings,
        cell widths, upwind weights, ``eps``, ``U`` and the rate coefficient ``a0``."""
        c = self._kernel_constants
        return (
            c.spacing,
            c.volumes,
            c.weight_pos,
            c.weight_neg,
            self.eps,
            float(cond.entrainment),
            float(cond.rate_coefficient),
        )

    def _compiled_jfo_jacobian(self, fields: dict, cond: Conditions) -> JfoJacobian:
        """:meth:`jfo_jacobian` by :func:`kernels.jfo_jacobian_parts`."""
        fb_p, fb_b = self._complementarity_slopes(fields)
        top, bands, pivot_q, pivot_theta, slope = self.kernels.jfo_jacobian_parts(
            fields["p"],
            fields["h"],
            np.ascontiguousarray(fields["theta"]),
            fields["dpa"],
            fb_p,
            fb_b,
            self.kernel,
            self.kernel_diagonal,
            self.load_weights,
            *self._kernel_flow_arguments(cond),
        )
        theta = {o: bands[k] for k, o in enumerate(JFO_SCHUR_THETA_OFFSETS) if bands[k].any()}
        return JfoJacobian(
            top=top,
            theta=theta,
            pivot_q=pivot_q,
            pivot_theta=pivot_theta,
            asperity_slope=slope,
            kernel=self.kernel,
        )

    def _reynolds_rows(self, b: reynolds.ReynoldsBands, dpa: np.ndarray, jac: np.ndarray):
        """Fill the Reynolds rows on ``(Q, H0)`` and the load row of the (N+1)-wide ``jac``
        (zeros) from the bands ``b`` of ``d/dP``, ``d/dH``."""
        n = self.n
        # M = J_H - J_P diag(P_a'): banded (column j of J_P scaled by P_a'_j), stacked (5, N)
        offsets = self._band_offsets
        stacked = np.empty((len(offsets), n))
        m = {o: stacked[k] for k, o in enumerate(offsets)}
        for o, band in b.h.items():
            if o in b.p:
                shifted = np.zeros(n)
                if o >= 0:
                    shifted[: n - o] = dpa[o:]
                else:
                    shifted[-o:] = dpa[: n + o]
                np.subtract(band, b.p[o] * shifted, out=m[o])
            else:
                m[o][:] = band
        # M K as a sparse-times-dense product (one C loop instead of five N² passes), the
        # fixed-pattern CSR matrix refilled
        banded = self._band_matrix
        np.take(stacked.reshape(-1), self._band_take, out=banded.data)
        jac[:n, :n] = banded @ self.kernel
        flat = jac.reshape(-1)
        stride = n + 2
        for o, band in b.p.items():
            lo, hi, start = self._band_diagonals[o]
            flat[start::stride][: hi - lo] += band[lo:hi]
        jac[:n, -1] = sum(m.values())  # row sums of M: dH/dH0 = 1
        jac[-1, :n] = self.load_weights

    def mass_residual_converged(self, residual: np.ndarray, fields: dict) -> bool:
        """JFO stop: the summed cell imbalances are below :data:`JFO_MASS_TOLERANCE` of the
        flows."""
        return self.mass_residual_ratio(residual, fields) <= 1.0

    def mass_residual_ratio(self, residual: np.ndarray, fields: dict) -> float:
        """The summed cell imbalances over :data:`JFO_MASS_TOLERANCE` of the flows (the
        stop of :meth:`mass_residual_converged` is ``<= 1``); ``residual`` and ``fields``
        are :meth:`residual`'s of one state (its face fluxes and content rate are used).

        The interior balances telescope: their sum is the step's mass-balance error
        (in - out - storage), so bounding ``sum |R_i|`` by the largest face flux or storage
        term bounds what :func:`kneetribo.solvers.ehl.balance.mass_balance` reports.
        """
        n = self.n
        h = fields["h"]
        flux, rate = fields["flux"], fields["rate"]  # the residual's face fluxes and d(theta H)/dT
        storage = np.sum(
            reynolds.cell_volumes(self.spacing) * np.broadcast_to(rate, h.shape)[1:-1]
        )
        scale = max(float(np.max(np.abs(flux))), abs(storage), CORRECTION_NORM_FLOOR)
        return float(np.sum(np.abs(residual[1 : n - 1]))) / (JFO_MASS_TOLERANCE * scale)

    def _complementarity_slopes(self, fields: dict) -> tuple[np.ndarray, np.ndarray]:
        """``d phi/d P`` and ``d phi/d b`` of the complementarity rows, the end rows theta = 1."""
        fb_p, fb_b = fields["fb_p"].copy(), fields["fb_b"].copy()
        fb_p[0] = fb_p[-1] = 0.0  # the end rows are theta = 1
        fb_b[0] = fb_b[-1] = -1.0
        return fb_p, fb_b

    def complementarity_pivots(
        self, fields: dict, slopes: tuple[np.ndarray, np.ndarray] | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Diagonals of the JFO complementarity rows on ``Q`` and on ``theta`` (N each);
        ``slopes``: :meth:`_complementarity_slopes` of ``fields`` if at hand."""
        fb_p, fb_b = self._complementarity_slopes(fields) if slopes is None else slopes
        return fb_p * (1.0 - fields["dpa"] * np.diagonal(self.kernel)), -fb_b

    # -- helpers -------------------------------------------------------------------------
    def correction_norm(
        self, correction: np.ndarray, unknowns: np.ndarray, thinnest_film: float | None = None
    ) -> float:
        """Size of a Newton correction relative to the pressure level and the thinnest film."""
        n = self.n
        q_scale = max(float(np.abs(unknowns[:n]).max()), CORRECTION_NORM_FLOOR)
        if thinnest_film is None:
            thinnest_film = float(self.film(unknowns).min())
        h_scale = max(thinnest_film, CORRECTION_NORM_FLOOR)
        size = max(float(np.abs(correction[:n]).max()) / q_scale, abs(correction[-1]) / h_scale)
        if self.jfo:  # the film content is O(1)
            size = max(size, float(np.abs(correction[n : 2 * n]).max()))
        return size

    def asperity_film(self, pressure: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The film ``H`` with ``P_a(H) = pressure`` (> 0) and ``dP_a/dH`` there (rough only).

        ``log F_{5/2}`` (monotone) interpolated inversely on the table's range, then two
        Newton steps.
        """
        target = np.log(pressure / self.asperity_scale)
        lam_grid, log_f = log_f52_grid()
        lam = np.interp(target, log_f, lam_grid)  # log_f ascending (lambda descending)
        for _ in range(2):
            f, df = greenwood_tripp.f52_with_derivative(lam)
            lam = lam - (np.log(f) - target) * f / df
        _, df = greenwood_tripp.f52_with_derivative(lam)
        return lam * self.sigma, self.asperity_scale * df / self.sigma

    def loaded_nodes_system(self, idx: np.ndarray) -> np.ndarray:
        """``[[K_aa, 1], [w_a, 0]]``: the film on the nodes ``idx`` and the load they carry.

        The ``(m + 1)²`` matrix of the unknowns ``(Q_a, H0)`` of a contact whose pressure is
        non-zero on ``idx`` only: rows ``K_aa Q_a + H0`` (the elastic film less the rigid
        gap) and the load ``w_a Q_a`` (trapezoid weights).
        """
        m = idx.size
        system = np.zeros((m + 1, m + 1))
        system[:m, :m] = self.kernel[np.ix_(idx, idx)]
        system[:m, m] = 1.0
        system[m, :m] = self.load_weights[idx]
        return system


def discretise(
    contact: LineContact,
    settings: SolverSettings,
    reference_load_N_per_m: float,
    reference_velocity_m_per_s: float,
    film_hint_m: float | None = None,
    edges: tuple[float, float] = (1.0, 1.0),
) -> LineContactDiscretisation:
    scales = Scales.from_hertz(contact, reference_load_N_per_m, reference_velocity_m_per_s)
    return LineContactDiscretisation(contact, settings, scales, film_hint_m, edges)
