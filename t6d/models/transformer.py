"""DETR's encoder-decoder transformer (post-norm), after DETR's ``models/transformer.py``.

Copy of the structure of DETR's Transformer, itself adapted from torch.nn.Transformer, with:
- positional encodings added to queries and keys in every attention layer (not to values);
- the decoder's object queries as learned positional encodings, its input a zero tensor;
- the decoder returns every layer's output (after the shared final LayerNorm) for the
  auxiliary losses;
- post-norm by default (DETR's default and its published checkpoints) or pre-norm
  (``normalize_before``, DETR's ``--pre_norm``: LayerNorm before each sub-layer and a final
  encoder LayerNorm, ``encoder.norm``), ReLU activations.
Parameter names match DETR's, so ``transformer.*`` keys of a DETR checkpoint load directly.
Sequences are [L, B, d] (sequence first), as in DETR.
"""

from __future__ import annotations

import copy

import torch
from torch import Tensor, nn


class Transformer(nn.Module):
    def __init__(self, d_model: int = 256, nhead: int = 8, num_encoder_layers: int = 6,
                 num_decoder_layers: int = 6, dim_feedforward: int = 2048, dropout: float = 0.1,
                 normalize_before: bool = False):
        super().__init__()
        enc = TransformerEncoderLayer(d_model, nhead, dim_feedforward, dropout, normalize_before)
        self.encoder = TransformerEncoder(enc, num_encoder_layers, nn.LayerNorm(d_model) if normalize_before else None)
        dec = TransformerDecoderLayer(d_model, nhead, dim_feedforward, dropout, normalize_before)
        self.decoder = TransformerDecoder(dec, num_decoder_layers, nn.LayerNorm(d_model))
        self.d_model = d_model
        self.nhead = nhead
        for p in self.parameters():
            if p.dim() > 1:
                nn.init.xavier_uniform_(p)

    def forward(self, src: Tensor, mask: Tensor, query_embed: Tensor, pos_embed: Tensor) -> tuple[Tensor, Tensor]:
        """src [B, d, h, w], mask [B, h, w], query_embed [N, d], pos_embed [B, d, h, w].

        Returns the decoder outputs of every layer [L_dec, B, N, d] and the memory [B, d, h, w].
        """
        bs, c, h, w = src.shape
        src = src.flatten(2).permute(2, 0, 1)  # [hw, B, d]
        pos_embed = pos_embed.flatten(2).permute(2, 0, 1)  # [hw, B, d]
        query_embed = query_embed.unsqueeze(1).repeat(1, bs, 1)  # [N, B, d]
        mask = mask.flatten(1)  # [B, hw]
        tgt = torch.zeros_like(query_embed)
        memory = self.encoder(src, src_key_padding_mask=mask, pos=pos_embed)
        hs = self.decoder(tgt, memory, memory_key_padding_mask=mask, pos=pos_embed, query_pos=query_embed)
        return hs.transpose(1, 2), memory.permute(1, 2, 0).reshape(bs, c, h, w)


class TransformerEncoder(nn.Module):
    def __init__(self, encoder_layer: nn.Module, num_layers: int, norm: nn.Module | None = None):
        super().__init__()
        self.layers = _clones(encoder_layer, num_layers)
        self.norm = norm  # pre-norm only

    def forward(self, src: Tensor, src_key_padding_mask: Tensor | None = None, pos: Tensor | None = None) -> Tensor:
        output = src
        for layer in self.layers:
            output = layer(output, src_key_padding_mask=src_key_padding_mask, pos=pos)
        return self.norm(output) if self.norm is not None else output


class TransformerDecoder(nn.Module):
    def __init__(self, decoder_layer: nn.Module, num_layers: int, norm: nn.Module):
        super().__init__()
        self.layers = _clones(decoder_layer, num_layers)
        self.norm = norm

    def forward(self, tgt: Tensor, memory: Tensor, memory_key_padding_mask: Tensor | None = None,
                pos: Tensor | None = None, query_pos: Tensor | None = None) -> Tensor:
        """-> [L_dec, N, B, d]: the normalised output of every decoder layer."""
        output = tgt
        intermediate = []
        for layer in self.layers:
            output = layer(output, memory, memory_key_padding_mask=memory_key_padding_mask,
                           pos=pos, query_pos=query_pos)
            intermediate.append(self.norm(output))
        return torch.stack(intermediate)


def _with_pos(tensor: Tensor, pos: Tensor | None) -> Tensor:
    return tensor if pos is None else tensor + pos


class TransformerEncoderLayer(nn.Module):
    def __init__(self, d_model: int, nhead: int, dim_feedforward: int = 2048, dropout: float = 0.1,
                 normalize_before: bool = False):
        super().__init__()
        self.self_attn = nn.MultiheadAttention(d_model, nhead, dropout=dropout)
        self.linear1 = nn.Linear(d_model, dim_feedforward)
        self.dropout = nn.Dropout(dropout)
        self.linear2 = nn.Linear(dim_feedforward, d_model)
        self.norm1 = nn.LayerNorm(d_model)
        self.norm2 = nn.LayerNorm(d_model)
        self.dropout1 = nn.Dropout(dropout)
        self.dropout2 = nn.Dropout(dropout)
        self.activation = nn.ReLU()
        self.normalize_before = normalize_before
        self.keep_attention = False  # set True to keep head-averaged weights in ``attention``
        self.attention: Tensor | None = None

    def _attend(self, x: Tensor, pos: Tensor | None, mask: Tensor | None) -> Tensor:
        q = k = _with_pos(x, pos)
        out, weights = self.self_attn(q, k, value=x, key_padding_mask=mask, need_weights=self.keep_attention)
        self.attention = weights  # [B, hw, hw] when keep_attention, else None
        return self.dropout1(out)

    def _ffn(self, x: Tensor) -> Tensor:
        return self.dropout2(self.linear2(self.dropout(self.activation(self.linear1(x)))))

    def forward(self, src: Tensor, src_key_padding_mask: Tensor | None = None, pos: Tensor | None = None) -> Tensor:
        if self.normalize_before:
            src = src + self._attend(self.norm1(src), pos, src_key_padding_mask)
            return src + self._ffn(self.norm2(src))
        src = self.norm1(src + self._attend(src, pos, src_key_padding_mask))
        return self.norm2(src + self._ffn(src))


class TransformerDecoderLayer(nn.Module):
    def __init__(self, d_model: int, nhead: int, dim_feedforward: int = 2048, dropout: float = 0.1,
                 normalize_before: bool = False):
        super().__init__()
        self.self_attn = nn.MultiheadAttention(d_model, nhead, dropout=dropout)
        self.multihead_attn = nn.MultiheadAttention(d_model, nhead, dropout=dropout)
        self.linear1 = nn.Linear(d_model, dim_feedforward)
        self.dropout = nn.Dropout(dropout)
        self.linear2 = nn.Linear(dim_feedforward, d_model)
        self.norm1 = nn.LayerNorm(d_model)
        self.norm2 = nn.LayerNorm(d_model)
        self.norm3 = nn.LayerNorm(d_model)
        self.dropout1 = nn.Dropout(dropout)
        self.dropout2 = nn.Dropout(dropout)
        self.dropout3 = nn.Dropout(dropout)
        self.activation = nn.ReLU()
        self.normalize_before = normalize_before
        self.keep_attention = False  # set True to keep cross-attention weights in ``attention``
        self.attention: Tensor | None = None

    def _self_attend(self, x: Tensor, query_pos: Tensor | None) -> Tensor:
        q = k = _with_pos(x, query_pos)
        return self.dropout1(self.self_attn(q, k, value=x, need_weights=False)[0])

    def _cross_attend(self, x: Tensor, memory: Tensor, mask: Tensor | None, pos: Tensor | None,
                      query_pos: Tensor | None) -> Tensor:
        out, weights = self.multihead_attn(query=_with_pos(x, query_pos), key=_with_pos(memory, pos), value=memory,
                                           key_padding_mask=mask, need_weights=self.keep_attention)
        self.attention = weights  # [B, N, hw] when keep_attention, else None
        return self.dropout2(out)

    def _ffn(self, x: Tensor) -> Tensor:
        return self.dropout3(self.linear2(self.dropout(self.activation(self.linear1(x)))))

    def forward(self, tgt: Tensor, memory: Tensor, memory_key_padding_mask: Tensor | None = None,
                pos: Tensor | None = None, query_pos: Tensor | None = None) -> Tensor:
        if self.normalize_before:
            tgt = tgt + self._self_attend(self.norm1(tgt), query_pos)
            tgt = tgt + self._cross_attend(self.norm2(tgt), memory, memory_key_padding_mask, pos, query_pos)
            return tgt + self._ffn(self.norm3(tgt))
        tgt = self.norm1(tgt + self._self_attend(tgt, query_pos))
        tgt = self.norm2(tgt + self._cross_attend(tgt, memory, memory_key_padding_mask, pos, query_pos))
        return self.norm3(tgt + self._ffn(tgt))


def _clones(module: nn.Module, n: int) -> nn.ModuleList:
    return nn.ModuleList([copy.deepcopy(module) for _ in range(n)])
