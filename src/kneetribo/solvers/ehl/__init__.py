"""Mixed-EHL line contact of one knee compartment: steady and transient solvers.

One job per module: :mod:`~kneetribo.solvers.ehl.contact` (the contact, settings and
scales), :mod:`~kneetribo.solvers.ehl.grid` (grids and domains),
:mod:`~kneetribo.solvers.ehl.discretisation` (residual and Jacobian),
:mod:`~kneetribo.solvers.ehl.linalg` (factorisations), :mod:`~kneetribo.solvers.ehl.start`
(initial guesses), :mod:`~kneetribo.solvers.ehl.newton`, :mod:`~kneetribo.solvers.ehl.steady`,
:mod:`~kneetribo.solvers.ehl.transient` (the stepper), :mod:`~kneetribo.solvers.ehl.checkpoint`,
:mod:`~kneetribo.solvers.ehl.results`,
the compiled :mod:`~kneetribo.solvers.ehl.kernels`, :mod:`~kneetribo.solvers.ehl.balance` and
the dense :mod:`~kneetribo.solvers.ehl.reference` solver. The public solver API is re-exported
here.
"""

from kneetribo.solvers.ehl.checkpoint import StepperCheckpoint
from kneetribo.solvers.ehl.contact import (
    STEADY_DEFAULT_SETTINGS,
    LineContact,
    NewtonReport,
    Scales,
    SolverSettings,
    TimeSettings,
)
from kneetribo.solvers.ehl.results import (
    ContactProfiles,
    ContactSummary,
    SteadySolution,
    TransientSolution,
)
from kneetribo.solvers.ehl.steady import solve_steady
from kneetribo.solvers.ehl.transient import (
    RunStatus,
    TransientStepper,
    solve_transient,
)

__all__ = [
    "STEADY_DEFAULT_SETTINGS",
    "ContactProfiles",
    "ContactSummary",
    "LineContact",
    "NewtonReport",
    "RunStatus",
    "Scales",
    "SolverSettings",
    "SteadySolution",
    "StepperCheckpoint",
    "TimeSettings",
    "TransientSolution",
    "TransientStepper",
    "solve_steady",
    "solve_transient",
]
