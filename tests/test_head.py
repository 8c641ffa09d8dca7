"""The FiLM head's feature scalings: none, per patch, per image."""

import pytest

from uad_lite.errors import ConfigError
from uad_lite.nn.headconfig import FEATURE_SCALES, HeadConfig

torch = pytest.importorskip("torch")

from uad_lite.nn.head import FiLMHead  # noqa: E402

CONFIG = dict(in_channels=16, lang_dim=8, filters=(12, 6, 1), kernels=(1, 3, 1))


def _head(normalize: str) -> FiLMHead:
    torch.manual_seed(0)
    head = FiLMHead(HeadConfig(**CONFIG, normalize=normalize))
    with torch.no_grad():
        for p in head.parameters():
            p.add_(0.1 * torch.randn_like(p))  # FiLM starts as the identity; make it see the text
    return head.eval()


def test_a_patch_normalised_head_sees_directions_not_norms():
    feats, text = torch.randn(1, 16, 5, 7), torch.randn(3, 8)
    scale = torch.rand(1, 1, 5, 7) * 10 + 0.1   # every patch scaled differently
    with torch.no_grad():
        assert torch.allclose(_head("patch")(feats, text), _head("patch")(feats * scale, text), atol=1e-5)
        for other in ("none", "image"):
            assert not torch.allclose(_head(other)(feats, text), _head(other)(feats * scale, text), atol=1e-3)


def test_an_image_normalised_head_ignores_the_image_scale_but_keeps_relative_strength():
    feats, text = torch.randn(1, 16, 5, 7), torch.randn(3, 8)
    head = _head("image")
    with torch.no_grad():
        assert torch.allclose(head(feats, text), head(feats * 6.5, text), atol=1e-5)
        head.convs[0] = torch.nn.Identity()   # look at what the first convolution is given
        seen = head.stem(feats * 6.5)
    lengths = seen.norm(dim=1)
    assert torch.allclose(lengths.mean(), torch.tensor(4.0), atol=1e-5)        # sqrt(16) on average
    assert torch.allclose(lengths / lengths.mean(), feats.norm(dim=1) / feats.norm(dim=1).mean(), atol=1e-5)


def test_the_patch_normalised_features_have_length_sqrt_channels():
    head = _head("patch")
    head.convs[0] = torch.nn.Identity()
    with torch.no_grad():
        norms = head.stem(torch.randn(2, 16, 4, 4) * 7).norm(dim=1)
    assert torch.allclose(norms, torch.full_like(norms, 4.0), atol=1e-5)


def test_configs_name_a_scale_and_older_bool_configs_still_load():
    d = HeadConfig(**CONFIG).to_dict()
    assert d["normalize"] == "none"
    del d["normalize"]
    assert HeadConfig.from_dict(d).normalize == "none"
    assert HeadConfig.from_dict({**d, "normalize": True}).normalize == "patch"
    assert HeadConfig.from_dict({**d, "normalize": False}).normalize == "none"
    assert [HeadConfig.from_dict({**d, "normalize": s}).normalize for s in FEATURE_SCALES] == list(FEATURE_SCALES)
    with pytest.raises(ConfigError, match="one of none, patch, image"):
        HeadConfig.from_dict({**d, "normalize": "layer"})
