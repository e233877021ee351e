"""The T6D-Direct network, laid out as DETR's ``models/``: backbone, position encoding,
transformer, the model with its heads, matcher and criterion, each in its own file."""

from t6d.models.backbone import Backbone, FrozenBatchNorm2d, Joiner, ResNet
from t6d.models.config import T6DConfig
from t6d.models.position_encoding import PositionEmbeddingSine
from t6d.models.t6d_direct import MLP, T6DDirect, T6DOutput
from t6d.models.transformer import Transformer


def build_model(config: T6DConfig) -> T6DDirect:
    """Build T6D-Direct from a configuration (randomly initialised)."""
    backbone = Joiner(Backbone(config.backbone, config.train_backbone, config.backbone_norm, config.dilation),
                      PositionEmbeddingSine(config.hidden_dim // 2, normalize=True))
    transformer = Transformer(config.hidden_dim, config.nheads, config.enc_layers, config.dec_layers,
                              config.dim_feedforward, config.dropout, config.pre_norm)
    return T6DDirect(backbone, transformer, config)


__all__ = ["Backbone", "FrozenBatchNorm2d", "Joiner", "MLP", "PositionEmbeddingSine", "ResNet",
           "T6DConfig", "T6DDirect", "T6DOutput", "Transformer", "build_model"]
