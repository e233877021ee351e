"""The training-only dense coordinate task (t6d.models.coordinates)."""

import pytest
import torch

from t6d.models.coordinates import CoordinateHead, coordinate_loss


def test_the_head_answers_a_quarter_of_the_input_from_a_stride_16_or_32_map():
    for stride, cells in ((16, (8, 10)), (32, (4, 5))):  # a 120 x 160 input, padded up to the stride
        head = CoordinateHead(32, stride)
        out = head(torch.randn(2, 32, *cells), (30, 40))
        assert out.shape == (2, 3, 30, 40) and ((out > 0) & (out < 1)).all()
    with pytest.raises(ValueError, match="fewer than the targets'"):
        CoordinateHead(32, 16)(torch.randn(1, 32, 4, 5), (30, 40))
    with pytest.raises(ValueError, match="multiple of 4"):
        CoordinateHead(32, 10)


def test_the_loss_is_the_mean_l1_over_weighted_cells_per_image():
    target = torch.zeros(2, 4, 6, 8)
    target[0, :3] = 0.5
    target[0, 3, :2, :2] = 1.0  # image 0: four weighted cells; image 1: none
    pred = torch.full((2, 3, 6, 8), 0.5)
    assert coordinate_loss(pred, target, 2) == 0
    pred[0, :, 0, 0] = 0.9  # one weighted cell off by 0.4 in all three coordinates
    pred[1] = 0.0  # unweighted cells do not count
    pred[0, :, 5, 7] = 0.0
    assert coordinate_loss(pred, target, 2).item() == pytest.approx(0.4 / 4 / 2)
