"""`KeyframePolicy`: a multi-view transformer (in the spirit of RVT) from camera channels and proprioception to
the next keyframe.

Per camera, the channels [visual representation, depth, x, y, z, u, v] go through a small convolutional stem
to 8 x 8 patch tokens (patches of 16 x 16 pixels at 128 x 128) with a learned camera embedding. The tokens of
every camera and one proprioception token (proprioception and the keyframe index) go through a transformer
encoder. Then:

- **translation**: a convolutional decoder with a skip connection from the stem turns each camera's tokens
  into a logit and a 3-D offset per pixel (computed at a quarter of the resolution, bilinearly upsampled). The position is the softmax-weighted average, over every pixel
  of every camera that lies inside the workspace plus the current TCP position (logit and offset from the
  proprioception token), of that point's world xyz plus its offset. Each candidate votes for a point next to
  itself, so the prediction moves with the objects in the scene: this is what lets 10 demonstrations cover new
  poses (regressing coordinates from a pooled vector memorises the training layouts instead). With
  `height_votes` a pixel's vote height is a learned multiple of its own height above the table (z = 0) instead
  of its height plus an offset, so that predicted heights scale with the objects' sizes. Without `robot_votes`
  the robot's own pixels do not vote (they stay in the input), so the keyframe is voted from the scene or the TCP.
- **rotation**: the keyframe's rotation relative to the current TCP rotation, as three Euler angles, each a
  classification over `rot_bins` bins (as in RVT; bins pick one of several demonstrated rotations instead of
  averaging them), read from the proprioception token and the mean and max of the camera tokens;
- **gripper**: one logit from the same features.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np
import torch
import torch.nn.functional as F
from scipy.spatial.transform import Rotation
from torch import nn

from .data import EULER
from .observations import PROPRIO_DIM, observation_kind, rotation_matrix


@dataclass
class PolicyConfig:
    """Architecture of a `KeyframePolicy` (saved with its checkpoint)."""

    kind: str  # the observation kind (`observations.OBSERVATION_KINDS`)
    views: int
    low: tuple[float, float, float]
    high: tuple[float, float, float]
    max_steps: int = 11
    image_size: tuple[int, int] = (128, 128)
    dim: int = 64
    layers: int = 4
    heads: int = 4
    dropout: float = 0.0
    rot_bins: int = 72
    feature_dim: int = 384
    offset_scale_m: float = 0.1
    stem: tuple[int, int] = field(default=(32, 64))
    visual_votes: bool = False  # add a learned 1x1 projection of the visual channels to each pixel's vote logit
    height_votes: bool = False  # a pixel votes for a height that is a learned multiple of its own (table: z = 0)
    robot_votes: bool = True  # the robot's own pixels vote too (False: only the scene's; inputs keep them)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "PolicyConfig":
        d = dict(d)
        if "obs" in d:  # checkpoints from before the kind had its name
            d["kind"] = d.pop("obs")
        for k in ("low", "high", "image_size", "stem"):
            d[k] = tuple(d[k])
        return cls(**d)


def _conv(cin: int, cout: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride=stride, padding=1), nn.GroupNorm(8, cout), nn.GELU())


class KeyframePolicy(nn.Module):
    """Camera channels + proprioception -> keyframe (position, rotation bins, gripper); see the module docstring."""

    def __init__(self, config: PolicyConfig):
        super().__init__()
        self.config = c = config
        if c.image_size[0] % 16 or c.image_size[1] % 16:
            raise ValueError(f"image size must be a multiple of 16, got {c.image_size}")
        self.kind = kind = observation_kind(c.kind)
        if kind.reduced:
            self.reduce = nn.Conv2d(c.feature_dim, kind.channels, 1)
            self.register_buffer("feature_mean", torch.zeros(c.feature_dim))
            self.register_buffer("feature_std", torch.ones(c.feature_dim))
        cin = kind.channels + 4 + 2
        s1, s2 = c.stem
        self.stem1 = _conv(cin, s1, stride=2)
        self.stem2 = _conv(s1, s2, stride=2)
        self.patch = nn.Conv2d(s2, c.dim, 4, stride=4)
        self.view_embed = nn.Parameter(torch.randn(c.views, c.dim) * 0.02)
        self.proprio = nn.Sequential(nn.Linear(PROPRIO_DIM + c.max_steps, c.dim), nn.GELU(), nn.Linear(c.dim, c.dim))
        layer = nn.TransformerEncoderLayer(c.dim, c.heads, 2 * c.dim, c.dropout, activation="gelu",
                                           batch_first=True, norm_first=True)
        self.transformer = nn.TransformerEncoder(layer, c.layers, enable_nested_tensor=False)
        self.norm = nn.LayerNorm(c.dim)
        self.up = _conv(c.dim + s2, s1)
        self.out = nn.Conv2d(s1, 4, 1)
        self.tcp_out = nn.Linear(c.dim, 4)
        self.action_head = nn.Sequential(nn.Linear(3 * c.dim, 2 * c.dim), nn.GELU(),
                                         nn.Linear(2 * c.dim, 3 * c.rot_bins + 1))
        self.vote_prior = nn.Conv2d(kind.channels, 1, 1) if c.visual_votes and kind.channels else None
        for m in (self.out, self.tcp_out, self.vote_prior):  # start with uniform weights and zero offsets
            if m is None:
                continue
            nn.init.zeros_(m.weight)
            nn.init.zeros_(m.bias)
        low, high = torch.tensor(c.low, dtype=torch.float32), torch.tensor(c.high, dtype=torch.float32)
        self.register_buffer("low", low)
        self.register_buffer("high", high)
        h, w = c.image_size
        v, u = torch.meshgrid(torch.linspace(-1, 1, h), torch.linspace(-1, 1, w), indexing="ij")
        self.register_buffer("uv", torch.stack([u, v]))

    def set_feature_stats(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        """Per-channel mean and std of the DINOv2 features (from the training demos)."""
        self.feature_mean.copy_(mean)
        self.feature_std.copy_(std.clamp_min(1e-3))

    def visual(self, vis: torch.Tensor) -> torch.Tensor:
        """(B, V, Cv, h, w) visual input -> (B, V, c, H, W) channels in (-1, 1) (raw features: standardise,
        reduce, upsample, tanh)."""
        if not self.kind.reduced:
            return vis
        b, v = vis.shape[:2]
        x = (vis.flatten(0, 1).float() - self.feature_mean[:, None, None]) / self.feature_std[:, None, None]
        x = F.interpolate(self.reduce(x), size=self.config.image_size, mode="bilinear", align_corners=False)
        return torch.tanh(x).unflatten(0, (b, v))

    def denormalise(self, p: torch.Tensor, dim: int) -> torch.Tensor:
        """Workspace-normalised coordinates in (-1, 1) along `dim` -> metres."""
        shape = [1] * p.dim()
        shape[dim] = 3
        low, high = self.low.view(shape), self.high.view(shape)
        return low + (p + 1.0) * 0.5 * (high - low)

    def forward(self, visual, geom, valid, proprio, step) -> dict[str, torch.Tensor]:
        """`visual` (B, V, c, H, W) from `visual()`, `geom` (B, V, 4, H, W), `valid` (B, V, H, W) bool,
        `proprio` (B, 11), `step` (B,) long."""
        c = self.config
        b, v, _, h, w = geom.shape
        x = torch.cat([visual, geom, self.uv.expand(b, v, 2, h, w)], dim=2).flatten(0, 1)
        s1 = self.stem1(x)
        s2 = self.stem2(s1)
        t = self.patch(s2)  # (B V, D, h/16, w/16)
        gh, gw = t.shape[2:]
        tokens = t.flatten(2).transpose(1, 2).unflatten(0, (b, v)) + self.view_embed[None, :, None]
        steps = F.one_hot(step.clamp(max=c.max_steps - 1), c.max_steps).float()
        p = self.proprio(torch.cat([proprio, steps], dim=1))
        seq = self.norm(self.transformer(torch.cat([p[:, None], tokens.flatten(1, 2)], dim=1)))
        p_out, tok = seq[:, 0], seq[:, 1:]

        grid = tok.reshape(b * v, gh, gw, c.dim).permute(0, 3, 1, 2)
        y = F.interpolate(grid, size=s2.shape[2:], mode="bilinear", align_corners=False)
        y = self.out(self.up(torch.cat([y, s2], dim=1)))
        y = F.interpolate(y, size=(h, w), mode="bilinear", align_corners=False).unflatten(0, (b, v))
        logits = y[:, :, 0]
        if self.vote_prior is not None:  # a direct path from what a pixel shows to how much its vote counts
            logits = logits + self.vote_prior(visual.flatten(0, 1)).unflatten(0, (b, v))[:, :, 0]
        logits = logits.masked_fill(~valid, float("-inf"))
        points = self.denormalise(geom[:, :, 1:4], 2)
        votes = points + c.offset_scale_m * y[:, :, 1:4]
        if c.height_votes:  # heights scale with the object: a twice as thick object is grasped twice as high
            votes = torch.cat([votes[:, :, :2], points[:, :, 2:] * torch.exp(y[:, :, 3:4].clamp(-4, 4))], dim=2)
        tcp = self.tcp_out(p_out)
        tcp_vote = self.denormalise(proprio[:, :3], 1) + c.offset_scale_m * tcp[:, 1:]
        all_logits = torch.cat([logits.flatten(1), tcp[:, :1]], dim=1)
        all_votes = torch.cat([votes.permute(0, 1, 3, 4, 2).reshape(b, -1, 3), tcp_vote[:, None]], dim=1)
        weights = torch.softmax(all_logits, dim=1)
        pos = (weights[..., None] * all_votes).sum(1)

        head = self.action_head(torch.cat([p_out, tok.mean(1), tok.max(1).values], dim=1))
        return {"pos": pos, "weights": weights, "votes": all_votes,
                "rot_logits": head[:, :-1].reshape(b, 3, c.rot_bins), "grip_logit": head[:, -1]}


def bin_centres(bins: int) -> torch.Tensor:
    return -math.pi + (torch.arange(bins, dtype=torch.float32) + 0.5) * (2 * math.pi / bins)


def rotation_soft_labels(angles: torch.Tensor, bins: int, sigma_bins: float = 1.0) -> torch.Tensor:
    """(B, 3) angles -> (B, 3, bins) circular Gaussian labels (sum 1) around each angle."""
    d = angles[..., None] - bin_centres(bins).to(angles)
    d = torch.remainder(d + math.pi, 2 * math.pi) - math.pi
    logits = -0.5 * (d / (sigma_bins * 2 * math.pi / bins)) ** 2
    return torch.softmax(logits, dim=-1)


def policy_loss(out: dict, target_pos, target_rot, target_grip, vote_weight: float = 0.5) -> dict[str, torch.Tensor]:
    """Position L1 and the weighted mean of every candidate's vote error (both in cm), rotation-bin cross
    entropy (sum of the three angles), gripper binary cross entropy."""
    pos = (out["pos"] - target_pos).abs().sum(-1).mean() / 0.01
    vote = (out["weights"] * (out["votes"] - target_pos[:, None]).abs().sum(-1)).sum(1).mean() / 0.01
    bins = out["rot_logits"].shape[-1]
    labels = rotation_soft_labels(target_rot, bins)
    rot = -(labels * torch.log_softmax(out["rot_logits"], -1)).sum(-1).sum(-1).mean()
    grip = F.binary_cross_entropy_with_logits(out["grip_logit"], target_grip)
    total = pos + vote_weight * vote + rot + grip
    return {"loss": total, "pos_cm": pos.detach(), "vote_cm": vote.detach(), "rot": rot.detach(),
            "grip": grip.detach()}


def decode_angles(rot_logits: torch.Tensor) -> np.ndarray:
    """(3, bins) logits -> 3 angles: the best bin, refined by the soft-argmax over it and its two neighbours."""
    bins = rot_logits.shape[-1]
    width = 2 * math.pi / bins
    centres = bin_centres(bins).numpy()
    out = []
    for row in rot_logits.detach().float().numpy():
        j = int(row.argmax())
        near = row[[(j - 1) % bins, j, (j + 1) % bins]]
        p = np.exp(near - near.max())
        p /= p.sum()
        out.append(centres[j] + width * float(p @ np.array([-1.0, 0.0, 1.0])))
    return np.array(out)


def decode_action(out: dict, proprio_raw: np.ndarray, index: int = 0) -> np.ndarray:
    """Model output (batch item `index`) + the raw proprioception -> action [x, y, z, rotvec, gripper]."""
    pos = out["pos"][index].detach().double().numpy()
    delta = Rotation.from_euler(EULER, decode_angles(out["rot_logits"][index])).as_matrix()
    R = rotation_matrix(np.asarray(proprio_raw)[3:7]) @ delta
    close = float(torch.sigmoid(out["grip_logit"][index]) >= 0.5)
    return np.concatenate([pos, Rotation.from_matrix(R).as_rotvec(), [close]]).astype(np.float32)
