"""Where the project's own data lives (G1 MJCF, SMPL skeleton numbers, shipped checkpoints).

The package is installed from a checkout (``pip install -e .``); ``assets/`` and ``models/`` sit
beside the package. ``IKMR_HOME`` points elsewhere when the package is installed without them.
"""

from __future__ import annotations

import os
from pathlib import Path

ROOT = Path(os.environ.get("IKMR_HOME", Path(__file__).resolve().parents[1]))
ASSETS = ROOT / "assets"
MODELS = ROOT / "models"

G1_XML = ASSETS / "g1" / "g1.xml"
G1_SCENE_XML = ASSETS / "g1" / "scene.xml"
SMPL_SKELETON_JSON = ASSETS / "smpl" / "skeleton.json"
DEFAULT_CHECKPOINT = MODELS / "ikmr_g1.safetensors"
