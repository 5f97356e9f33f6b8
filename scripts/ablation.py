"""Makes docs/model.md's loss table ("Why the cross-domain and end-effector terms"): equal short training
budgets with and without the terms beyond the paper's.

    python scripts/ablation.py PAIRS_DIR OUT_DIR [--steps 2000]

Trains three models with the same step budget, seed and data (paper losses only; + direct cross-domain term, the
shipped recipe; + end-effector FK term) and prints their held-out figures from the checkpoint cards.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ikmr_cli.train.dataset import read_holdout
from ikmr_cli.train.losses import LossWeights
from ikmr_cli.train.pretrain import PretrainConfig, pretrain

VARIANTS = {
    "paper (recon + align + cycle)": LossWeights(cross=0.0, ee=0.0),
    "paper + cross": LossWeights(ee=0.0),
    "paper + cross + ee (the default)": LossWeights(),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("pairs", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--holdout", default="scripts/holdout.txt")
    args = ap.parse_args()
    rows = []
    for i, (name, weights) in enumerate(VARIANTS.items()):
        cfg = PretrainConfig(name=f"ablation{i}", steps=args.steps, weights=weights,
                             holdout=read_holdout(args.holdout))
        ckpt = pretrain(args.pairs, args.out / f"ablation{i}", cfg, resume=True, progress=False)
        card = json.loads(ckpt.with_suffix(".json").read_text())
        m, steps = card["metrics"], card["training"]["steps"]
        rows.append(f"| {name} | {steps} | {m['val_joint_rmse_deg']:.2f} | {m['val_height_rmse_cm']:.2f} | "
                    f"{m.get('val_cross', float('nan')):.4f} |")
        print(rows[-1], flush=True)
    print("| losses | steps | held-out joint RMSE vs teacher (deg) | root height RMSE (cm) | held-out cross loss |")
    print("|---|---|---|---|---|")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
