"""Numerical differentiation and the 4th-order Chebyshev low-pass of sec. 2.5 / 3.6."""

from __future__ import annotations

import numpy as np
import pytest

from models.errors import ParameterError
from models.signal import ChebyshevLowPass, differentiate

TS = 125e-6


def test_quadratic_is_differentiated_exactly_inside():
    t = np.arange(400) * TS
    x = 3.0 + 2.0 * t - 50.0 * t**2
    d = differentiate(x, TS)
    # central differences are exact on a quadratic inside; the ends are one-sided first
    # differences (error |ẍ|·T/2)
    np.testing.assert_allclose(d.velocity[1:-1], (2.0 - 100.0 * t)[1:-1], rtol=0, atol=1e-9)
    np.testing.assert_allclose(d.velocity[[0, -1]], (2.0 - 100.0 * t)[[0, -1]], rtol=0,
                               atol=100.0 * TS / 2 * 1.001)
    np.testing.assert_allclose(d.acceleration_raw, -100.0, rtol=0, atol=1e-5)
    np.testing.assert_array_equal(d.acceleration, d.acceleration_raw)   # no filter given


def test_cubic_velocity_error_is_the_central_difference_term():
    t = np.arange(400) * TS
    x = t**3
    d = differentiate(x, TS)
    # central difference of t³: 3t² + T² (exact), second difference: 6t (exact)
    np.testing.assert_allclose(d.velocity[1:-1], 3 * t[1:-1] ** 2 + TS**2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(d.acceleration_raw[1:-1], 6 * t[1:-1], rtol=0, atol=1e-6)


def test_sinusoid_derivatives():
    f = 20.0
    w = 2 * np.pi * f
    t = np.arange(4000) * TS
    x = np.sin(w * t)
    d = differentiate(x, TS)
    # truncation error of central differences: w³T²/6 (velocity), w⁴T²/12 (acceleration)
    np.testing.assert_allclose(d.velocity[1:-1], w * np.cos(w * t[1:-1]), rtol=0,
                               atol=1.1 * w**3 * TS**2 / 6 + 1e-9)
    np.testing.assert_allclose(d.acceleration_raw[1:-1], -w**2 * np.sin(w * t[1:-1]), rtol=0,
                               atol=1.1 * w**4 * TS**2 / 12 + 1e-6)


def test_filtered_acceleration_of_a_noisy_sinusoid_is_close_to_the_true_one():
    rng = np.random.default_rng(0)
    w = 2 * np.pi * 10.0
    t = np.arange(8000) * TS
    x = np.sin(w * t) + rng.normal(0, 1e-6, t.size)     # µrad encoder-like noise
    lp = ChebyshevLowPass(cutoff_hz=100.0)
    d = differentiate(x, TS, lowpass=lp)
    true = -w**2 * np.sin(w * t)
    inner = slice(800, -800)                            # away from the filter's edge effects
    raw_err = np.max(np.abs(d.acceleration_raw[inner] - true[inner]))
    assert raw_err > 0.1 * w**2                          # noise/T² swamps the raw estimate
    # the filter removes the noise: what is left is the filter's own effect on the signal
    noise_left = np.max(np.abs(d.acceleration[inner] - lp.apply(true, TS)[inner]))
    assert noise_left < raw_err / 20
    # and the 10 Hz signal is in the pass band: gain error at most the stated ripple
    # (0.5 dB: 10^(0.5/20) − 1 = 5.9 %), plus the residual noise
    assert np.max(np.abs(d.acceleration[inner] - true[inner])) < 0.060 * w**2 + noise_left


def gain(lp: ChebyshevLowPass, f: float, ts: float, n: int = 40000) -> float:
    """Measured steady-state gain at frequency f (amplitude ratio in the middle)."""
    t = np.arange(n) * ts
    x = np.sin(2 * np.pi * f * t)
    y = lp.apply(x, ts)
    mid = slice(n // 4, 3 * n // 4)
    return float(np.max(np.abs(y[mid])) / np.max(np.abs(x[mid])))


@pytest.mark.parametrize("zero_phase", [False, True], ids=["causal", "zero-phase"])
def test_chebyshev_pass_band_within_ripple_and_stop_band_attenuated(zero_phase):
    # ripple_db is documented as *the* pass-band ripple of the filter, normalised to unit DC
    # gain; the filter as applied (apply) must keep the pass-band gain within
    # [1, 10^(ripple/20)]. Forward–backward filtering squares the gain, so the zero-phase
    # design must compensate (it once had twice the ripple in dB).
    lp = ChebyshevLowPass(cutoff_hz=100.0, zero_phase=zero_phase)
    hi = 10 ** (lp.ripple_db / 20)
    for f in (0.5, 5.0, 30.0, 60.0, 95.0):
        g = gain(lp, f, TS)
        assert 1.0 - 1e-3 <= g <= hi + 1e-3, f"gain {g:.4f} at {f} Hz outside [1, {hi:.4f}]"
    # a 4th-order filter: ≥ ~24 dB/octave, so far above the cut-off the gain collapses
    passes = 2 if zero_phase else 1
    for f, max_gain in ((400.0, 1e-2), (1000.0, 1e-3)):
        g = gain(lp, f, TS)
        assert g < max_gain**passes * 3, (f, g)


def test_causal_chebyshev_frequency_response_is_the_4th_order_design():
    lp = ChebyshevLowPass(cutoff_hz=20.0, order=4, ripple_db=0.5, zero_phase=False)
    # impulse at sample 1 (x[0] = 0, so the filter starts from rest): the DFT of the impulse
    # response is the frequency response
    x = np.zeros(6000)
    x[1] = 1.0
    h = lp.apply(x, 0.002)[1:]
    f = np.array([2.0, 10.0, 20.0, 40.0, 100.0])
    Hh = np.array([np.sum(h * np.exp(-2j * np.pi * fk * np.arange(h.size) * 0.002)) for fk in f])
    # against the textbook Chebyshev-I magnitude |H|² = 1 / (1 + ε² T_n²(f/fc)) for the
    # analog prototype, mapped by the bilinear transform (pre-warped at fc)
    eps = np.sqrt(10 ** (0.5 / 10) - 1)
    fs = 500.0
    warp = np.tan(np.pi * f / fs) / np.tan(np.pi * 20.0 / fs)
    Tn = np.where(warp <= 1, np.cos(4 * np.arccos(np.minimum(warp, 1))),
                  np.cosh(4 * np.arccosh(np.maximum(warp, 1))))
    # normalised to unit gain at DC, where the even-order textbook response is 1/√(1+ε²)
    expected = np.sqrt(1 + eps**2) / np.sqrt(1 + eps**2 * Tn**2)
    np.testing.assert_allclose(np.abs(Hh), expected, rtol=1e-6, atol=1e-9)
    assert np.abs(Hh[0]) > 1.0                         # 2 Hz: on a ripple crest above DC


def test_zero_phase_filter_has_no_delay():
    lp = ChebyshevLowPass(cutoff_hz=100.0)
    t = np.arange(8000) * TS
    x = np.sin(2 * np.pi * 5 * t)
    y = lp.apply(x, TS)
    mid = slice(2000, 6000)
    # lag estimated by cross-correlation: 0 samples for zero phase
    c = np.correlate(y[mid] - y[mid].mean(), x[mid] - x[mid].mean(), "full")
    assert abs(int(np.argmax(c)) - (len(x[mid]) - 1)) <= 1


def test_causal_filter_starts_at_rest_on_the_first_value():
    # no start-up transient: a constant input gives the same constant from sample 0 on (the
    # gain is normalised to 1 at DC, so a constant acceleration reads exactly)
    lp = ChebyshevLowPass(cutoff_hz=100.0, zero_phase=False)
    y = lp.apply(np.full(500, 2.5), TS)
    np.testing.assert_allclose(y, 2.5, rtol=1e-9)


# ------------------------------------------------------------------ errors
@pytest.mark.parametrize("kwargs, match", [
    (dict(cutoff_hz=0.0), r"cutoff_hz must be > 0 Hz"),
    (dict(cutoff_hz=float("nan")), r"cutoff_hz must be finite"),
    (dict(cutoff_hz=100.0, order=0), r"order must be a whole number >= 1"),
    (dict(cutoff_hz=100.0, order=2.5), r"order must be a whole number"),
    (dict(cutoff_hz=100.0, ripple_db=-0.5), r"ripple_db must be > 0 dB"),
])
def test_filter_parameters_are_validated(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        ChebyshevLowPass(**kwargs)


def test_cutoff_above_nyquist_is_refused():
    with pytest.raises(ParameterError, match=r"cutoff_hz must be < the Nyquist frequency 250 Hz"):
        ChebyshevLowPass(cutoff_hz=300.0).apply(np.zeros(100), 0.002)


def test_too_short_for_zero_phase():
    with pytest.raises(ParameterError, match="zero-phase filtering needs more than"):
        ChebyshevLowPass(cutoff_hz=100.0).apply(np.zeros(10), TS)


@pytest.mark.parametrize("x, ts, match", [
    (np.zeros(2), TS, "at least 3 samples"),
    (np.array([0.0, np.nan, 1.0, 2.0]), TS, "x must be finite.*index 1"),
    (np.zeros(5), 0.0, "ts must be > 0 s"),
    (np.zeros((3, 3)), TS, "1-D"),
])
def test_differentiate_errors(x, ts, match):
    with pytest.raises(ParameterError, match=match):
        differentiate(x, ts)
