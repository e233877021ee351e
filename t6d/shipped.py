"""The T6D-Direct checkpoint that ships with the package, and when it applies.

``t6d/weights/<name>.safetensors`` holds weights and configuration (:mod:`t6d.checkpoint`);
``<name>.json`` beside it is the machine-readable part of its model card (``MODEL_CARD.md``):
the objects it knows (BOP id -> YCB-Video model name), how its data was made and how it was
trained. A benchmark run uses it only when every target is one of those objects *by name*
(the stand-in primitives share the BOP ids of the YCB-Video objects, not their looks).
"""

from __future__ import annotations

import json
from pathlib import Path

from t6d.errors import CheckpointError

WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"
SHIPPED_NAME = "t6d_direct_bench5"


def shipped_paths(name: str = SHIPPED_NAME) -> tuple[Path, Path]:
    """(checkpoint, card JSON) paths of the shipped model ``name`` (they may not exist)."""
    return WEIGHTS_DIR / f"{name}.safetensors", WEIGHTS_DIR / f"{name}.json"


def shipped_card(name: str = SHIPPED_NAME) -> dict:
    """The card of the shipped model; CheckpointError when the package has none."""
    ckpt, card = shipped_paths(name)
    if not (ckpt.is_file() and card.is_file()):
        raise CheckpointError(f"no shipped T6D-Direct checkpoint in {WEIGHTS_DIR}; pass --checkpoint")
    try:
        return json.loads(card.read_text(encoding="utf-8"))
    except (OSError, ValueError) as e:
        raise CheckpointError(f"{card}: unreadable model card ({e})") from e


def shipped_checkpoint_for(objects: dict[int, str], name: str = SHIPPED_NAME) -> Path:
    """The shipped checkpoint when it knows every object of ``objects`` (BOP id -> model name).

    Raises:
        CheckpointError: in one line, when there is none or the objects do not match.
    """
    card = shipped_card(name)
    known = {int(k): v for k, v in card["objects"].items()}
    wrong = [f"{i} ({n})" for i, n in sorted(objects.items()) if known.get(i) != n]
    if wrong:
        have = ", ".join(f"{i} ({n})" for i, n in sorted(known.items()))
        raise CheckpointError(f"the shipped T6D-Direct checkpoint knows {have}, not {', '.join(wrong)}; "
                              "pass --checkpoint, or choose its objects (and T6D_MODELS_DIR with the YCB-Video meshes)")
    return shipped_paths(name)[0]


def shipped_score_threshold(name: str = SHIPPED_NAME, default: float = 0.5) -> float:
    """The class-probability threshold the card recommends for this checkpoint (its
    ``score_threshold``, made by ``scripts/ship_checkpoint.py`` by the rule its
    ``score_threshold_rule`` states), or ``default`` when the card has none."""
    value = shipped_card(name).get("score_threshold")
    return default if value is None else float(value)


__all__ = ["shipped_score_threshold", "SHIPPED_NAME", "WEIGHTS_DIR", "shipped_card", "shipped_checkpoint_for", "shipped_paths"]
