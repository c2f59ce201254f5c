"""The repository's folder: relative model, calibration and output paths resolve against it."""

from pathlib import Path

REPO_DIR = Path(__file__).resolve().parent.parent
