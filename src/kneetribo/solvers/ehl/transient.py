"""The transient solver: :func:`solve_transient`, its stepper (one accepted BDF2 step at a time,
stop statuses, checkpoints) and the BDF helpers.

:class:`TransientStepper` owns the state of a transient run of
:mod:`kneetribo.solvers.ehl` — the accepted history that the variable-step BDF2 rule
and the predictor need, the step-size controller, the reused LU factorisation of the
simplified Newton iteration and the counters — and advances it:

* :meth:`TransientStepper.step` makes attempts (retrying with a smaller step when Newton
  fails or the local error is too large) until one step is accepted or the run cannot go on;
* :meth:`TransientStepper.run` loops until the end of the inputs or a stop criterion
  (``stop_time``, ``stop_wall_time_s``, ``max_steps``, the ``max_attempts`` limit of
  :class:`~kneetribo.solvers.ehl.contact.TimeSettings`) and returns a :class:`RunStatus` —
  a stop is a status, never an exception;
* :meth:`TransientStepper.checkpoint` returns the whole state
  (:class:`~kneetribo.solvers.ehl.checkpoint.StepperCheckpoint`,
  :meth:`StepperCheckpoint.save` writes it atomically as ``.npz``) and
  :meth:`TransientStepper.restart` continues from one: a run interrupted after any accepted
  step and restarted from its checkpoint gives bitwise the same steps as an uninterrupted
  run (the LU factors of the chord iteration are part of the state for that reason).

:func:`solve_transient` is a thin wrapper over this class; a run that stops early is returned
with its status (``TransientSolution.status``), never raised.

The initial state is the steady solution at the first time (with the entrainment floor of
``TimeSettings.minimum_initial_entrainment_fraction``), or an imposed separation with zero
pressure (``initial_separation_m``). Where no steady state exists — no entrainment at all,
or the initial steady solve fails — the run starts from the automatic separation of
:func:`automatic_initial_separation` instead of failing.
"""

from __future__ import annotations

import contextlib
import dataclasses
import enum
import math
import time as _time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from kneetribo.physics import hertz
from kneetribo.solvers.ehl.checkpoint import StepperCheckpoint, contact_from_dict, contact_to_dict
from kneetribo.solvers.ehl.contact import Conditions, LineContact, SolverSettings, TimeSettings
from kneetribo.solvers.ehl.discretisation import (
    CORRECTION_NORM_FLOOR,
    LineContactDiscretisation,
    discretise,
)
from kneetribo.solvers.ehl.grid import automatic_grid, hertz_edge_band
from kneetribo.solvers.ehl.linalg import Factorisation, JfoJacobian, resolve_kernels
from kneetribo.solvers.ehl.newton import newton_chord
from kneetribo.solvers.ehl.results import (
    LOADED_ZONE_FRACTION,
    TransientSolution,
    contact_profiles,
    contact_summary,
)
from kneetribo.solvers.ehl.start import automatic_initial_separation, hertz_guess
from kneetribo.solvers.ehl.steady import solve_steady_state

#: JFO: weight of theta in the local error norm (docs/solver.md, "Tuning constants").
JFO_CONTENT_ERROR_WEIGHT = 1.0

#: BLAS threads while a run steps (None: as they are) (docs/solver.md, "Tuning constants").
RUN_BLAS_THREADS: int | None = 1

#: First step as a fraction of duration/min_steps (docs/solver.md, "Tuning constants").
INITIAL_STEP_FRACTION = 0.1

#: Step factor after a failed Newton iteration (docs/solver.md, "Tuning constants").
FAILED_STEP_FACTOR = 0.25

#: Milne's device for BDF2: LTE ~ 2/11 (corrector - predictor) (docs/solver.md, "Tuning constants").
MILNE_FACTOR = 2.0 / 11.0

#: Safety factor of the step-size controller (docs/solver.md, "Tuning constants").
STEP_SAFETY = 0.9

#: JFO: extrapolated theta clipped to this range (docs/solver.md, "Tuning constants").
JFO_PREDICTOR_CONTENT_RANGE = (0.0, 1.0)

#: Smallest step change after a rejected error test (docs/solver.md, "Tuning constants").
STEP_SHRINK_LIMIT = 0.2

#: Smallest step change after an accepted step (docs/solver.md, "Tuning constants").
STEP_GROWTH_MIN = 0.5

#: Largest step change after an accepted step (docs/solver.md, "Tuning constants").
STEP_GROWTH_MAX = 2.0

#: A step this close to the end is stretched onto it (docs/solver.md, "Tuning constants").
END_SNAP_FRACTION = 1e-9

#: The run is at its end below this fraction left (docs/solver.md, "Tuning constants").
END_TOLERANCE_FRACTION = 1e-12

#: U_ref at least this fraction of max |u_m| (docs/solver.md, "Tuning constants").
MINIMUM_REFERENCE_VELOCITY_FRACTION = 0.1

#: Automatic h0: load at least this of the peak (docs/solver.md, "Tuning constants").
AUTOMATIC_SEPARATION_LOAD_FLOOR_FRACTION = 1e-2

#: Start from h0: asperity fixed-point iterations (docs/solver.md, "Tuning constants").
SEPARATION_ASPERITY_ITERATIONS = 20

#: Start from h0: its relative tolerance (docs/solver.md, "Tuning constants").
SEPARATION_ASPERITY_TOLERANCE = 1e-12


def bdf_coefficients(dt: float, dt_previous: float | None) -> tuple[float, float, float]:
    """``dH/dT ≈ a0 H_{n+1} + a1 H_n + a2 H_{n-1}`` (variable-step BDF2; BDF1 without history)."""
    if dt_previous is None:
        return 1.0 / dt, -1.0 / dt, 0.0
    w = dt / dt_previous
    return (1 + 2 * w) / ((1 + w) * dt), -(1 + w) / dt, w * w / ((1 + w) * dt)


def local_error_norm(
    disc: LineContactDiscretisation,
    corrected: np.ndarray,
    predicted: np.ndarray,
    corrected_fields: dict | None = None,
) -> float:
    """Relative RMS difference of pressure and film (loaded zone) between two states.

    RMS rather than maximum norms: the cavitation boundary moves node by node, so the
    pressure at single nodes next to it is not smooth in time, and a max-norm error estimate
    there would force needlessly small steps without making the fields more accurate.
    ``corrected_fields``: the residual's fields at ``corrected`` if at hand (their film and
    asperity pressure are the ones computed here otherwise, to the bit).
    """
    q = corrected[: disc.n]
    loaded = q > LOADED_ZONE_FRACTION * np.max(q)
    if corrected_fields is None:
        film_c = disc.film(corrected)
        asperity_c = disc.asperity(film_c)[0]
    else:
        film_c, asperity_c = corrected_fields["h"], corrected_fields["pa"]
    film_p = disc.film(predicted)
    h_c, h_p = film_c[loaded], film_p[loaded]
    q_norm = np.linalg.norm(q)
    q_err = np.linalg.norm(q - predicted[: disc.n]) / q_norm
    h_err = np.linalg.norm(h_c - h_p) / np.linalg.norm(h_c)
    # the fluid/asperity split of a smooth total pressure can oscillate on its own where the
    # asperities carry most of the load, so the fluid pressure is checked separately
    p_c = q - asperity_c
    p_p = predicted[: disc.n] - disc.asperity(film_p)[0]
    p_err = np.linalg.norm(p_c - p_p) / q_norm
    if disc.jfo and JFO_CONTENT_ERROR_WEIGHT > 0:  # theta (O(1)), RMS: the fronts move in it
        n = disc.n
        theta_err = (
            JFO_CONTENT_ERROR_WEIGHT
            * np.linalg.norm(corrected[n : 2 * n] - predicted[n : 2 * n])
            / math.sqrt(n)
        )
        return float(max(q_err, h_err, p_err, theta_err))
    return float(max(q_err, h_err, p_err))


def extrapolate(times: list[float], states: list[np.ndarray], t: float) -> np.ndarray:
    """Lagrange extrapolation of the last (up to three) states to time ``t``."""
    ts, zs = times[-3:], states[-3:]
    out = np.zeros_like(zs[-1])
    for i, (ti, zi) in enumerate(zip(ts, zs, strict=True)):
        weight = 1.0
        for j, tj in enumerate(ts):
            if j != i:
                weight *= (t - tj) / (ti - tj)
        out += weight * zi
    return out


#: A stalled run is rerun on 2N-1 nodes up to this (docs/solver.md, "Tuning constants").
STALL_REFINEMENT_MAX_NODES = 801


def solve_transient(
    contact: LineContact,
    time_s,
    load_per_length_N_per_m,
    entrainment_velocity_m_per_s,
    sliding_velocity_m_per_s=None,
    settings: SolverSettings | None = None,
    time_settings: TimeSettings | None = None,
    initial_separation_m: float | None = None,
    progress: Callable[[float], None] | None = None,
    refine_on_stall: bool = True,
) -> TransientSolution:
    """Transient mixed-EHL line contact under time-varying load and entrainment.

    A thin wrapper over :class:`kneetribo.solvers.ehl.transient.TransientStepper` (run to the
    end; stop statuses, wall-time limits and checkpoint/restart are there).

    The inputs are sampled at ``time_s`` and interpolated linearly between samples. The
    entrainment may change sign and pass through zero (pure squeeze); the load must stay
    positive.

    Parameters
    ----------
    contact : LineContact
    time_s : array_like
        Strictly increasing sample times [s].
    load_per_length_N_per_m : array_like
        ``w(t) = F(t)/l`` [N/m], > 0.
    entrainment_velocity_m_per_s : array_like
        ``u_m(t)`` [m/s].
    sliding_velocity_m_per_s : array_like, optional
        ``du(t) = u_fem - u_tib`` [m/s], only carried to the results (friction energy).
    settings, time_settings : optional
    initial_separation_m : float, optional
        Start from the rigid-body separation ``h0`` with zero pressure history instead of the
        steady solution at the first time (used for squeeze-film problems). Without it, where
        no initial steady state exists (no entrainment at all, or the steady solve fails),
        the run starts from :func:`kneetribo.solvers.ehl.start.automatic_initial_separation`
        (said in the result's ``start_note``).
    progress : callable, optional
        Called with the fraction of the time span done after each accepted step (from 0
        again when a stalled run is repeated on a finer grid).
    refine_on_stall : bool
        Where the run stalls (Newton fails at the smallest step), run it again from the start
        on ``2N - 1`` nodes, up to :data:`STALL_REFINEMENT_MAX_NODES`; the result's
        ``start_note`` says so and its ``settings.nodes`` is the grid used. False: return
        at the first stall.

    Returns
    -------
    TransientSolution
        Every accepted step, with the run's ``status``. A run that cannot continue (Newton
        fails even at the smallest step, or the attempt limit is reached) is returned, not
        raised: the steps computed so far with ``completed=False``, its ``status``
        (:class:`RunStatus`) and a ``message`` naming the time and the residuals.
    """
    settings = settings or SolverSettings()
    refinements = []
    while True:
        stepper = TransientStepper(
            contact,
            time_s,
            load_per_length_N_per_m,
            entrainment_velocity_m_per_s,
            sliding_velocity_m_per_s,
            settings=settings,
            time_settings=time_settings,
            initial_separation_m=initial_separation_m,
            progress=progress,
        )
        stepper.run()
        solution = stepper.solution()
        if (
            solution.status != "stalled"
            or not refine_on_stall
            or settings.nodes >= STALL_REFINEMENT_MAX_NODES
        ):
            break
        finer = min(2 * settings.nodes - 1, STALL_REFINEMENT_MAX_NODES)
        refinements.append(
            f"stalled at t = {float(solution.time_s[-1]):.6g} s on {settings.nodes} nodes, "
            f"run again from the start on {finer}"
        )
        settings = replace(settings, nodes=finer)
    if refinements:
        note = "; ".join([n for n in (solution.start_note, *refinements) if n])
        solution = dataclasses.replace(solution, start_note=note)
    return solution


class RunStatus(enum.StrEnum):
    """Where a :class:`TransientStepper` stands (a ``str``: ``status == "completed"``)."""

    RUNNING = "running"
    COMPLETED = "completed"
    STOPPED_TIME = "stopped_time"
    STOPPED_WALL_TIME = "stopped_wall_time"
    STOPPED_STEPS = "stopped_steps"
    STOPPED_MAX_ATTEMPTS = "stopped_max_attempts"
    STALLED = "stalled"

    @property
    def final(self) -> bool:
        """Whether the run cannot be continued (end reached, step limit, stalled)."""
        return self in (RunStatus.COMPLETED, RunStatus.STOPPED_MAX_ATTEMPTS, RunStatus.STALLED)


@dataclass(frozen=True)
class TransientInputs:
    """The sampled inputs of a run (SI), validated; interpolated linearly in time."""

    time_s: np.ndarray
    load_per_length_N_per_m: np.ndarray
    entrainment_velocity_m_per_s: np.ndarray
    sliding_velocity_m_per_s: np.ndarray

    @classmethod
    def from_arrays(cls, time_s, load, entrainment, sliding=None) -> TransientInputs:
        t = np.asarray(time_s, dtype=float)
        w = np.asarray(load, dtype=float)
        u = np.asarray(entrainment, dtype=float)
        du = np.zeros_like(t) if sliding is None else np.asarray(sliding, dtype=float)
        if t.ndim != 1 or t.size < 2 or np.any(np.diff(t) <= 0):
            raise ValueError("time_s must be a strictly increasing sequence of at least 2 samples")
        for name, arr in (("load", w), ("entrainment", u), ("sliding", du)):
            if arr.shape != t.shape or not np.all(np.isfinite(arr)):
                raise ValueError(f"{name} samples must be finite and match time_s")
        if np.any(w <= 0):
            raise ValueError("the load must stay positive")
        return cls(t, w, u, du)


@dataclass
class _History:
    """The mutable state of a run: accepted steps, step-size controller, counters."""

    times: list[float]
    states: list[np.ndarray]
    films: list[np.ndarray]
    iterations: list[int]
    factorisations: list[int]
    rejected: int = 0
    dt: float = 0.0
    dt_previous: float | None = None
    imposed_start: bool = False
    start_note: str = ""
    status: RunStatus = RunStatus.RUNNING
    message: str = ""
    wall_time_s: float = 0.0


class TransientStepper:
    """Transient mixed-EHL run, advanced one accepted step at a time (see the module doc).

    Parameters are those of :func:`kneetribo.solvers.ehl.transient.solve_transient`.
    ``initial_separation_m`` imposes the start (zero pressure, rigid separation ``h0``);
    without it the start is the steady state at the first time, or the automatic separation
    (:func:`automatic_initial_separation`) where that does not exist or does not converge.
    """

    def __init__(
        self,
        contact: LineContact,
        time_s,
        load_per_length_N_per_m,
        entrainment_velocity_m_per_s,
        sliding_velocity_m_per_s=None,
        settings: SolverSettings | None = None,
        time_settings: TimeSettings | None = None,
        initial_separation_m: float | None = None,
        progress: Callable[[float], None] | None = None,
        *,
        _history: _History | None = None,
        _factors: tuple | np.ndarray | None = None,
    ):
        self.contact = contact
        self.settings = settings or SolverSettings()
        self.time_settings = time_settings or TimeSettings()
        self.inputs = TransientInputs.from_arrays(
            time_s, load_per_length_N_per_m, entrainment_velocity_m_per_s, sliding_velocity_m_per_s
        )
        if initial_separation_m is not None and not (
            math.isfinite(initial_separation_m) and initial_separation_m > 0
        ):
            raise ValueError(f"initial separation must be > 0, got {initial_separation_m} m")
        self.initial_separation_m = initial_separation_m
        if self.settings.grid == "auto":  # resolved once: the run (and its checkpoint) says which
            self.settings = dataclasses.replace(
                self.settings, grid=automatic_grid(self.inputs.load_per_length_N_per_m)
            )
        if self.settings.kernels == "auto":  # resolved once, as the grid
            self.settings = dataclasses.replace(
                self.settings, kernels=resolve_kernels(self.settings.kernels)
            )
        self.progress = progress
        self.disc = self._discretisation()
        sc = self.disc.scales
        self._load_scale = sc.pressure_Pa * sc.half_width_m
        self.t0, self.t_end = float(self.inputs.time_s[0]), float(self.inputs.time_s[-1])
        self.span = self.t_end - self.t0
        self.dt_max = self.span / self.time_settings.min_steps
        self.dt_min = self.dt_max * self.time_settings.min_step_fraction
        self.factors = Factorisation(self.disc.kernels)
        if isinstance(_factors, np.ndarray):  # JFO: the Jacobian of the Schur factors
            self.factors.factorise_jfo(JfoJacobian.from_full(_factors, self.disc.kernel))
        elif _factors is not None:
            self.factors.lu, self.factors.row_scale = _factors
        self.history = _history if _history is not None else self._initial_history()

    # -- set-up -----------------------------------------------------------------------------
    def _discretisation(self) -> LineContactDiscretisation:
        """Grid and Hertz scales of the run: the largest load (or ``reference_time_s``)."""
        inp, ts = self.inputs, self.time_settings
        t_in, w_in, u_in = inp.time_s, inp.load_per_length_N_per_m, inp.entrainment_velocity_m_per_s
        i_ref = (
            int(np.argmax(w_in))
            if ts.reference_time_s is None
            else int(np.argmin(np.abs(t_in - ts.reference_time_s)))
        )
        u_max = float(np.max(np.abs(u_in)))
        u_ref = max(abs(float(u_in[i_ref])), MINIMUM_REFERENCE_VELOCITY_FRACTION * u_max)
        if u_ref == 0.0:  # no entrainment at all: time scale from the span
            h_ref = hertz.hertz_line_contact(
                w_in[i_ref], self.contact.radius_m, self.contact.reduced_modulus_Pa
            )
            u_ref = h_ref.half_width_m / (t_in[-1] - t_in[0])
        return discretise(
            self.contact,
            self.settings,
            float(w_in[i_ref]),
            u_ref,
            self.initial_separation_m,
            hertz_edge_band(w_in, float(w_in[i_ref])),
        )

    def conditions_at(self, t: float) -> tuple[float, float]:
        """Dimensionless entrainment ``U`` and load ``W`` at time ``t``."""
        inp, sc = self.inputs, self.disc.scales
        return (
            float(np.interp(t, inp.time_s, inp.entrainment_velocity_m_per_s)) / sc.velocity_m_per_s,
            float(np.interp(t, inp.time_s, inp.load_per_length_N_per_m)) / self._load_scale,
        )

    def _separation_state(self, separation_m: float) -> np.ndarray:
        """The state at rest at a separation: zero fluid pressure, a full film.

        The total pressure is zero, except with JFO cavitation on a rough contact, where it
        is the asperity pressure of the gap it deforms, ``Q = P_a(H0 + X²/2 + K Q)``
        (Newton, :data:`SEPARATION_ASPERITY_ITERATIONS`; zero where the asperities do not
        touch), so that the fluid pressure ``P = Q - P_a`` is zero as the complementarity
        rows need. The penalty model starts from ``Q = 0`` (unchanged, bitwise).
        """
        disc = self.disc
        h0 = separation_m / disc.scales.film_m
        q = np.zeros(disc.n)
        if disc.jfo and disc.asperity_scale > 0.0:
            for _ in range(SEPARATION_ASPERITY_ITERATIONS):
                pa, dpa = disc.asperity(h0 + disc.rigid_gap + disc.kernel @ q)
                change = np.linalg.solve(np.eye(disc.n) - dpa[:, None] * disc.kernel, pa - q)
                q += change
                if np.max(np.abs(change)) <= SEPARATION_ASPERITY_TOLERANCE * max(
                    float(np.max(np.abs(q))), CORRECTION_NORM_FLOOR
                ):
                    break
        return disc.state(q, h0)

    def _initial_history(self) -> _History:
        z, imposed, message = self._initial_state()
        ts = self.time_settings
        return _History(
            times=[self.t0],
            states=[z],
            films=[self.disc.mass_film(z)],
            iterations=[0],
            factorisations=[0],
            dt=self.dt_max if not ts.adaptive else INITIAL_STEP_FRACTION * self.dt_max,
            imposed_start=imposed,
            start_note=message,
        )

    def _initial_state(self) -> tuple[np.ndarray, bool, str]:
        """The start: imposed separation, steady state, or the automatic separation."""
        if self.initial_separation_m is not None:
            return self._separation_state(self.initial_separation_m), True, ""
        disc, ts = self.disc, self.time_settings
        u0, load0 = self.conditions_at(self.t0)
        u_max = float(np.max(np.abs(self.inputs.entrainment_velocity_m_per_s)))
        floor = ts.minimum_initial_entrainment_fraction * u_max / disc.scales.velocity_m_per_s
        u_start = u0 if abs(u0) >= floor else math.copysign(floor, u0 if u0 else 1.0)
        reason = "no entrainment in the inputs"
        if u_start != 0.0 or not self.contact.lubricated:
            cond0 = Conditions(entrainment=u_start, load=load0)
            z, rep0 = solve_steady_state(disc, hertz_guess(disc, load0, abs(u_start)), cond0)
            if rep0.converged:
                return z, False, ""
            reason = f"the initial steady state did not converge ({rep0.message})"
        w = self.inputs.load_per_length_N_per_m
        w0 = max(float(w[0]), AUTOMATIC_SEPARATION_LOAD_FLOOR_FRACTION * float(np.max(w)))
        h0 = automatic_initial_separation(self.contact, w0, u_start * disc.scales.velocity_m_per_s)
        note = f"started from the automatic separation h0 = {h0:.4g} m: {reason}"
        return self._separation_state(h0), True, note

    # -- state ------------------------------------------------------------------------------
    @property
    def status(self) -> RunStatus:
        return self.history.status

    @property
    def time_s(self) -> float:
        """Time of the last accepted step [s]."""
        return self.history.times[-1]

    @property
    def attempts(self) -> int:
        """Step attempts so far (accepted + retried)."""
        return len(self.history.times) - 1 + self.history.rejected

    @property
    def at_end(self) -> bool:
        return self.history.times[-1] >= self.t_end - END_TOLERANCE_FRACTION * self.span

    # -- stepping ---------------------------------------------------------------------------
    def step(self) -> bool:
        """Advance one accepted step; False (with :attr:`status` saying why) if none was."""
        hist = self.history
        if hist.status.final:
            return False
        if hist.status != RunStatus.RUNNING:  # resuming after a stop: its message is stale
            hist.status, hist.message = RunStatus.RUNNING, ""
        while True:
            if self.at_end:
                hist.status = RunStatus.COMPLETED
                return False
            if self.attempts >= self.time_settings.max_attempts:
                hist.status = RunStatus.STOPPED_MAX_ATTEMPTS
                hist.message = (
                    f"transient EHL solve stopped at t = {hist.times[-1]:.6g} s: step limit of "
                    f"{self.time_settings.max_attempts} attempts reached ({hist.rejected} retried)"
                )
                return False
            accepted = self._attempt()
            if accepted or hist.status.final:
                return accepted

    def _predictor_history(self) -> tuple[list[float], list[np.ndarray]]:
        # an imposed initial separation is no solution of the equations: never extrapolate
        # from it
        first = 1 if self.history.imposed_start else 0
        return self.history.times[first:], self.history.states[first:]

    def _attempt(self) -> bool:
        """One attempt at the current step size; True if accepted, else the step shrinks."""
        hist, ts, disc = self.history, self.time_settings, self.disc
        t_n = hist.times[-1]
        dt = min(hist.dt, self.dt_max, self.t_end - t_n)
        if self.t_end - (t_n + dt) < END_SNAP_FRACTION * self.span:
            dt = self.t_end - t_n
        hist.dt = dt
        t_new = t_n + dt
        cond = self._step_conditions(t_new, dt)
        history_times, history_states = self._predictor_history()
        # the quadratic extrapolation is both the predictor and the error estimate's reference
        extrapolated = (
            extrapolate(history_times, history_states, t_new)
            if len(history_states) >= 2
            else None
        )
        if disc.jfo and extrapolated is not None:  # the content's range, see the constant
            content = extrapolated[disc.n : 2 * disc.n]
            np.clip(content, *JFO_PREDICTOR_CONTENT_RANGE, out=content)
        z_pred = extrapolated if extrapolated is not None else hist.states[-1]
        if not np.min(disc.film(z_pred)) > 0:
            z_pred = hist.states[-1]
        z_new, rep = newton_chord(
            disc, z_pred, cond, self.factors, ts.max_chord_iterations, ts.newton_tolerance
        )
        if not rep.converged:
            self._newton_failed(z_new, cond, rep, t_new)
            return False
        error_ratio = 0.0
        if ts.adaptive and len(history_states) >= 3:
            error = local_error_norm(disc, z_new, extrapolated, rep.state_fields)
            error_ratio = MILNE_FACTOR * error / ts.relative_tolerance
            if error_ratio > 1.0 and dt > self.dt_min:
                hist.rejected += 1
                factor = max(STEP_SHRINK_LIMIT, STEP_SAFETY * error_ratio ** (-1.0 / 3.0))
                hist.dt = max(dt * factor, self.dt_min)
                return False
        self._accept(t_new, z_new, rep, error_ratio)
        return True

    def _step_conditions(self, t_new: float, dt: float) -> Conditions:
        """Operating conditions and BDF2 history of the step to ``t_new``."""
        hist, sc = self.history, self.disc.scales
        step = dt / sc.time_s
        step_previous = None if hist.dt_previous is None else hist.dt_previous / sc.time_s
        a0, a1, a2 = bdf_coefficients(step, step_previous)
        history = a1 * hist.films[-1] + (a2 * hist.films[-2] if a2 else 0.0)
        u_new, load_new = self.conditions_at(t_new)
        return Conditions(u_new, load_new, a0, history)

    def _newton_failed(self, z_new, cond, rep, t_new: float) -> None:
        hist = self.history
        self.factors.clear()
        hist.rejected += 1
        if hist.dt <= self.dt_min or not self.time_settings.adaptive:
            r, _ = self.disc.residual(z_new, cond)
            hist.status = RunStatus.STALLED
            hist.message = (
                f"transient EHL solve stopped at t = {t_new:.6g} s (step {hist.dt:.3g} s): "
                f"{rep.message}; last correction {rep.last_correction:.3g}, "
                f"max Reynolds residual {np.max(np.abs(r[:-1])):.3g}, "
                f"load-balance residual {abs(r[-1]):.3g}"
            )
            return
        hist.dt = max(FAILED_STEP_FACTOR * hist.dt, self.dt_min)

    def _accept(self, t_new: float, z_new: np.ndarray, rep, error_ratio: float) -> None:
        hist = self.history
        hist.times.append(t_new)
        hist.states.append(z_new)
        hist.films.append(self.disc.mass_film(z_new, rep.state_fields))
        hist.iterations.append(rep.iterations)
        hist.factorisations.append(rep.factorisations)
        hist.dt_previous = hist.dt
        if self.time_settings.adaptive:
            growth = (
                STEP_GROWTH_MAX
                if error_ratio == 0
                else min(STEP_GROWTH_MAX, STEP_SAFETY * error_ratio ** (-1.0 / 3.0))
            )
            hist.dt = hist.dt * max(STEP_GROWTH_MIN, growth)
        if self.at_end:
            hist.status = RunStatus.COMPLETED
        if self.progress is not None:
            self.progress((t_new - self.t0) / self.span)

    def run(
        self,
        stop_time: float | None = None,
        stop_wall_time_s: float | None = None,
        max_steps: int | None = None,
    ) -> RunStatus:
        """Step until the end of the inputs or a stop criterion; returns the status.

        ``stop_time`` [s] stops after the first accepted step at or beyond it (steps are not
        shortened to land on it, so that stopping and restarting changes nothing);
        ``stop_wall_time_s`` stops once this call has taken that long; ``max_steps`` after
        that many accepted steps in this call. ``TimeSettings.max_attempts`` bounds the
        attempts of the whole run. A stopped run continues with another :meth:`run`.
        BLAS runs on :data:`RUN_BLAS_THREADS` threads meanwhile.
        """
        blas = (
            threadpool_limits(limits=RUN_BLAS_THREADS, user_api="blas")
            if RUN_BLAS_THREADS is not None
            else contextlib.nullcontext()
        )
        with blas:
            self._run_steps(stop_time, stop_wall_time_s, max_steps)
        return self.history.status

    def _run_steps(
        self, stop_time: float | None, stop_wall_time_s: float | None, max_steps: int | None
    ) -> None:
        start = _time.perf_counter()
        hist = self.history
        taken = 0
        try:
            while not hist.status.final:
                if stop_time is not None and hist.times[-1] >= stop_time and not self.at_end:
                    hist.status = RunStatus.STOPPED_TIME
                    break
                if max_steps is not None and taken >= max_steps:
                    hist.status = RunStatus.STOPPED_STEPS
                    break
                elapsed = _time.perf_counter() - start
                if stop_wall_time_s is not None and elapsed >= stop_wall_time_s:
                    hist.status = RunStatus.STOPPED_WALL_TIME
                    hist.message = (
                        f"transient EHL solve stopped at t = {hist.times[-1]:.6g} s: wall-time "
                        f"limit of {stop_wall_time_s:g} s reached"
                    )
                    break
                if self.step():
                    taken += 1
        finally:
            hist.wall_time_s += _time.perf_counter() - start

    # -- results ----------------------------------------------------------------------------
    def solution(self) -> TransientSolution:
        """The accepted steps so far as a :class:`TransientSolution`."""
        hist, inp = self.history, self.inputs
        t_arr = np.asarray(hist.times)
        w_arr = np.interp(t_arr, inp.time_s, inp.load_per_length_N_per_m)
        u_arr = np.interp(t_arr, inp.time_s, inp.entrainment_velocity_m_per_s)
        du_arr = np.interp(t_arr, inp.time_s, inp.sliding_velocity_m_per_s)
        states = np.vstack(hist.states)
        prof = contact_profiles(self.disc, states)
        content = states[:, self.disc.n : 2 * self.disc.n] if self.disc.jfo else None
        return TransientSolution(
            contact=self.contact,
            settings=self.settings,
            time_settings=self.time_settings,
            scales=self.disc.scales,
            time_s=t_arr,
            load_per_length_N_per_m=w_arr,
            entrainment_velocity_m_per_s=u_arr,
            sliding_velocity_m_per_s=du_arr,
            profiles=prof,
            summary=contact_summary(self.disc, prof, w_arr, u_arr, content),
            newton_iterations=np.asarray(hist.iterations),
            factorisations=np.asarray(hist.factorisations),
            rejected_steps=hist.rejected,
            completed=hist.status == RunStatus.COMPLETED,
            message=hist.message if hist.status != RunStatus.COMPLETED else "",
            status=hist.status.value,
            start_note=hist.start_note,
            film_content=content,
        )

    # -- checkpoint / restart ---------------------------------------------------------------
    def checkpoint(self) -> StepperCheckpoint:
        """The full state (a copy): restart from it with :meth:`restart`."""
        hist = self.history
        config = {
            "contact": contact_to_dict(self.contact),
            "settings": dataclasses.asdict(self.settings),
            "time_settings": dataclasses.asdict(self.time_settings),
            "initial_separation_m": self.initial_separation_m,
            "rejected": hist.rejected,
            "dt": hist.dt,
            "dt_previous": hist.dt_previous,
            "imposed_start": hist.imposed_start,
            "start_note": hist.start_note,
            "status": hist.status.value,
            "message": hist.message,
            "wall_time_s": hist.wall_time_s,
        }
        arrays = {
            "input_time_s": self.inputs.time_s,
            "input_load_per_length_N_per_m": self.inputs.load_per_length_N_per_m,
            "input_entrainment_velocity_m_per_s": self.inputs.entrainment_velocity_m_per_s,
            "input_sliding_velocity_m_per_s": self.inputs.sliding_velocity_m_per_s,
            "times": np.asarray(hist.times),
            "states": np.vstack(hist.states),
            "iterations": np.asarray(hist.iterations),
            "factorisations": np.asarray(hist.factorisations),
        }
        if self.factors.schur is not None:  # factored again on restart: the same bits
            arrays["jfo_jacobian"] = self.factors.schur["parts"].full()
        elif self.factors.lu is not None:
            arrays["lu"], arrays["pivots"] = self.factors.lu
            arrays["row_scale"] = self.factors.row_scale
        return StepperCheckpoint(config, {k: np.array(v, copy=True) for k, v in arrays.items()})

    def save(self, path) -> Path:
        """Write :meth:`checkpoint` to ``path`` (``.npz``, atomically); returns the path."""
        return self.checkpoint().save(path)

    @classmethod
    def restart(
        cls, checkpoint, progress: Callable[[float], None] | None = None
    ) -> TransientStepper:
        """A stepper continuing from a :class:`StepperCheckpoint` or a saved ``.npz`` path."""
        if not isinstance(checkpoint, StepperCheckpoint):
            checkpoint = StepperCheckpoint.load(checkpoint)
        c, a = checkpoint.config, checkpoint.arrays
        states = [row.copy() for row in a["states"]]
        history = _History(
            times=[float(t) for t in a["times"]],
            states=states,
            films=[],
            iterations=[int(i) for i in a["iterations"]],
            factorisations=[int(i) for i in a["factorisations"]],
            rejected=int(c["rejected"]),
            dt=float(c["dt"]),
            dt_previous=None if c["dt_previous"] is None else float(c["dt_previous"]),
            imposed_start=bool(c["imposed_start"]),
            start_note=c["start_note"],
            status=RunStatus(c["status"]),
            message=c["message"],
            wall_time_s=float(c["wall_time_s"]),
        )
        factors = None
        if "jfo_jacobian" in a:
            factors = a["jfo_jacobian"].copy()
        elif "lu" in a:
            factors = ((a["lu"].copy(), a["pivots"].copy()), a["row_scale"].copy())
        stepper = cls(
            contact_from_dict(c["contact"]),
            a["input_time_s"],
            a["input_load_per_length_N_per_m"],
            a["input_entrainment_velocity_m_per_s"],
            a["input_sliding_velocity_m_per_s"],
            settings=SolverSettings(**c["settings"]),
            time_settings=TimeSettings(**c["time_settings"]),
            initial_separation_m=c["initial_separation_m"],
            progress=progress,
            _history=history,
            _factors=factors,
        )
        history.films = [stepper.disc.mass_film(z) for z in states]
        return stepper
