"""Calibration: the identified camera (what vision uses) against the simulator's true one."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from diagrams.calibrate import TargetScene, run_calibration
from systems.calibration import (
    CalibrationResult,
    CharucoSpec,
    ChessboardSpec,
    detect_charuco,
    detect_chessboard,
    load_calibration,
    projection_difference_px,
    save_calibration,
)
from systems.camera import CameraConfig, identified_camera_model

CONFIG = CameraConfig()
TRUE = CONFIG.true_model()


def rms_and_max_px(model) -> tuple[float, float]:
    diff = projection_difference_px(TRUE, model, step_px=4)
    return float(np.sqrt(np.mean(diff**2))), float(diff.max())


def test_committed_calibration_file_matches_the_true_camera():
    """models/calibration/ccir_field.yaml (written by `tiltrack calibrate`, 200 views of the
    ChArUco board) reproduces the true projection over the whole image to under 0.1 px RMS
    (issue 3; measured 0.04 RMS, 0.05 max)."""
    model = identified_camera_model(CONFIG)
    assert (model.width, model.height) == (768, 288)
    rms, worst = rms_and_max_px(model)
    assert rms < 0.1
    assert worst < 0.15
    # Non-square pixels identified, not assumed: fy / fx = 0.5 to 0.01 %.
    assert model.fy / model.fx == pytest.approx(0.5, rel=1e-4)
    assert model.fx == pytest.approx(TRUE.fx, abs=0.1)
    np.testing.assert_allclose(model.K[:2, 2], TRUE.K[:2, 2], atol=0.1)
    assert model.dist[0] == pytest.approx(TRUE.dist[0], abs=0.001)
    assert model.dist[1] == pytest.approx(TRUE.dist[1], abs=0.003)
    np.testing.assert_allclose(model.dist[2:4], TRUE.dist[2:4], atol=5e-5)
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
    grey = np.full((288, 768, 3), 128, np.uint8)
    assert detect_chessboard(grey, ChessboardSpec()) is None
    assert detect_charuco(grey, CharucoSpec()) is None


def test_charuco_corners_are_unbiased_up_to_the_image_border():
    """On noise-free rendered views (board filling the image, tilted), the detected corners
    lie on the true distorted projection without a bias (a pixel-centre convention error
    or a filter phase would show as a mean offset of up to 0.5 px), and the corners near the
    image border, whose markers are cut off, are found too (they pin the principal point)."""
    spec = CharucoSpec()
    scene = TargetScene(CameraConfig(noise_sigma=0.0), spec, supersample=3)
    nx, ny = spec.squares
    c_B = np.array([0.5 * nx * spec.square_m, 0.5 * ny * spec.square_m, 0.0])
    all_B = spec.object_points().astype(float)
    errors, visible_border, found_border = [], 0, 0
    for i, (roll, pitch, d) in enumerate(
        [(25.0, -20.0, 0.32), (-30.0, 35.0, 0.4), (15.0, 15.0, 0.3), (-20.0, -25.0, 0.35)]
    ):
        R_CB = RollPitchYaw(np.radians([roll, pitch, 10.0])).ToRotationMatrix()
        X_CB = RigidTransform(R_CB, np.array([0.0, 0.0, d]) - R_CB.multiply(c_B))
        found = detect_charuco(scene.render(X_CB, i), spec)
        assert found is not None
        p_B, uv = found
        true_uv, _ = TRUE.project(X_CB.multiply(p_B.astype(float).T).T)
        errors.append(uv - true_uv)
        all_uv, _ = TRUE.project(X_CB.multiply(all_B.T).T)
        visible_border += np.sum(TRUE.in_image(all_uv, 10.0) & ~TRUE.in_image(all_uv, 30.0))
        found_border += np.sum(~TRUE.in_image(true_uv, 30.0))
    e = np.concatenate(errors)
    assert len(e) > 550
    assert np.all(np.abs(e.mean(axis=0)) < 0.01)  # measured 0.001, 0.003
    assert np.all(1.4826 * np.median(np.abs(e), axis=0) < 0.08)  # measured 0.04, 0.07
    assert np.percentile(np.linalg.norm(e, axis=1), 95) < 0.2
    assert visible_border > 60 and found_border >= 0.9 * visible_border


def test_calibration_from_rendered_views():
    """End to end on 24 rendered, distorted, noisy views (the command uses 200): measured
    0.12 px RMS against the true projection; the principal point is the weakest part."""
    result, images = run_calibration(CONFIG, views=24, seed=11, supersample=3)
    assert len(images) == 24 and result.views_used >= 20
    assert result.rms_px < 0.1
    model = result.model
    assert model.fy / model.fx == pytest.approx(0.5, rel=5e-4)
    assert model.fx == pytest.approx(TRUE.fx, abs=0.5)
    assert np.all(np.abs(model.dist[:4] - TRUE.dist[:4]) < [0.003, 0.01, 1e-4, 1e-4])
    rms, _ = rms_and_max_px(model)
    assert rms < 0.25
