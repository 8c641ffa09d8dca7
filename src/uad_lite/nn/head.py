"""The task-conditioned head: three convolutions, each followed by FiLM from the instruction embedding."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn

LEAKY_SLOPE = 0.02
NORM_EPS = 1e-6


@dataclass(frozen=True)
class HeadConfig:
    """Shape of the head; defaults are the released ``Conv2DFiLMNet(filters=[256, 64, 1], kernels=[3, 3, 1])``.

    `normalize` scales each patch's feature vector to length ``sqrt(in_channels)`` before the first
    convolution: rendered views and photos give DINOv2 patch features of different norms (a median of 50
    in the rendered rooms, 36-53 per photo in the dev set), and the head should see what a patch shows,
    not how strongly.
    """

    in_channels: int = 384
    lang_dim: int = 384
    filters: tuple[int, ...] = (256, 64, 1)
    kernels: tuple[int, ...] = (3, 3, 1)
    normalize: bool = False

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "HeadConfig":
        return cls(d["in_channels"], d["lang_dim"], tuple(d["filters"]), tuple(d["kernels"]),
                   bool(d.get("normalize", False)))


class FiLM(nn.Module):
    """``(1 + gamma(e)) * x + beta(e)`` with zero-initialised linears (RT-1), so it starts as the identity."""

    def __init__(self, lang_dim: int, channels: int):
        super().__init__()
        self.gamma = nn.Linear(lang_dim, channels)
        self.beta = nn.Linear(lang_dim, channels)
        for layer in (self.gamma, self.beta):
            nn.init.zeros_(layer.weight)
            nn.init.zeros_(layer.bias)

    def forward(self, x: torch.Tensor, lang: torch.Tensor) -> torch.Tensor:
        gamma = self.gamma(lang)[:, :, None, None]
        beta = self.beta(lang)[:, :, None, None]
        return (1.0 + gamma) * x + beta


class FiLMHead(nn.Module):
    """conv -> FiLM -> LeakyReLU(0.02) per layer, no activation after the last; replicate padding.

    Split in two for the runtime: :meth:`stem` (the first convolution, which does not see the text) runs
    once per image, :meth:`query` (everything after it) once per instruction. Features of batch 1 and
    N embeddings give N maps without copying the features.
    """

    def __init__(self, config: HeadConfig = HeadConfig()):
        super().__init__()
        self.config = config
        self.convs = nn.ModuleList()
        self.films = nn.ModuleList()
        channels = config.in_channels
        for i, (out, k) in enumerate(zip(config.filters, config.kernels)):
            conv = nn.Conv2d(channels, out, k, padding=k // 2, padding_mode="replicate")
            if i < len(config.filters) - 1:
                nn.init.kaiming_uniform_(conv.weight, a=LEAKY_SLOPE, nonlinearity="leaky_relu")
            else:
                nn.init.xavier_uniform_(conv.weight)
            nn.init.zeros_(conv.bias)
            self.convs.append(conv)
            self.films.append(FiLM(config.lang_dim, out))
            channels = out

    def stem(self, features: torch.Tensor) -> torch.Tensor:
        """B x C x rows x cols features -> the first convolution's output, before FiLM."""
        if self.config.normalize:
            features = nn.functional.normalize(features, dim=1, eps=NORM_EPS) * self.config.in_channels ** 0.5
        return self.convs[0](features)

    def query(self, stem: torch.Tensor, lang: torch.Tensor) -> torch.Tensor:
        """Stem output (batch 1 or B) and B instruction embeddings -> B x 1 x rows x cols logits."""
        x = stem
        last = len(self.convs) - 1
        for i, film in enumerate(self.films):
            x = film(x, lang)
            if i < last:
                x = self.convs[i + 1](nn.functional.leaky_relu(x, LEAKY_SLOPE))
        return x

    def forward(self, features: torch.Tensor, lang: torch.Tensor) -> torch.Tensor:
        return self.query(self.stem(features), lang)
