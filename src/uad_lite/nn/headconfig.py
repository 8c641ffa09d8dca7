"""The FiLM head's shape and constants, without torch: the torch head (:mod:`.head`) and the torch-free ONNX
builder (``uad_lite.export.graphs``) read the same definitions."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from ..errors import ConfigError

LEAKY_SLOPE = 0.02
NORM_EPS = 1e-6
# How the backbone's patch features are scaled before the first convolution (HeadConfig.normalize):
# "none" as they come; "patch": each patch's vector to length sqrt(C), so that a weak patch has the same say
# as a strong one; "image": every patch by one factor, the image's mean patch length (to length sqrt(C) on
# average), so that the image's overall scale goes but each patch keeps its strength relative to the others.
FEATURE_SCALES = ("none", "patch", "image")
_LEGACY_SCALES = {False: "none", True: "patch"}  # configs written before "image" existed store a bool


def feature_scale(value) -> str:
    """The feature scaling a config names (a name of FEATURE_SCALES, or the older bool)."""
    scale = _LEGACY_SCALES.get(value, value) if isinstance(value, bool) else value
    if scale not in FEATURE_SCALES:
        raise ConfigError(f"head normalize must be one of {', '.join(FEATURE_SCALES)}, got {value!r}")
    return scale


@dataclass(frozen=True)
class HeadConfig:
    """Shape of the head; defaults are the released ``Conv2DFiLMNet(filters=[256, 64, 1], kernels=[3, 3, 1])``.

    `normalize` is how the patch features are scaled first (one of FEATURE_SCALES): rendered views and photos
    give DINOv2 patch features of different norms (a median of 50 in the rendered rooms, 36-53 per photo in
    the dev set), and the head should see what a patch shows, not how strongly the whole image does.
    """

    in_channels: int = 384
    lang_dim: int = 384
    filters: tuple[int, ...] = (256, 64, 1)
    kernels: tuple[int, ...] = (3, 3, 1)
    normalize: str = "none"

    def __post_init__(self):
        object.__setattr__(self, "normalize", feature_scale(self.normalize))

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "HeadConfig":
        return cls(d["in_channels"], d["lang_dim"], tuple(d["filters"]), tuple(d["kernels"]),
                   d.get("normalize", "none"))
