"""Dense, slow, obviously correct reference solver of the discrete mixed-EHL line contact.

A test oracle (and the baseline of ``benchmarks/speed/ehl.py``) for :mod:`kneetribo.solvers.ehl`.
It solves *the same discrete equations* as the fast solver, written independently of that
module's internals and with no speed tricks:

- unknowns: the fluid pressure ``P_i`` and the film ``H_i`` at the ``N`` nodes of a uniform
  grid and the rigid-body separation ``H0`` (``2N + 1`` unknowns);
- equations, one explicit Python loop each:

  * Reynolds (finite volume) at every interior node ``i``::

        Phi_{i+1/2} - Phi_{i-1/2} - dX dH_i/dT - penalty * min(P_i, 0)~ = 0,
        Phi_{f} = eps (H_f³ + H_{f+1}³)/2 (P_{f+1} - P_f)/dX - U H_up(f),

    with the second-order upwind Couette film ``H_up(f) = (3 H_f - H_{f-1})/2`` for
    ``U >= 0`` (first-order ``H_0`` on the first face; mirrored for ``U < 0``) and
    ``min(P, 0)~`` the C¹ rounding of :func:`kneetribo.physics.reynolds.negative_part`;
    ``P = 0`` at both ends; a dry contact has ``P = 0`` everywhere;
  * film at every node: ``H_i - H0 - X_i²/2 - sum_j K_ij (P_j + P_a(H_j)) = 0``, with
    ``K_ij = -(1/pi) * integral over cell j of ln|X_i - S| dS`` in closed form, assembled in a
    double loop;
  * load balance (trapezoid rule): ``sum_j w_j (P_j + P_a(H_j)) = W``;

- the Greenwood–Tripp asperity pressure ``P_a = A F_{5/2}(H / Sigma)`` from the closed form
  ``F_{5/2}(lambda) = Gamma(7/2)/sqrt(2 pi) exp(-lambda²/4) D_{-7/2}(lambda)``
  (parabolic cylinder function, :func:`scipy.special.pbdv`), not from a table;
- Newton's method with a forward-difference Jacobian built column by column, damped so that
  no step thins the film by more than 75 %; if Newton fails from the Hertzian start, a
  pseudo-transient continuation (backward Euler in pseudo-time with growing steps) first;
- in time, constant-step BDF2 started with one backward-Euler step.

Variables are dimensionless on the Hertz values of the reference load ``w_ref`` and speed
``u_ref`` (same rule as the fast solver, so the grids and the scaled equations coincide):
``X = x/a``, ``P = p/p_H``, ``H = h R/a²``, ``T = t u_ref/a``, ``a = sqrt(8 w R/(pi E'))``,
``p_H = sqrt(w E'/(2 pi R))``, ``eps = a³ p_H/(12 eta R² u_ref)``, ``W = w/(p_H a)``.

The cost is O(N³) per Newton iteration with ~2N residual evaluations in Python loops: use it on
grids of at most a few hundred nodes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.special import gamma, pbdv

from kneetribo.physics.film_thickness import moes_central_film_thickness_m
from kneetribo.physics.reynolds import PENALTY_ROUNDING

#: Default cavitation penalty (same default as ``SolverSettings.cavitation_penalty``).
DEFAULT_PENALTY = 1e2


def f52_closed_form(film_parameter: float) -> float:
    """``F_{5/2}(lambda) = Gamma(7/2)/sqrt(2 pi) exp(-lambda²/4) D_{-7/2}(lambda)``.

    From ``integral_0^inf t^(nu-1) exp(-t²/2 - lambda t) dt = Gamma(nu) exp(lambda²/4)
    D_{-nu}(lambda)`` (Gradshteyn & Ryzhik 3.462.1) with ``nu = 7/2``. Exact in theory;
    scipy's ``pbdv`` delivers ~1e-14 relative except near ``lambda = 5.7-6.2`` (up to 3.4e-9,
    measured against a high-resolution quadrature). Beyond ``lambda = 38`` the value is below
    the smallest double and returned as 0.
    """
    lam = float(film_parameter)
    if lam > 38.0:
        return 0.0
    d, _ = pbdv(-3.5, lam)
    return float(gamma(3.5) / math.sqrt(2.0 * math.pi) * math.exp(-0.25 * lam * lam) * d)


def _rounded_negative_part(p: float) -> float:
    """C¹ rounding of ``min(p, 0)`` over the width ``w = PENALTY_ROUNDING``.

    ``p + w/2`` below ``-w``, ``-p²/(2w)`` on ``[-w, 0]``, 0 above (same function as
    :func:`kneetribo.physics.reynolds.negative_part`, written out for one value).
    """
    w = PENALTY_ROUNDING
    if p < -w:
        return p + 0.5 * w
    if p < 0.0:
        return -0.5 * p * p / w
    return 0.0


def _cell_log_integral(u_low: float, u_high: float) -> float:
    """``integral_{u_low}^{u_high} ln|u| du`` with the antiderivative ``u ln|u| - u``."""

    def antiderivative(u: float) -> float:
        return (u * math.log(abs(u)) if u != 0.0 else 0.0) - u

    return antiderivative(u_high) - antiderivative(u_low)


def influence_matrix(x: np.ndarray) -> np.ndarray:
    """``K_ij = -(1/pi) * integral_{X_j - dX/2}^{X_j + dX/2} ln|X_i - S| dS`` (double loop)."""
    n = x.size
    dx = float(x[1] - x[0])
    k = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            # substitute u = X_i - S: S = X_j + dX/2 gives u = X_i - X_j - dX/2
            k[i, j] = -_cell_log_integral(x[i] - x[j] - 0.5 * dx, x[i] - x[j] + 0.5 * dx) / math.pi
    return k


@dataclass(frozen=True)
class ReferenceScales:
    """Hertz values of the reference load and speed (SI)."""

    half_width_m: float
    pressure_Pa: float
    film_m: float
    velocity_m_per_s: float

    @property
    def time_s(self) -> float:
        return self.half_width_m / self.velocity_m_per_s


class ReferenceProblem:
    """The dense discrete equations of one contact on one grid (see the module docstring)."""

    def __init__(self, contact, reference_load, reference_velocity, nodes, domain, penalty):
        r, e_red, eta = contact.radius_m, contact.reduced_modulus_Pa, contact.viscosity_Pa_s
        a = math.sqrt(8.0 * reference_load * r / (math.pi * e_red))
        p_h = math.sqrt(reference_load * e_red / (2.0 * math.pi * r))
        self.scales = ReferenceScales(a, p_h, a * a / r, float(reference_velocity))
        self.contact = contact
        self.n = int(nodes)
        self.x = np.linspace(float(domain[0]), float(domain[1]), self.n)
        self.dx = float(self.x[1] - self.x[0])
        self.penalty = float(penalty)
        self.eps = a**3 * p_h / (12.0 * eta * r * r * reference_velocity)
        self.k = influence_matrix(self.x) if contact.elastic else np.zeros((self.n, self.n))
        self.weights = np.full(self.n, self.dx)
        self.weights[0] = self.weights[-1] = 0.5 * self.dx
        rough = contact.roughness_rms_m > 0 and contact.asperity is not None
        if rough:
            par = contact.asperity
            coefficient = (
                16.0
                * math.sqrt(2.0)
                / 15.0
                * math.pi
                * par.density_radius_roughness**2
                * math.sqrt(par.roughness_over_radius)
            )
            johnson_modulus = 0.5 * e_red  # E* = E'/2
            self.asperity_scale = coefficient * johnson_modulus / p_h
            self.sigma = contact.roughness_rms_m / self.scales.film_m
        else:
            self.asperity_scale = 0.0
            self.sigma = 1.0

    # -- pieces ----------------------------------------------------------------------------
    def split(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        n = self.n
        return z[:n], z[n : 2 * n], float(z[2 * n])

    def asperity_pressure(self, film: np.ndarray) -> np.ndarray:
        out = np.zeros(self.n)
        if self.asperity_scale > 0.0:
            for i in range(self.n):
                out[i] = self.asperity_scale * f52_closed_form(film[i] / self.sigma)
        return out

    def upwind_film(self, film: np.ndarray, f: int, u: float) -> float:
        """Couette film on face ``f`` (between nodes ``f`` and ``f+1``)."""
        n = self.n
        if u >= 0.0:
            return film[0] if f == 0 else 1.5 * film[f] - 0.5 * film[f - 1]
        return film[n - 1] if f == n - 2 else 1.5 * film[f + 1] - 0.5 * film[f + 2]

    def residual(self, z, entrainment, load, rate_coefficient=0.0, rate_history=None):
        """Residual (2N+1) of Reynolds / boundary rows, film rows and the load row.

        The film rate is ``dH_i/dT = rate_coefficient * H_i + rate_history[i]``.
        """
        n, dx, eps, u = self.n, self.dx, self.eps, entrainment
        p, h, h0 = self.split(z)
        pa = self.asperity_pressure(h)
        res = np.zeros(2 * n + 1)
        # Reynolds: mass balance of each interior node's control volume
        if self.contact.lubricated:
            flux = np.zeros(n - 1)
            for f in range(n - 1):
                h3 = 0.5 * (h[f] ** 3 + h[f + 1] ** 3)
                flux[f] = eps * h3 * (p[f + 1] - p[f]) / dx - u * self.upwind_film(h, f, u)
            res[0] = p[0]
            res[n - 1] = p[n - 1]
            for i in range(1, n - 1):
                rate = rate_coefficient * h[i]
                if rate_history is not None:
                    rate += rate_history[i]
                res[i] = (
                    flux[i] - flux[i - 1] - dx * rate - self.penalty * _rounded_negative_part(p[i])
                )
        else:
            for i in range(n):
                res[i] = p[i]
        # film: rigid gap + deformation under the total pressure
        total = p + pa
        deformation = self.k @ total
        for i in range(n):
            res[n + i] = h[i] - h0 - 0.5 * self.x[i] ** 2 - deformation[i]
        # load balance
        res[2 * n] = sum(self.weights[j] * total[j] for j in range(n)) - load
        return res

    def jacobian(self, z, *args) -> np.ndarray:
        """Forward-difference Jacobian, one column per unknown."""
        base = self.residual(z, *args)
        jac = np.zeros((z.size, z.size))
        for j in range(z.size):
            step = 1e-7 * max(abs(z[j]), 1e-3)
            zp = z.copy()
            zp[j] += step
            jac[:, j] = (self.residual(zp, *args) - base) / step
        return jac

    def hertz_start(self, load: float, film_guess: float) -> np.ndarray:
        """Hertz pressure for the load ``W`` and the film it gives with central film guess."""
        n = self.n
        half_width = math.sqrt(2.0 * load / math.pi)  # W = (pi/2) b², P_max = b
        p = np.zeros(n)
        for i in range(1, n - 1):
            s = 1.0 - (self.x[i] / half_width) ** 2
            p[i] = half_width * math.sqrt(s) if s > 0 else 0.0
        deformation = self.k @ p
        centre = int(np.argmin(np.abs(self.x)))
        h0 = film_guess - deformation[centre]
        h = h0 + 0.5 * self.x**2 + deformation
        h = np.maximum(h, film_guess)
        if not self.contact.lubricated:
            p = np.zeros(n)  # dry: the asperities carry everything
        return np.concatenate([p, h, [h0]])

    # -- Newton ----------------------------------------------------------------------------
    def newton(self, z, args, max_iterations=60, tol=1e-11):
        """Damped Newton; returns ``(z, converged, iterations)``."""
        n = self.n
        for it in range(1, max_iterations + 1):
            res = self.residual(z, *args)
            if not np.all(np.isfinite(res)):
                return z, False, it
            jac = self.jacobian(z, *args)
            row = np.max(np.abs(jac), axis=1)
            try:
                dz = np.linalg.solve(jac / row[:, None], res / row)
            except np.linalg.LinAlgError:
                return z, False, it
            _, h, _ = self.split(z)
            dh = -dz[n : 2 * n]
            damping = 1.0
            for i in range(n):
                if dh[i] < 0.0:
                    damping = min(damping, 0.75 * h[i] / -dh[i])
            z = z - damping * dz
            p, h, _ = self.split(z)
            size = max(
                float(np.max(np.abs(dz[:n]))) / max(float(np.max(np.abs(p))), 1e-12),
                float(np.max(np.abs(dz[n:]))) / float(np.min(h)),
            )
            if damping == 1.0 and size < tol:
                return z, True, it
        return z, False, max_iterations

    def solve_steady(self, z0, entrainment, load):
        """Newton from ``z0``; pseudo-transient continuation first if that fails."""
        args = (entrainment, load)
        z, ok, its = self.newton(z0.copy(), args, max_iterations=30)
        if ok:
            return z, its
        total = its
        z = z0.copy()
        dtau = 1e-2
        while dtau < 1e7:
            h_old = z[self.n : 2 * self.n].copy()
            step_args = (entrainment, load, 1.0 / dtau, -h_old / dtau)
            z_new, ok, its = self.newton(z.copy(), step_args, max_iterations=15, tol=1e-9)
            total += its
            if not ok:
                dtau /= 16.0
                if dtau < 1e-8:
                    raise RuntimeError("reference steady solve: continuation stalled")
                continue
            z = z_new
            dtau *= 4.0
        z, ok, its = self.newton(z, args)
        if not ok:
            raise RuntimeError("reference steady solve did not converge")
        return z, total + its

    # -- output ----------------------------------------------------------------------------
    def dimensional(self, z: np.ndarray) -> dict[str, np.ndarray]:
        p, h, h0 = self.split(z)
        sc = self.scales
        centre = int(np.argmin(np.abs(self.x)))
        return {
            "x_m": self.x * sc.half_width_m,
            "p_Pa": p * sc.pressure_Pa,
            "p_a_Pa": self.asperity_pressure(h) * sc.pressure_Pa,
            "h_m": h * sc.film_m,
            "h0_m": h0 * sc.film_m,
            "h_c_m": h[centre] * sc.film_m,
        }


@dataclass(frozen=True)
class ReferenceSteady:
    """Steady reference solution (SI): pressures, film, separation and central film."""

    x_m: np.ndarray
    p_Pa: np.ndarray
    p_a_Pa: np.ndarray
    h_m: np.ndarray
    h0_m: float
    h_c_m: float
    iterations: int


@dataclass(frozen=True)
class ReferenceTransient:
    """Fixed-step transient reference solution (SI); arrays have shape ``(steps+1, N)``."""

    time_s: np.ndarray
    x_m: np.ndarray
    p_Pa: np.ndarray
    p_a_Pa: np.ndarray
    h_m: np.ndarray
    h0_m: np.ndarray
    h_c_m: np.ndarray


def _film_guess(contact, w, u, problem: ReferenceProblem) -> float:
    guess = (
        moes_central_film_thickness_m(
            w, u, contact.viscosity_Pa_s, contact.radius_m, contact.reduced_modulus_Pa
        )
        if contact.lubricated and u != 0
        else 0.0
    )
    guess /= problem.scales.film_m
    if problem.asperity_scale > 0:
        guess = max(guess, 2.0 * problem.sigma)
    return max(guess, 1e-6)


def reference_steady(
    contact,
    w: float,
    u_m: float,
    nodes: int,
    domain: tuple[float, float] = (-4.0, 4.0),
    penalty: float = DEFAULT_PENALTY,
) -> ReferenceSteady:
    """Steady solution under load ``w`` [N/m] and entrainment ``u_m`` [m/s] (``u_m != 0``
    unless dry), on ``nodes`` nodes over ``domain`` in units of the Hertz half-width.

    Scaled like :func:`kneetribo.solvers.ehl.steady.solve_steady`: Hertz values of ``w`` and
    ``u_ref = |u_m|`` (1 m/s for a dry contact), so that ``U = sign(u_m)`` and ``W = pi/2``.
    """
    u_ref = abs(u_m) if u_m != 0 else 1.0
    prob = ReferenceProblem(contact, w, u_ref, nodes, domain, penalty)
    entrainment = u_m / u_ref
    load = w / (prob.scales.pressure_Pa * prob.scales.half_width_m)
    z0 = prob.hertz_start(load, _film_guess(contact, w, u_m, prob))
    z, its = prob.solve_steady(z0, entrainment, load)
    out = prob.dimensional(z)
    return ReferenceSteady(iterations=its, **out)


def reference_transient(
    contact,
    time_s,
    load_per_length_N_per_m,
    entrainment_velocity_m_per_s,
    steps: int,
    nodes: int,
    domain: tuple[float, float] = (-4.0, 4.0),
    penalty: float = DEFAULT_PENALTY,
    initial_separation_m: float | None = None,
    minimum_initial_entrainment_fraction: float = 0.05,
) -> ReferenceTransient:
    """Constant-step BDF2 (BDF1 first step) over the span of ``time_s`` in ``steps`` steps.

    Inputs are interpolated linearly between the samples. Scaled like
    :func:`kneetribo.solvers.ehl.transient.solve_transient`: Hertz values at the sample of the
    largest load, ``u_ref = max(|u_m(t_ref)|, 0.1 max|u_m|)`` (``a/span`` without any
    entrainment). The initial state is the steady solution at the first time (entrainment
    raised to ``minimum_initial_entrainment_fraction * max|u_m|`` if smaller), or, with
    ``initial_separation_m``, zero pressure at the rigid separation ``h0``.
    """
    t_in = np.asarray(time_s, dtype=float)
    w_in = np.asarray(load_per_length_N_per_m, dtype=float)
    u_in = np.asarray(entrainment_velocity_m_per_s, dtype=float)
    i_ref = int(np.argmax(w_in))
    u_max = float(np.max(np.abs(u_in)))
    u_ref = max(abs(float(u_in[i_ref])), 0.1 * u_max)
    if u_ref == 0.0:
        a_ref = math.sqrt(
            8.0 * w_in[i_ref] * contact.radius_m / (math.pi * contact.reduced_modulus_Pa)
        )
        u_ref = a_ref / (t_in[-1] - t_in[0])
    prob = ReferenceProblem(contact, float(w_in[i_ref]), u_ref, nodes, domain, penalty)
    sc = prob.scales
    w_scale = sc.pressure_Pa * sc.half_width_m
    n = prob.n

    def conditions(t: float) -> tuple[float, float]:
        return (
            float(np.interp(t, t_in, u_in)) / sc.velocity_m_per_s,
            float(np.interp(t, t_in, w_in)) / w_scale,
        )

    t0, span = float(t_in[0]), float(t_in[-1] - t_in[0])
    times = t0 + span * np.arange(steps + 1) / steps
    u0, load0 = conditions(t0)
    if initial_separation_m is not None:
        h0 = initial_separation_m / sc.film_m
        z = np.concatenate([np.zeros(n), h0 + 0.5 * prob.x**2, [h0]])
    else:
        floor = minimum_initial_entrainment_fraction * u_max / sc.velocity_m_per_s
        u_start = u0 if abs(u0) >= floor else math.copysign(floor, u0 if u0 else 1.0)
        w0 = load0 * w_scale
        z0 = prob.hertz_start(load0, _film_guess(contact, w0, u_start * u_ref, prob))
        z, _ = prob.solve_steady(z0, u_start, load0)
    states = [z]
    dt = span / steps / sc.time_s
    for k in range(1, steps + 1):
        u, load = conditions(float(times[k]))
        h_n = states[-1][n : 2 * n]
        if k == 1:  # backward Euler
            a0, history = 1.0 / dt, -h_n / dt
        else:  # BDF2, constant step: dH/dT = (3 H - 4 H_n + H_{n-1}) / (2 dT)
            h_nm1 = states[-2][n : 2 * n]
            a0, history = 1.5 / dt, (-2.0 * h_n + 0.5 * h_nm1) / dt
        z, ok, _ = prob.newton(states[-1].copy(), (u, load, a0, history), max_iterations=40)
        if not ok:
            raise RuntimeError(f"reference transient: Newton failed at step {k}")
        states.append(z)
    outs = [prob.dimensional(s) for s in states]
    return ReferenceTransient(
        time_s=times,
        x_m=outs[0]["x_m"],
        p_Pa=np.array([o["p_Pa"] for o in outs]),
        p_a_Pa=np.array([o["p_a_Pa"] for o in outs]),
        h_m=np.array([o["h_m"] for o in outs]),
        h0_m=np.array([o["h0_m"] for o in outs]),
        h_c_m=np.array([o["h_c_m"] for o in outs]),
    )
