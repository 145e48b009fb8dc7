"""Tests of gait events, cycles, normalisation and statistics (synthetic signals)."""

from __future__ import annotations

import numpy as np
import pytest

from kneetribo.errors import InputError
from kneetribo.msk import gait_cycles as gc


def _stance_force(time, strikes, stance_s=0.65, peak_n=700.0):
    force = np.zeros_like(time)
    for t0 in strikes:
        inside = (time >= t0) & (time <= t0 + stance_s)
        force[inside] = peak_n * np.sin(np.pi * (time[inside] - t0) / stance_s)
    return force


def test_heel_strikes_from_force_with_chatter_and_noise():
    rng = np.random.default_rng(0)
    time = np.arange(0.0, 4.0, 1 / 1000)
    strikes = [0.30, 1.42, 2.55]
    force = _stance_force(time, strikes) + rng.normal(0.0, 3.0, time.size)
    # Plate chatter: a few ms dip below the threshold just after heel strike.
    dip = (time > 1.4300) & (time < 1.4320)
    force[dip] = 0.0
    found = gc.heel_strikes_from_force(time, force, threshold_n=20.0)
    assert found.size == 3
    # The threshold is reached after sin(pi t/T) = 20/700: ~6 ms after contact.
    delay = 0.65 * np.arcsin(20 / 700) / np.pi
    np.testing.assert_allclose(found, np.array(strikes) + delay, atol=2e-3)


def test_contact_at_record_start_is_not_a_heel_strike():
    time = np.arange(0.0, 2.0, 1 / 1000)
    force = _stance_force(time, [-0.3, 1.0])
    phases = gc.contact_phases(time, force)
    assert np.isnan(phases.on_s[0]) and np.isfinite(phases.off_s[0])
    np.testing.assert_allclose(
        gc.heel_strikes_from_force(time, force),
        [1.0 + 0.65 * np.arcsin(20 / 700) / np.pi],
        atol=2e-3,
    )


def test_short_spike_is_ignored():
    time = np.arange(0.0, 1.0, 1 / 1000)
    force = np.zeros_like(time)
    force[(time > 0.2) & (time < 0.23)] = 200.0  # 30 ms: a swinging foot brushing the plate
    assert gc.heel_strikes_from_force(time, force).size == 0


def _walk(period=1.1, rate=100.0, duration=4.0, speed=1.2, offset=0.25):
    """Heel relative to the pelvis oscillates; most anterior at heel strike."""
    time = np.arange(0.0, duration, 1 / rate)
    pelvis = np.column_stack([speed * time, np.full_like(time, 0.95), np.zeros_like(time)])
    phase = 2 * np.pi * (time - offset) / period
    heel = pelvis + np.column_stack(
        [0.3 * np.cos(phase), -0.9 + 0.05 * (1 - np.cos(phase)), np.full_like(time, 0.1)]
    )
    return time, heel, pelvis, offset + period * np.arange(0, 5)


def test_heel_strikes_from_markers_overground():
    time, heel, pelvis, truth = _walk()
    found = gc.heel_strikes_from_markers(time, heel, pelvis)
    expected = truth[(truth > time[0]) & (truth < time[-1])]
    np.testing.assert_allclose(found, expected, atol=2e-3)


def test_heel_strikes_from_markers_treadmill_direction_from_heel():
    # On a treadmill the pelvis stays put, and walking along -x: the stance heel moves +x.
    time, heel, pelvis, truth = _walk(speed=0.0)
    heel = heel.copy()
    heel[:, 0] *= -1
    direction = gc.progression_direction(time, pelvis, heel)
    np.testing.assert_allclose(direction, [-1, 0, 0])
    found = gc.heel_strikes_from_markers(time, heel, pelvis, direction=direction)
    np.testing.assert_allclose(found, truth[truth < time[-1]], atol=2e-3)


def test_merge_prefers_plate_events_and_split_skips_long_gaps():
    merged = gc.merge_heel_strikes(np.array([0.98, 2.10, 3.20]), np.array([1.01]))
    np.testing.assert_allclose(merged, [1.01, 2.10, 3.20])
    assert gc.split_cycles(np.array([1.0, 2.1, 5.0, 6.1])) == [(1.0, 2.1), (5.0, 6.1)]


def test_normalise_cycle_is_exact_for_linear_signals_and_checks_coverage():
    time = np.linspace(0.0, 2.0, 241)
    values = np.column_stack([3.0 * time + 1.0, -time])
    cycle = gc.normalise_cycle(time, values, 0.5, 1.7)
    assert cycle.shape == (101, 2)
    np.testing.assert_allclose(cycle[:, 0], 3.0 * np.linspace(0.5, 1.7, 101) + 1.0)
    np.testing.assert_allclose(gc.percent_cycle()[[0, 50, 100]], [0, 50, 100])
    with pytest.raises(InputError, match="not covered"):
        gc.normalise_cycle(time, values, 1.5, 2.5)


def test_body_weight_normalisation():
    assert gc.body_weight_n(70.0) == pytest.approx(686.4655)
    for bad in (0.0, -3.0, float("nan")):
        with pytest.raises(InputError, match="positive"):
            gc.body_weight_n(bad)
