"""Average T6D-Direct checkpoints of one configuration into one (a uniform model soup).

Every floating-point parameter and buffer of the output is the mean of the inputs'
(``t6d.checkpoint.average_models``); the output is written in float32 with its configuration, like
a training run's ``model.safetensors``, so ``scripts/ship_checkpoint.py`` and ``t6d eval`` take it.

    python scripts/average_checkpoints.py --out runs/soup/model.safetensors \\
        runs/a/model.safetensors runs/b/model.safetensors
"""

from __future__ import annotations

import argparse
import sys

from t6d.checkpoint import average_models, save_model
from t6d.errors import T6DError


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+", help="two or more checkpoints of one configuration")
    parser.add_argument("--out", required=True, help="output checkpoint (.safetensors or torch)")
    args = parser.parse_args(argv)
    try:
        soup = average_models(args.checkpoints)
    except T6DError as e:
        print(f"average_checkpoints: {e}", file=sys.stderr)
        return 2
    print(f"{save_model(soup, args.out)}: the mean of {len(args.checkpoints)} checkpoints")
    return 0


if __name__ == "__main__":
    sys.exit(main())
