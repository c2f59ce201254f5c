"""Camera calibration with OpenCV from images of a chessboard (pure functions), and its file.

The paper compensates "previously identified camera reconstruction errors ..., lens
distortion among others" (§5). Here the intrinsics K (non-square pixels: fx and fy are
identified separately, the aspect is not fixed) and the distortion (k1, k2, p1, p2[, k3])
are identified by ``cv2.calibrateCamera`` from rendered, distorted, noisy views
(diagrams/calibrate.py); the result is written to the file that CameraConfig.calibration_file
names, and the vision system uses only that file.
"""

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml

from systems.camera_model import CameraModel


@dataclass(frozen=True)
class ChessboardSpec:
    """A chessboard target: inner corners (columns, rows) and square size."""

    inner_corners: tuple[int, int] = (11, 8)
    square_m: float = 0.02

    def object_points(self) -> np.ndarray:
        """Corners in the board frame (z = 0), row-major as OpenCV reports them, Nx3."""
        nx, ny = self.inner_corners
        grid = np.mgrid[0:nx, 0:ny].T.reshape(-1, 2) * self.square_m
        return np.column_stack([grid, np.zeros(len(grid))]).astype(np.float32)


@dataclass(frozen=True)
class CalibrationResult:
    model: CameraModel
    rms_px: float
    views_used: int
    views_total: int


def detect_chessboard(image: np.ndarray, spec: ChessboardSpec) -> np.ndarray | None:
    """Sub-pixel inner corners (Nx2, float32) of the board in an RGB or grey image, or None."""
    grey = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    found, corners = cv2.findChessboardCorners(grey, spec.inner_corners, flags)
    if not found:
        return None
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 100, 1e-4)
    corners = cv2.cornerSubPix(grey, corners, (5, 5), (-1, -1), criteria)
    return corners.reshape(-1, 2)


def calibrate(
    images: list[np.ndarray], spec: ChessboardSpec, fix_k3: bool = True
) -> CalibrationResult:
    """Identify K and the distortion from images of the board (cv2.calibrateCamera).

    The aspect ratio is free (CCIR field: fy ≈ fx / 2). ``fix_k3`` keeps the sixth-order
    radial term at 0: with a board that cannot reach the image corners it only adds noise.
    """
    if not images:
        raise ValueError("calibration needs at least one image")
    h, w = images[0].shape[:2]
    object_points, image_points = [], []
    for image in images:
        corners = detect_chessboard(image, spec)
        if corners is not None:
            object_points.append(spec.object_points())
            image_points.append(corners.astype(np.float32))
    if len(image_points) < 3:
        raise ValueError(
            f"calibration: the board was found in {len(image_points)} of {len(images)} views, "
            "need 3"
        )
    flags = cv2.CALIB_FIX_K3 if fix_k3 else 0
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 200, 1e-12)
    # Two passes: views whose reprojection error is far above the median (a mis-detected
    # corner) are dropped before the final fit.
    for _ in range(2):
        rms, K, dist, _, _, _, _, per_view = cv2.calibrateCameraExtended(
            object_points, image_points, (w, h), None, None, flags=flags, criteria=criteria
        )
        per_view = np.asarray(per_view).ravel()
        keep = per_view <= max(3.0 * np.median(per_view), 0.05)
        if keep.all() or keep.sum() < 3:
            break
        object_points = [p for p, k in zip(object_points, keep, strict=True) if k]
        image_points = [p for p, k in zip(image_points, keep, strict=True) if k]
    dist = np.asarray(dist, dtype=float).ravel()[:5]
    model = CameraModel(K=np.asarray(K, dtype=float), dist=dist, width=w, height=h)
    return CalibrationResult(
        model=model, rms_px=float(rms), views_used=len(image_points), views_total=len(images)
    )


def projection_difference_px(
    reference: CameraModel, other: CameraModel, step_px: int = 8
) -> np.ndarray:
    """Pixel distances between the two models over the whole image: for a grid of pixels of
    ``reference``, their rays projected by ``other``. Returns the distances (N)."""
    u, v = np.meshgrid(
        np.arange(0, reference.width, step_px, dtype=float),
        np.arange(0, reference.height, step_px, dtype=float),
    )
    uv = np.column_stack([u.ravel(), v.ravel()])
    xi_eta = reference.rectify(uv)
    return np.linalg.norm(other.distort_normalized(xi_eta) - uv, axis=1)


def save_calibration(
    path: str | Path, result: CalibrationResult, extra: dict | None = None
) -> Path:
    """Writes K, dist, rms and the image size as YAML."""
    m = result.model
    data = {
        "image_width": int(m.width),
        "image_height": int(m.height),
        "K": [[float(x) for x in row] for row in m.K],
        "dist": [float(x) for x in m.dist],
        "distortion_model": "opencv (k1, k2, p1, p2, k3)",
        "rms_px": float(result.rms_px),
        "views_used": int(result.views_used),
        "views_total": int(result.views_total),
    }
    data.update(extra or {})
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def load_calibration(path: str | Path) -> CameraModel:
    """The identified camera model from a calibration file (what vision uses)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(
            f"camera.calibration_file {path} does not exist: run `tiltrack calibrate`"
        )
    data = yaml.safe_load(path.read_text())
    K = np.asarray(data["K"], dtype=float).reshape(3, 3)
    dist = np.zeros(5)
    d = np.asarray(data["dist"], dtype=float).ravel()[:5]
    dist[: len(d)] = d
    return CameraModel(
        K=K, dist=dist, width=int(data["image_width"]), height=int(data["image_height"])
    )
