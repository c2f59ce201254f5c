"""Calibration: the identified camera (what vision uses) against the simulator's true one."""

from __future__ import annotations

import numpy as np
import pytest

from diagrams.calibrate import run_calibration
from systems.calibration import (
    CalibrationResult,
    ChessboardSpec,
    detect_chessboard,
    load_calibration,
    projection_difference_px,
    save_calibration,
)
from systems.camera import CameraConfig, identified_camera_model

CONFIG = CameraConfig()
TRUE = CONFIG.true_model()


def check_identified(model, rms_limit_px: float) -> float:
    assert (model.width, model.height) == (768, 288)
    # Non-square pixels identified, not assumed: fy / fx = 0.5 to 0.05 %.
    assert model.fy / model.fx == pytest.approx(0.5, rel=5e-4)
    assert model.fx == pytest.approx(TRUE.fx, rel=1e-3)
    assert model.dist[0] == pytest.approx(TRUE.dist[0], abs=0.004)
    assert model.dist[1] == pytest.approx(TRUE.dist[1], abs=0.012)
    np.testing.assert_allclose(model.dist[2:4], TRUE.dist[2:4], atol=3e-4)
    diff = projection_difference_px(TRUE, model)
    rms = float(np.sqrt(np.mean(diff**2)))
    assert rms < rms_limit_px
    return rms


def test_committed_calibration_file_matches_the_true_camera():
    """models/calibration/ccir_field.yaml (written by `tiltrack calibrate`) reproduces the
    true projection over the whole image to 0.45 px RMS (measured 0.37; the principal point
    is the weakest parameter, OpenCV's own standard deviation for cx is about 0.4 px)."""
    model = identified_camera_model(CONFIG)
    check_identified(model, 0.45)
    assert not np.allclose(model.dist, TRUE.dist)  # identified, not copied


def test_save_and_load_round_trip(tmp_path):
    result = CalibrationResult(model=TRUE, rms_px=0.1, views_used=3, views_total=4)
    path = save_calibration(tmp_path / "c.yaml", result, {"note": "x"})
    loaded = load_calibration(path)
    np.testing.assert_allclose(loaded.K, TRUE.K)
    np.testing.assert_allclose(loaded.dist, TRUE.dist)
    with pytest.raises(FileNotFoundError, match="tiltrack calibrate"):
        load_calibration(tmp_path / "missing.yaml")


def test_no_board_no_corners():
    assert detect_chessboard(np.full((288, 768, 3), 128, np.uint8), ChessboardSpec()) is None


def test_calibration_from_rendered_views():
    """End to end on a few rendered, distorted, noisy views (fewer than the command's 40)."""
    result, images = run_calibration(CONFIG, views=12, seed=11, supersample=3)
    assert len(images) == 12 and result.views_used >= 8
    assert result.rms_px < 0.15
    check_identified(result.model, 0.8)
