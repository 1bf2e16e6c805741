"""drake-gait: the dual-stage finger-gait controller of Fan et al., on Drake."""

from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
MODELS_DIR = PACKAGE_DIR.parent / "models"
