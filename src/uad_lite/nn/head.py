"""The task-conditioned head: three convolutions, each followed by FiLM from the instruction embedding."""

from __future__ import annotations

import torch
from torch import nn

from .headconfig import LEAKY_SLOPE, NORM_EPS, HeadConfig

__all__ = ["FiLM", "FiLMHead", "HeadConfig", "LEAKY_SLOPE", "NORM_EPS", "scale_features"]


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
        return self.convs[0](scale_features(features, self.config.normalize))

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


def _patch_lengths(features: torch.Tensor) -> torch.Tensor:
    return features.norm(dim=1, keepdim=True).clamp_min(NORM_EPS)


def _image_length(features: torch.Tensor) -> torch.Tensor:
    return features.norm(dim=1, keepdim=True).mean(dim=(2, 3), keepdim=True).clamp_min(NORM_EPS)


_DIVISORS = {"patch": _patch_lengths, "image": _image_length}  # FEATURE_SCALES other than "none"


def scale_features(features: torch.Tensor, scale: str) -> torch.Tensor:
    """B x C x rows x cols features scaled as HeadConfig.normalize names (see FEATURE_SCALES)."""
    if scale == "none":
        return features
    return features / _DIVISORS[scale](features) * features.shape[1] ** 0.5
