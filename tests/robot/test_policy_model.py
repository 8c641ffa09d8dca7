import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from scipy.spatial.transform import Rotation  # noqa: E402

from uad_lite.robot.policy.data import rotation_target  # noqa: E402
from uad_lite.robot.policy.observations import proprio_features  # noqa: E402
from uad_lite.robot.policy.train import random_mirror  # noqa: E402
from uad_lite.robot.policy.model import (KeyframePolicy, PolicyConfig, decode_action, decode_angles,  # noqa: E402
                                         policy_loss, rotation_soft_labels)

LOW, HIGH = (0.15, -0.55, 0.005), (0.85, 0.55, 0.7)
TINY = dict(dim=16, layers=1, heads=2, stem=(8, 16), rot_bins=36)


def tiny_policy(kind="rgb", views=2, size=(32, 48), seed=0):
    torch.manual_seed(seed)
    return KeyframePolicy(PolicyConfig(kind=kind, views=views, low=LOW, high=HIGH, max_steps=7, image_size=size,
                                       **TINY))


def batch(policy, b=3, seed=0):
    g = torch.Generator().manual_seed(seed)
    c = policy.config
    v, (h, w) = c.views, c.image_size
    cv = {"rgb": 3, "oracle": 1, "affordance": 1, "geometry": 0}.get(c.kind)
    visual = torch.rand(b, v, cv, h, w, generator=g) * 2 - 1 if cv is not None else \
        torch.randn(b, v, c.feature_dim, 3, 4)
    geom = torch.rand(b, v, 4, h, w, generator=g) * 2 - 1
    valid = torch.rand(b, v, h, w, generator=g) > 0.3
    proprio = torch.rand(b, 11, generator=g) * 2 - 1
    return visual, geom, valid, proprio, torch.tensor([0, 2, 9])[:b]


@pytest.mark.parametrize("kind", ["rgb", "oracle", "dinov2", "geometry"])
def test_output_shapes(kind):
    p = tiny_policy(kind)
    visual, *rest = batch(p)
    vis = p.visual(visual)
    assert vis.shape == (3, 2, {"oracle": 1, "geometry": 0}.get(kind, 3), 32, 48)
    assert vis.numel() == 0 or vis.abs().max() <= 1
    out = p(vis, *rest)
    assert out["pos"].shape == (3, 3) and out["rot_logits"].shape == (3, 3, 36) and out["grip_logit"].shape == (3,)
    assert out["weights"].shape == (3, 2 * 32 * 48 + 1) and out["votes"].shape == (3, 2 * 32 * 48 + 1, 3)
    torch.testing.assert_close(out["weights"].sum(1), torch.ones(3))


def test_position_is_a_weighted_vote_of_valid_points_and_the_tcp():
    p = tiny_policy()
    visual, geom, valid, proprio, step = batch(p)
    out = p(p.visual(visual), geom, valid, proprio, step)
    w = out["weights"][:, :-1].reshape(3, 2, 32, 48)
    assert torch.all(w[~valid] == 0)  # points outside the workspace never vote
    # Untrained, offsets are zero: every vote is its point's world position, and the TCP votes for itself.
    xyz = p.denormalise(geom[:, :, 1:4], 2).permute(0, 1, 3, 4, 2).reshape(3, -1, 3)
    torch.testing.assert_close(out["votes"][:, :-1], xyz)
    torch.testing.assert_close(out["votes"][:, -1], p.denormalise(proprio[:, :3], 1))
    torch.testing.assert_close(out["pos"], (out["weights"][..., None] * out["votes"]).sum(1))


def test_visual_votes_add_a_projection_of_the_visual_channels_to_the_vote_logits():
    plain = tiny_policy("oracle")
    torch.manual_seed(0)
    votes = KeyframePolicy(PolicyConfig(**{**plain.config.to_dict(), "visual_votes": True}))
    visual, geom, valid, proprio, step = batch(plain)
    before = plain(visual, geom, valid, proprio, step)
    torch.testing.assert_close(votes(visual, geom, valid, proprio, step)["pos"], before["pos"])  # starts at zero
    with torch.no_grad():
        votes.vote_prior.weight.fill_(3.0)
    after = votes(visual, geom, valid, proprio, step)
    # Each pixel's weight is multiplied by exp(3 * its mask value), renormalised over the candidates.
    ratio = after["weights"] / before["weights"]
    pixel = torch.cat([visual[:, :, 0].flatten(1), torch.zeros(3, 1)], dim=1)
    expect = torch.exp(3 * pixel)
    expect = expect / (expect * before["weights"]).sum(1, keepdim=True)
    seen = before["weights"] > 0
    torch.testing.assert_close(ratio[seen], expect[seen], rtol=1e-4, atol=1e-5)
    assert KeyframePolicy(PolicyConfig(**{**plain.config.to_dict(), "kind": "geometry", "visual_votes": True})).vote_prior is None


def test_height_votes_scale_each_pixels_height_and_keep_its_xy_offset():
    plain = tiny_policy("oracle")
    torch.manual_seed(0)
    tall = KeyframePolicy(PolicyConfig(**{**plain.config.to_dict(), "height_votes": True}))
    tall.load_state_dict(plain.state_dict())
    visual, geom, valid, proprio, step = batch(plain)
    torch.testing.assert_close(tall(visual, geom, valid, proprio, step)["votes"],
                               plain(visual, geom, valid, proprio, step)["votes"])  # untrained: a vote is its point
    with torch.no_grad():
        for m in (plain, tall):
            m.out.bias.copy_(torch.tensor([0.0, 0.1, -0.2, math.log(0.5)]))  # offsets 1 / -2 cm; z factor 0.5
    xyz = plain.denormalise(geom[:, :, 1:4], 2).permute(0, 1, 3, 4, 2).reshape(3, -1, 3)
    votes, before = (m(visual, geom, valid, proprio, step)["votes"] for m in (tall, plain))
    torch.testing.assert_close(votes[:, :-1, :2], xyz[..., :2] + torch.tensor([0.01, -0.02]))
    torch.testing.assert_close(votes[:, :-1, 2], 0.5 * xyz[..., 2])  # 2 cm up votes for 1 cm, 4 cm up for 2 cm
    torch.testing.assert_close(before[:, :-1, 2], xyz[..., 2] + plain.config.offset_scale_m * math.log(0.5))
    torch.testing.assert_close(votes[:, -1], before[:, -1])  # the TCP's vote keeps its offset


def test_random_mirror_gives_the_samples_of_the_mirrored_scene():
    rng = np.random.default_rng(0)
    M = np.diag([1.0, -1.0, 1.0])
    wxyz = lambda R: np.roll(Rotation.from_matrix(R).as_quat(), 1)  # noqa: E731
    proprio, target, rot, mirrored = [], [], [], []
    for R_tcp, R_goal in Rotation.random(8, random_state=1).as_matrix().reshape(4, 2, 3, 3):
        tcp, goal = rng.uniform(LOW, HIGH), rng.uniform(LOW, HIGH)
        raw, action = np.r_[tcp, wxyz(R_tcp), 0.03, 1.0], np.r_[goal, Rotation.from_matrix(R_goal).as_rotvec(), 0.0]
        proprio.append(proprio_features(raw, LOW, HIGH))
        target.append(goal)
        rot.append(rotation_target(raw, action))
        # The same keyframe in the scene mirrored in y = 0, written as a demonstration of that scene would be.
        raw_m = np.r_[tcp * [1, -1, 1], wxyz(M @ R_tcp @ M), 0.03, 1.0]
        action_m = np.r_[goal * [1, -1, 1], Rotation.from_matrix(M @ R_goal @ M).as_rotvec(), 0.0]
        mirrored.append((proprio_features(raw_m, LOW, HIGH), goal * [1, -1, 1], rotation_target(raw_m, action_m)))
    f32 = lambda x: torch.tensor(np.array(x), dtype=torch.float32)  # noqa: E731
    proprio, target, rot = f32(proprio), f32(target), f32(rot)
    p = tiny_policy(views=3)
    visual, geom, valid, _, _ = batch(p, b=4)
    order = [0, 2, 1]  # pour's cameras: the front one sees itself mirrored, left and right each other
    out = random_mirror(visual, geom, valid, proprio, target, rot, 1.0, order, torch.Generator().manual_seed(0))
    for got, i in zip(out[3:], range(3)):
        torch.testing.assert_close(got, f32([m[i] for m in mirrored]), rtol=0, atol=1e-5)
    assert torch.equal(out[0], visual[:, order].flip(-1)) and torch.equal(out[2], valid[:, order].flip(-1))
    assert torch.equal(out[1][:, :, 2], -geom[:, order, 2].flip(-1))  # world y, the other channels as they are
    assert torch.equal(out[1][:, :, [0, 1, 3]], geom[:, order][:, :, [0, 1, 3]].flip(-1))
    twice = random_mirror(*out, 1.0, order, torch.Generator().manual_seed(0))
    for a, b in zip(twice, (visual, geom, valid, proprio, target, rot)):
        torch.testing.assert_close(a, b, rtol=0, atol=1e-6)
    some = random_mirror(visual, geom, valid, proprio, target, rot, 0.5, order, torch.Generator().manual_seed(1))
    flipped = (some[4][:, 1] != target[:, 1]).tolist()
    assert any(flipped) and not all(flipped)  # a share of the samples, each one whole
    assert all(torch.equal(some[0][i], visual[i]) for i in range(4) if not flipped[i])
    g = torch.Generator().manual_seed(1)
    state = g.get_state()
    same = random_mirror(visual, geom, valid, proprio, target, rot, 0.0, order, g)
    assert same[0] is visual and same[4] is target and torch.equal(g.get_state(), state)


def test_soft_labels_and_decoding_round_trip():
    angles = torch.tensor([[0.3, -2.9, 3.1]])
    labels = rotation_soft_labels(angles, 72)
    torch.testing.assert_close(labels.sum(-1), torch.ones(1, 3))
    decoded = decode_angles(torch.log(labels[0]))
    d = (decoded - angles[0].numpy() + math.pi) % (2 * math.pi) - math.pi
    assert np.abs(d).max() < math.radians(1.0)  # sub-bin (5 degree bins) precision, across the +-pi seam


def test_decode_action_inverts_the_rotation_target():
    R_tcp = Rotation.from_euler("xyz", [170, 10, 40], degrees=True)
    x, y, z, w = R_tcp.as_quat()
    proprio = np.array([0.5, 0.1, 0.2, w, x, y, z, 0.08, 0.0])
    R_goal = Rotation.from_euler("xyz", [90, -20, 115], degrees=True)
    action = np.concatenate([[0.55, 0.0, 0.3], R_goal.as_rotvec(), [1.0]]).astype(np.float32)
    target = torch.from_numpy(rotation_target(proprio, action))[None]
    out = {"pos": torch.tensor([[0.55, 0.0, 0.3]]), "rot_logits": torch.log(rotation_soft_labels(target, 72)),
           "grip_logit": torch.tensor([3.0])}
    got = decode_action(out, proprio)
    np.testing.assert_allclose(got[:3], action[:3], atol=1e-6)
    assert got[6] == 1.0
    err = (Rotation.from_rotvec(got[3:6]) * R_goal.inv()).magnitude()
    assert np.degrees(err) < 1.5


def test_loss_is_zero_mean_error_at_the_target():
    p = tiny_policy()
    visual, geom, valid, proprio, step = batch(p)
    out = p(p.visual(visual), geom, valid, proprio, step)
    target = out["pos"].detach()
    losses = policy_loss(out, target, torch.zeros(3, 3), torch.ones(3))
    assert float(losses["pos_cm"]) < 1e-4
    assert float(losses["vote_cm"]) > 0  # the votes themselves are spread out
    losses["loss"].backward()
    assert all(torch.isfinite(q.grad).all() for q in p.parameters() if q.grad is not None)
