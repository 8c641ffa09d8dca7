"""Checkpoints without pickle: what training resume, export and robot policies read and write."""

import math

import numpy as np
import pytest
import torch

from hostile import malicious_checkpoint
from uad_lite.errors import WeightsError
from uad_lite.nn.statefile import load_state, save_state


def test_a_nested_training_state_round_trips_exactly(tmp_path):
    shared = torch.arange(6.0)
    optimizer = torch.optim.AdamW(torch.nn.Linear(3, 2).parameters(), lr=1e-3)
    optimizer.zero_grad()
    sum(p.sum() for group in optimizer.param_groups for p in group["params"]).backward()
    optimizer.step()
    state = {
        "optimizer": optimizer.state_dict(),                 # int keys, tuples (betas), 0-d step tensors
        "numpy_rng": np.random.default_rng(5).bit_generator.state,   # 128-bit integers
        "torch_rng": torch.get_rng_state(),
        "tensors": [shared, shared[2:], torch.ones(2, 3).t(), torch.tensor(True), torch.zeros(2, dtype=torch.bfloat16)],
        "values": {"nan": math.nan, "inf": -math.inf, "none": None, "flag": False, "text": "é", "empty": {}, "list": []},
        "shift_m": (0.05, 0.0, 0.02),
        "user": {"__tensor__": "not a reference", "__tuple__": [1]},   # the encoding's own markers, as data
    }
    save_state(tmp_path / "s.pt", state)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.pt"]     # written atomically, nothing left over
    back = load_state(tmp_path / "s.pt")
    assert back["optimizer"]["param_groups"] == state["optimizer"]["param_groups"]
    assert back["optimizer"]["state"].keys() == state["optimizer"]["state"].keys() == {0, 1}
    for key, value in state["optimizer"]["state"][0].items():
        torch.testing.assert_close(back["optimizer"]["state"][0][key], value, rtol=0, atol=0)
    assert back["numpy_rng"] == state["numpy_rng"] and back["shift_m"] == (0.05, 0.0, 0.02)
    for a, b in zip(back["tensors"], state["tensors"]):
        assert a.dtype == b.dtype and a.shape == b.shape and torch.equal(a, b)
    values = back["values"]
    assert math.isnan(values.pop("nan")) and values == {k: v for k, v in state["values"].items() if k != "nan"}
    assert back["user"] == state["user"]
    torch.set_rng_state(back["torch_rng"])                  # usable as what it was
    restored = torch.optim.AdamW(torch.nn.Linear(3, 2).parameters(), lr=1e-3)
    restored.load_state_dict(back["optimizer"])


def test_unsupported_values_are_refused_when_saving(tmp_path):
    with pytest.raises(TypeError, match="cannot hold a ndarray"):
        save_state(tmp_path / "s.pt", {"a": np.zeros(3)})
    assert list(tmp_path.iterdir()) == []


def test_a_pickled_payload_is_refused_and_never_runs(tmp_path):
    from uad_lite.nn.model import load_checkpoint

    marker = tmp_path / "owned"
    path = malicious_checkpoint(tmp_path / "evil.pt", marker, format="uad-lite-checkpoint", head={})
    with pytest.raises(WeightsError, match="only tensors and plain values are accepted"):
        load_state(path)
    with pytest.raises(WeightsError, match="only tensors and plain values"):
        load_checkpoint(path)                              # export / bundle build --checkpoint
    assert not marker.exists()


def test_old_torch_save_checkpoints_of_plain_values_still_load(tmp_path):
    torch.save({"step": 3, "w": torch.ones(2), "betas": (0.9, 0.99)}, tmp_path / "old.pt")
    old = load_state(tmp_path / "old.pt")
    assert old["step"] == 3 and old["betas"] == (0.9, 0.99) and torch.equal(old["w"], torch.ones(2))


@pytest.mark.parametrize("content", [b"", b"garbage", b"\x08\x00\x00\x00\x00\x00\x00\x00{}      ", b"PK\x03\x04junk"])
def test_files_that_are_not_checkpoints(tmp_path, content):
    (tmp_path / "x.pt").write_bytes(content)
    with pytest.raises(WeightsError):
        load_state(tmp_path / "x.pt")


def test_a_safetensors_file_without_the_state_is_refused(tmp_path):
    from safetensors.torch import save_file

    save_file({"w": torch.ones(2)}, str(tmp_path / "plain.safetensors"))
    with pytest.raises(WeightsError, match="not a uad-lite checkpoint"):
        load_state(tmp_path / "plain.safetensors")


def test_deeply_nested_metadata_and_a_policy_checkpoint_without_its_fields_are_typed_errors(tmp_path):
    from safetensors.torch import save_file

    from uad_lite.errors import ConfigError
    from uad_lite.nn.statefile import FORMAT, FORMAT_VERSION, METADATA_KEY
    from uad_lite.robot.policy.train import load_checkpoint

    doc = '{"format": "%s", "format_version": %d, "state": %s}' % (FORMAT, FORMAT_VERSION, "[" * 50_000 + "]" * 50_000)
    save_file({"x": torch.zeros(1)}, str(tmp_path / "deep.pt"), metadata={METADATA_KEY: doc})
    with pytest.raises(WeightsError, match="RecursionError"):
        load_state(tmp_path / "deep.pt")
    save_state(tmp_path / "policy.pt", {"task": "lift", "obs": "rgb", "step": 3})
    with pytest.raises(ConfigError, match="is not a policy checkpoint .it lacks complete"):
        load_checkpoint(tmp_path / "policy.pt")
