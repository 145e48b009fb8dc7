"""TransientStepper: stop statuses, checkpoint/restart (bitwise), the wrapper's behaviour."""

from __future__ import annotations

import numpy as np
import pytest

from kneetribo.solvers.ehl.checkpoint import StepperCheckpoint
from kneetribo.solvers.ehl.contact import SolverSettings, TimeSettings
from kneetribo.solvers.ehl.transient import RunStatus, TransientStepper


def _stepper(gait_args, **time_settings):
    return TransientStepper(
        *gait_args,
        settings=SolverSettings(nodes=101),
        time_settings=TimeSettings(min_steps=100, **time_settings),
    )


@pytest.fixture(scope="module")
def uninterrupted(gait_args):
    stepper = _stepper(gait_args)
    assert stepper.run() == RunStatus.COMPLETED
    return stepper.solution()


def _assert_bitwise_equal(a, b):
    np.testing.assert_array_equal(a.time_s, b.time_s)
    for name in ("fluid_pressure_Pa", "asperity_pressure_Pa", "film_thickness_m", "separation_m"):
        np.testing.assert_array_equal(getattr(a.profiles, name), getattr(b.profiles, name))
    np.testing.assert_array_equal(a.newton_iterations, b.newton_iterations)
    np.testing.assert_array_equal(a.factorisations, b.factorisations)
    assert a.rejected_steps == b.rejected_steps and a.status == b.status


@pytest.mark.parametrize("through_file", [False, True])
def test_restart_from_a_checkpoint_is_bitwise_the_uninterrupted_run(
    gait_args, uninterrupted, tmp_path, through_file
):
    # interrupted after 37 accepted steps (mid-stance, chord LU factors in use), restarted
    # from the checkpoint in memory or from the .npz file; then again at a stop time
    first = _stepper(gait_args)
    assert first.run(max_steps=37) == RunStatus.STOPPED_STEPS
    assert len(first.solution().time_s) == 38
    checkpoint = first.checkpoint()
    if through_file:
        path = first.save(tmp_path / "run.npz")
        assert not list(tmp_path.glob("*.tmp"))  # the atomic write leaves no temporary
        checkpoint = path
    second = TransientStepper.restart(checkpoint)
    assert second.run(stop_time=0.6) == RunStatus.STOPPED_TIME
    assert 0.6 <= second.time_s < 0.7
    third = TransientStepper.restart(second.checkpoint())
    assert third.run() == RunStatus.COMPLETED
    _assert_bitwise_equal(third.solution(), uninterrupted)
    # the interrupted stepper itself continues to the same result
    assert first.run() == RunStatus.COMPLETED
    _assert_bitwise_equal(first.solution(), uninterrupted)


def test_checkpoint_round_trips_through_npz(gait_args, tmp_path):
    stepper = _stepper(gait_args)
    stepper.run(max_steps=5)
    saved = StepperCheckpoint.load(stepper.save(tmp_path / "c.npz"))
    live = stepper.checkpoint()
    assert saved.config == live.config
    assert set(saved.arrays) == set(live.arrays)
    for key, value in live.arrays.items():
        np.testing.assert_array_equal(saved.arrays[key], value)


def test_step_limit_is_a_status_with_the_steps_kept(gait_args):
    stepper = _stepper(gait_args, max_attempts=120)
    assert stepper.run() == RunStatus.STOPPED_MAX_ATTEMPTS
    sol = stepper.solution()
    assert not sol.completed and sol.status == "stopped_max_attempts"
    assert "step limit of 120 attempts" in sol.message
    assert len(sol.time_s) - 1 + sol.rejected_steps == 120
    assert stepper.run() == RunStatus.STOPPED_MAX_ATTEMPTS  # final: nothing more happens
    assert not stepper.step()


def test_wall_time_limit_is_a_status_and_the_run_continues(gait_args, uninterrupted):
    stepper = _stepper(gait_args)
    assert stepper.run(stop_wall_time_s=0.0) == RunStatus.STOPPED_WALL_TIME
    assert len(stepper.solution().time_s) == 1 and "wall-time limit" in stepper.solution().message
    assert stepper.run() == RunStatus.COMPLETED
    _assert_bitwise_equal(stepper.solution(), uninterrupted)


def test_a_stall_is_a_status_not_an_exception(gait_args):
    # fixed steps with a one-iteration Newton budget cannot converge: stalled at the first step
    stepper = _stepper(gait_args, adaptive=False, max_chord_iterations=1)
    assert stepper.run() == RunStatus.STALLED
    sol = stepper.solution()
    assert sol.status == "stalled" and "max Reynolds residual" in sol.message
    assert len(sol.time_s) == 1


def test_a_run_steps_on_one_blas_thread_and_restores_them(gait_args):
    # the Python API's run is limited like the CLI's (OPENBLAS_NUM_THREADS=1): a second
    # OpenBLAS thread cost 3x per gait cycle with the other core busy
    from threadpoolctl import threadpool_info, threadpool_limits

    def blas_threads():
        return {
            i["filepath"]: i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"
        }

    inside = []
    stepper = TransientStepper(
        *gait_args,
        settings=SolverSettings(nodes=101),
        time_settings=TimeSettings(min_steps=100),
        progress=lambda fraction: inside.append(blas_threads()),
    )
    with threadpool_limits(limits=2, user_api="blas"):
        # the libraries that take a limit of 2 (another process-wide BLAS, e.g. one that
        # OpenSim loads, may keep 1 thread whatever it is told)
        settable = [path for path, threads in blas_threads().items() if threads == 2]
        if not settable:
            pytest.skip("no BLAS library here runs 2 threads")
        assert stepper.run(max_steps=5) == RunStatus.STOPPED_STEPS
        after = blas_threads()
    assert len(inside) == 5
    assert all(threads[path] == 1 for threads in inside for path in settable)
    assert all(after[path] == 2 for path in settable)
