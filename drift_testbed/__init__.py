"""drift-testbed: plants, closed loop, scenarios, metrics, plots and the command line."""

from pathlib import Path

# Repository-relative data folders (the project is installed editable, see README).
REPO_ROOT = Path(__file__).resolve().parents[1]
MODELS_DIR = REPO_ROOT / "models" / "mjcf"
SCENARIOS_DIR = REPO_ROOT / "scenarios"
