import numpy as np
import pytest

from ftc_core.detection import FaultDetector


def feed(det, samples, dt=0.002):
    for k, x in enumerate(samples):
        det.update(k * dt, x)


def test_persistence_rejects_short_excursions_and_latches():
    det = FaultDetector([-1.0, -1.0, -1.0], [1.0, 1.0, 1.0], persistence=3)
    inside, out2 = [0.0, 0.0, 0.0], [0.0, 5.0, 0.0]
    feed(det, [inside, out2, out2, inside, out2, out2])       # runs of 2 only
    assert not det.detected.any() and det.isolated == -1
    det.update(0.012, out2)                                     # completes a run of 3
    assert det.detected.tolist() == [False, True, False]
    assert det.detection_time[1] == pytest.approx(0.012) and det.isolated == 1
    det.update(0.014, inside)                                   # latched
    assert det.detected[1]


def test_isolated_is_first_detected_and_reset():
    det = FaultDetector([-1.0, -2.0, -1.0], [1.0, 2.0, 1.0], persistence=2)
    feed(det, [[0, 0, 9], [0, 0, 9], [-9, 0, 9], [-9, 0, 9]])
    assert det.detected.tolist() == [True, False, True]
    assert det.isolated == 2
    np.testing.assert_allclose(det.detection_time, [0.006, np.nan, 0.002])
    det.reset()
    assert not det.detected.any() and det.isolated == -1 and np.isnan(det.detection_time).all()


def test_tie_isolates_lowest_index_and_nan_is_outside():
    det = FaultDetector([-1.0, -1.0], [1.0, 1.0], persistence=1)
    det.update(0.0, [np.nan, 3.0])
    assert det.detected.tolist() == [True, True] and det.isolated == 0


def test_bad_bands_rejected():
    with pytest.raises(ValueError):
        FaultDetector([1.0, 0.0], [0.0, 1.0])
    with pytest.raises(ValueError):
        FaultDetector([0.0], [1.0], persistence=0)
