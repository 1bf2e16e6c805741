"""drake-gait: the dual-stage finger-gait controller of Fan et al., on Drake."""

from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
MODELS_DIR = PACKAGE_DIR / "models"
"""The hand's model, hand.sdf."""
SCENARIOS_DIR = PACKAGE_DIR / "scenarios"
"""The built-in scenarios; ``drake-gait run NAME`` takes one by its name (``cylinder``)."""
SWEEPS_DIR = PACKAGE_DIR / "sweeps"
"""The built-in sweep specs; ``drake-gait sweep NAME`` takes one by its name (``smoke``)."""
