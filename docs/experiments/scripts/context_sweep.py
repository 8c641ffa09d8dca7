"""head_sweep.py with context channels beside each normalised patch feature: the head's first layer sees both.

    CTX=local|global|both python docs/experiments/scripts/context_sweep.py CACHE NAME OVERRIDES --photos P --out O
local: the feature minus its 5x5 neighbourhood mean; global: the image's mean feature.
"""
import os, runpy
from pathlib import Path
import torch
from torch import nn
import torch.nn.functional as F
from uad_lite.nn import head as H

MODE = os.environ["CTX"]
PARTS = {"local": 2, "global": 2, "both": 3}[MODE]
orig_init = H.FiLMHead.__init__


def init(self, config=H.HeadConfig()):
    orig_init(self, config)
    c0 = self.convs[0]
    conv = nn.Conv2d(config.in_channels * PARTS, c0.out_channels, c0.kernel_size, padding=c0.padding,
                     padding_mode="replicate")
    nn.init.kaiming_uniform_(conv.weight, a=H.LEAKY_SLOPE, nonlinearity="leaky_relu")
    nn.init.zeros_(conv.bias)
    self.convs[0] = conv


def stem(self, features):
    n = F.normalize(features, dim=1, eps=H.NORM_EPS) * self.config.in_channels ** 0.5
    parts = [n]
    if MODE in ("local", "both"):
        parts.append(n - F.avg_pool2d(F.pad(n, (2, 2, 2, 2), mode="replicate"), 5, 1))
    if MODE in ("global", "both"):
        parts.append(n.mean((2, 3), keepdim=True).expand_as(n))
    return self.convs[0](torch.cat(parts, 1))


H.FiLMHead.__init__ = init
H.FiLMHead.stem = stem
runpy.run_path(str(Path(__file__).with_name("head_sweep.py")), run_name="__main__")
