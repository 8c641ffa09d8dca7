"""The FiLM head's optional per-patch feature normalisation."""

import pytest

torch = pytest.importorskip("torch")

from uad_lite.nn.head import FiLMHead, HeadConfig  # noqa: E402

CONFIG = dict(in_channels=16, lang_dim=8, filters=(12, 6, 1), kernels=(1, 3, 1))


def _head(normalize: bool) -> FiLMHead:
    torch.manual_seed(0)
    head = FiLMHead(HeadConfig(**CONFIG, normalize=normalize))
    with torch.no_grad():
        for p in head.parameters():
            p.add_(0.1 * torch.randn_like(p))  # FiLM starts as the identity; make it see the text
    return head.eval()


def test_a_normalised_head_sees_directions_not_norms():
    feats, text = torch.randn(1, 16, 5, 7), torch.randn(3, 8)
    scale = torch.rand(1, 1, 5, 7) * 10 + 0.1   # every patch scaled differently
    head = _head(True)
    with torch.no_grad():
        assert torch.allclose(head(feats, text), head(feats * scale, text), atol=1e-5)
        assert not torch.allclose(_head(False)(feats, text), _head(False)(feats * scale, text), atol=1e-3)


def test_the_normalised_features_have_length_sqrt_channels():
    head = _head(True)
    head.convs[0] = torch.nn.Identity()   # look at what the first convolution is given
    with torch.no_grad():
        norms = head.stem(torch.randn(2, 16, 4, 4) * 7).norm(dim=1)
    assert torch.allclose(norms, torch.full_like(norms, 4.0), atol=1e-5)


def test_configs_without_the_key_load_unnormalised():
    d = HeadConfig(**CONFIG).to_dict()
    del d["normalize"]
    assert HeadConfig.from_dict(d).normalize is False
    assert HeadConfig.from_dict({**d, "normalize": True}).normalize is True
