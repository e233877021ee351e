"""The Hungarian loss: the paper's terms, weights, symmetric handling and ablation variants."""

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from t6d.models.criterion import SetCriterion, build_criterion, point_distance, symmetric_point_distance
from t6d.models.matcher import HungarianMatcher, Target
from t6d.models.t6d_direct import T6DOutput
from t6d.object_models import ObjectModels
from t6d.rotation import egocentric_to_allocentric, matrix_to_rotation_6d, rotation_6d_to_matrix

from model_helpers import cylinder_points, object_models, random_target


def rot(axis_angle):
    return torch.from_numpy(Rotation.from_rotvec(axis_angle).as_matrix()).float()


def test_shapematch_loss_vanishes_for_a_turn_about_the_symmetry_axis_while_pointwise_does_not():
    points = torch.from_numpy(cylinder_points()).float()[None]  # [1, P, 3], symmetric about z
    R = torch.eye(3)[None]
    R_hat = rot([0, 0, np.deg2rad(42.0)])[None]  # a multiple of the 6 deg grid step
    sym = symmetric_point_distance(points, R, None, R_hat, None)
    plain = point_distance(points, R, None, R_hat, None)
    assert sym.item() < 2e-5  # float32 cdist: a few micrometres
    assert plain.item() > 0.02  # 2 r sin(21 deg) = 29 mm
    # A turn off the grid is still close to zero, bounded by the grid's spacing.
    off_grid = symmetric_point_distance(points, R, None, rot([0, 0, 0.4])[None], None)
    assert off_grid.item() < 0.04 * np.deg2rad(3.0) + 2e-5
    # A turn about another axis is not a symmetry: the ShapeMatch loss is large.
    tilt = symmetric_point_distance(points, R, None, rot([np.pi / 2, 0, 0])[None], None)
    assert tilt.item() > 0.01


def test_shapematch_loss_is_never_above_the_pointwise_loss():
    points = torch.randn(5, 300, 3) * 0.05
    R = torch.from_numpy(Rotation.random(5, random_state=0).as_matrix()).float()
    R_hat = torch.from_numpy(Rotation.random(5, random_state=1).as_matrix()).float()
    t, t_hat = torch.randn(5, 3), torch.randn(5, 3)
    assert (symmetric_point_distance(points, R, t, R_hat, t_hat, chunk=2) <= point_distance(points, R, t, R_hat, t_hat) + 1e-6).all()


def perfect_outputs(target: Target, num_queries: int, num_classes: int, order) -> T6DOutput:
    """Outputs that predict the target exactly, placed at the queries ``order``."""
    n = len(target.labels)
    logits = torch.full((1, num_queries, num_classes + 1), -20.0)
    logits[0, :, -1] = 20.0
    boxes = torch.full((1, num_queries, 4), 0.5)
    boxes[..., 2:] = 0.1
    R = torch.eye(3).repeat(1, num_queries, 1, 1)
    t = torch.zeros(1, num_queries, 3)
    for k in range(n):
        q = order[k]
        logits[0, q] = -20.0
        logits[0, q, target.labels[k]] = 20.0
        boxes[0, q], R[0, q], t[0, q] = target.boxes[k], target.rotation[k], target.translation[k]
    return T6DOutput(logits, boxes, t, R, matrix_to_rotation_6d(R))


@pytest.mark.parametrize("pose_loss", ["disentangled", "point_matching", "ploss"])
def test_losses_vanish_at_the_ground_truth_whatever_the_query_order(pose_loss):
    target = random_target(3, 3, 0)
    outputs = perfect_outputs(target, 6, 3, order=[4, 0, 2])
    losses = build_criterion(object_models(), pose_loss=pose_loss)(outputs, [target])
    for name, value in losses.items():
        assert value.item() < 1e-4, name


def test_disentangled_terms_match_the_paper_formulas():
    models = object_models(symmetric=(False, False, False))
    target = random_target(2, 3, 1)
    outputs = perfect_outputs(target, 5, 3, order=[1, 3])
    dR = rot([0.0, 0.2, 0.0])
    outputs.rotation[0, 1] = dR @ target.rotation[0]
    outputs.translation[0, 3] = target.translation[1] + torch.tensor([0.03, 0.0, 0.04])
    losses = build_criterion(models)(outputs, [target])
    x = models.points[target.labels[0]]
    expected_rot = (x @ target.rotation[0].T - x @ (dR @ target.rotation[0]).T).norm(dim=-1).mean() / 2
    assert torch.isclose(losses["loss_rot"], expected_rot, atol=1e-6)  # summed, divided by 2 objects
    assert torch.isclose(losses["loss_trans"], torch.tensor(0.05 / 2), atol=1e-6)


def test_point_matching_couples_rotation_and_translation():
    models = object_models(symmetric=(False, False, False))
    target = random_target(1, 3, 2)
    outputs = perfect_outputs(target, 4, 3, order=[0])
    outputs.translation[0, 0] = target.translation[0] + torch.tensor([0.0, 0.0, 0.1])
    pm = build_criterion(models, pose_loss="point_matching")(outputs, [target])
    assert torch.isclose(pm["loss_pm"], torch.tensor(0.1), atol=1e-6)  # a pure shift moves every point 0.1 m


def test_ploss_ignores_symmetry_and_the_full_loss_uses_it():
    points = cylinder_points()
    models = ObjectModels([1], [points], [True])
    target = Target(torch.tensor([0]), torch.tensor([[0.5, 0.5, 0.2, 0.2]]), torch.eye(3)[None], torch.tensor([[0, 0, 1.0]]))
    outputs = perfect_outputs(target, 3, 1, order=[0])
    outputs.rotation[0, 0] = rot([0, 0, np.deg2rad(30.0)])
    assert build_criterion(models, pose_loss="point_matching")(outputs, [target])["loss_pm"] < 2e-5
    assert build_criterion(models, pose_loss="ploss")(outputs, [target])["loss_pm"] > 0.01
    assert build_criterion(models)(outputs, [target])["loss_rot"] < 2e-5


def test_no_object_class_is_weighted_0_4_and_loss_weights_are_the_papers():
    criterion = build_criterion(object_models())
    assert torch.allclose(criterion.empty_weight, torch.tensor([1.0, 1.0, 1.0, 0.4]))
    assert criterion.weight_dict == {"loss_ce": 1.0, "loss_bbox": 5.0, "loss_giou": 2.0, "loss_rot": 0.05, "loss_trans": 0.05}
    assert build_criterion(object_models(), pose_loss="ploss").weight_dict["loss_pm"] == 0.05


def test_the_pose_weights_can_be_set_per_term_and_bad_ones_are_refused():
    criterion = build_criterion(object_models(), weight_rot=2.0)
    assert criterion.weight_dict["loss_rot"] == 2.0 and criterion.weight_dict["loss_trans"] == 0.05
    with pytest.raises(ValueError, match="loss_rot"):
        build_criterion(object_models(), pose_loss="ploss", weight_rot=1.0)
    with pytest.raises(ValueError, match=">= 0"):
        build_criterion(object_models(), weight_trans=float("nan"))


def test_auxiliary_losses_cover_every_decoder_layer_and_weigh_like_their_base_term():
    target = random_target(2, 3, 3)
    last = perfect_outputs(target, 5, 3, order=[0, 1])
    last.aux = [perfect_outputs(random_target(2, 3, 9), 5, 3, order=[2, 3]) for _ in range(3)]
    criterion = build_criterion(object_models())
    losses = criterion(last, [target])
    assert set(losses) == {f"{k}{s}" for k in criterion.weight_dict for s in ["", "_0", "_1", "_2"]}
    expected = sum(v * criterion.weight_dict[k.rstrip("_0123456789")] for k, v in losses.items())
    assert torch.isclose(criterion.weighted_total(losses), expected)


def test_unknown_pose_loss_is_refused():
    with pytest.raises(ValueError, match="pose_loss must be one of"):
        SetCriterion(object_models(), HungarianMatcher(), pose_loss="l2")


def test_micro_batches_with_batch_normalizers_add_up_to_the_full_batch_loss():
    torch.manual_seed(0)
    from model_helpers import tiny_config
    from t6d.models import build_model

    model = build_model(tiny_config()).eval()
    criterion = build_criterion(object_models())
    images = torch.randn(4, 3, 64, 96)
    targets = [random_target(n, 3, i) for i, n in enumerate((1, 3, 0, 2))]
    full = criterion(model(images), targets)  # DETR's own normalisation over the whole batch
    norm = criterion.normalizers(targets, num_queries=6)
    parts = [criterion(model(images[s]), targets[s], norm) for s in (slice(0, 1), slice(1, 3), slice(3, 4))]
    for key, value in full.items():
        assert torch.isclose(sum(p[key] for p in parts), value, atol=1e-5), key


def three_objects(seed: int, depths: tuple[float, float, float]) -> Target:
    """Classes 0, 1 (symmetric), 2 in one image, at random rotations and these depths [m]."""
    return Target(labels=torch.tensor([0, 1, 2]), boxes=torch.tensor([[0.3, 0.3, 0.1, 0.1], [0.5, 0.5, 0.1, 0.1],
                                                                      [0.7, 0.7, 0.1, 0.1]]),
                  rotation=torch.from_numpy(Rotation.random(3, random_state=seed).as_matrix()).float(),
                  translation=torch.tensor([[0.1, 0.0, depths[0]], [-0.2, 0.1, depths[1]], [0.0, 0.2, depths[2]]]))


def optional_term_criterion(term: str, outputs: T6DOutput, target: Target, **weight) -> SetCriterion:
    """The criterion with one optional term weighted on; checks that the paper's criterion has no
    such term, that the weight is set and that the term is 0 for a perfect prediction."""
    assert term not in build_criterion(object_models())(outputs, [target])  # the paper's loss
    criterion = build_criterion(object_models(), **weight)
    assert criterion.weight_dict[term] == next(iter(weight.values()))
    assert criterion(outputs, [target])[term] < 1e-10
    return criterion


def test_the_6d_term_is_off_by_default_and_measures_the_raw_output_against_the_true_columns():
    target = three_objects(3, (0.8, 1.0, 0.9))
    outputs = perfect_outputs(target, 5, 3, order=[0, 1, 2])
    criterion = optional_term_criterion("loss_rot6d", outputs, target, weight_rot6d=2.0)
    # raw outputs off the unit columns by a known amount; the symmetric class 1 is left out
    d6 = outputs.rotation_6d.clone()
    d6[0, 0] *= 3.0  # |a - r|^2 = 4 |r|^2 = 8 (two unit columns)
    d6[0, 1] *= -1.0  # symmetric: not counted
    d6[0, 2, :3] = -d6[0, 2, :3]  # the first column flipped: |2 r1|^2 = 4
    loss = criterion(T6DOutput(outputs.logits, outputs.boxes, outputs.translation, outputs.rotation, d6), [target])
    assert loss["loss_rot6d"].item() == pytest.approx((8.0 + 4.0) / 3, rel=1e-5)
    with pytest.raises(ValueError, match="loss_rot6d"):
        build_criterion(object_models(), weight_rot6d=float("nan"))


def test_the_depth_term_is_off_by_default_and_is_the_relative_error_of_z_alone_for_every_class():
    target = three_objects(4, (0.5, 1.0, 0.8))
    outputs = perfect_outputs(target, 5, 3, order=[2, 0, 4])
    criterion = optional_term_criterion("loss_depth", outputs, target, weight_depth=20.0)
    t = outputs.translation.clone()
    t[0, 2, 2] = 0.55  # +10 % at 0.5 m
    t[0, 0, 2] = 0.9  # -10 % at 1.0 m, the symmetric class 1 counted too
    t[0, 4, 0] += 0.3  # across the ray: loss_trans sees it, the depth term does not
    loss = criterion(T6DOutput(outputs.logits, outputs.boxes, t, outputs.rotation, outputs.rotation_6d), [target])
    assert loss["loss_depth"].item() == pytest.approx((0.1 + 0.1 + 0.0) / 3, rel=1e-5)
    assert loss["loss_trans"].item() == pytest.approx((0.05 + 0.1 + 0.3) / 3, rel=1e-5)
    # a zoomed crop's virtual camera scales every depth by its zoom: the relative error stays
    zoomed_target = Target(target.labels, target.boxes, target.rotation, target.translation * torch.tensor([1, 1, 2.5]))
    zoomed = criterion(T6DOutput(outputs.logits, outputs.boxes, t * torch.tensor([1, 1, 2.5]), outputs.rotation,
                                 outputs.rotation_6d), [zoomed_target])
    assert zoomed["loss_depth"].item() == pytest.approx(loss["loss_depth"].item(), rel=1e-5)
    for bad in (-1.0, float("nan")):
        with pytest.raises(ValueError, match="the weight of loss_depth must be >= 0"):
            build_criterion(object_models(), weight_depth=bad)


def test_the_6d_term_targets_the_allocentric_rotation_of_an_allocentric_head():
    target = random_target(2, 3, 5)
    target = Target(target.labels * 0, target.boxes, target.rotation, target.translation)  # class 0: not symmetric
    allo = egocentric_to_allocentric(target.rotation, target.translation)
    outputs = perfect_outputs(target, 4, 3, order=[0, 1])
    d6 = outputs.rotation_6d.clone()
    d6[0, :2] = matrix_to_rotation_6d(allo)
    allocentric_out = T6DOutput(outputs.logits, outputs.boxes, outputs.translation, outputs.rotation, d6)
    assert build_criterion(object_models(), weight_rot6d=1.0, rotation_frame="allocentric")(
        allocentric_out, [target])["loss_rot6d"] < 1e-10
    assert build_criterion(object_models(), weight_rot6d=1.0)(allocentric_out, [target])["loss_rot6d"] > 1e-3


def test_at_a_half_turn_the_point_distance_has_no_gradient_and_the_6d_term_its_largest():
    """Why ``loss_rot6d`` exists: a rotation turned 180 deg about an axis is a maximum of the point
    distance (its gradient vanishes), while ||a - r||^2 pulls hardest there."""
    # a cylinder's points, scored point to point (not as a symmetric object)
    criterion = build_criterion(ObjectModels([1], [cylinder_points()], [False]), weight_rot6d=1.0)
    R = torch.eye(3)[None]
    t = torch.tensor([[0.0, 0.0, 1.0]])
    target = Target(torch.tensor([0]), torch.tensor([[0.5, 0.5, 0.2, 0.2]]), R, t)

    def grads(angle_deg: float):
        d6 = matrix_to_rotation_6d(rot([0, 0, np.deg2rad(angle_deg)])[None]).requires_grad_(True)
        Rh = rotation_6d_to_matrix(d6)
        rot_loss = point_distance(criterion.points[[0]], R, None, Rh, None).sum()
        g_rot = torch.autograd.grad(rot_loss, d6)[0].norm().item()
        out = perfect_outputs(target, 2, 1, order=[0])
        out = T6DOutput(out.logits, out.boxes, out.translation, Rh[:, None].expand(1, 2, 3, 3),
                        d6[:, None].expand(1, 2, 6))
        g_6d = torch.autograd.grad(criterion(out, [target])["loss_rot6d"], d6)[0].norm().item()
        return g_rot, g_6d

    rot_90, d6_90 = grads(90.0)
    rot_180, d6_180 = grads(178.0)
    assert rot_180 < 0.05 * rot_90  # the point distance is flat at the half turn
    assert d6_180 > 1.3 * d6_90 > 0  # the 6D term's pull grows with the error
