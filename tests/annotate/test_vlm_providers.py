"""Each HTTP VLM provider against a local server speaking its wire format, errors included."""

import base64

import numpy as np
import pytest

from uad_lite.annotate.assets import Asset
from uad_lite.annotate.vlm import AnswerError, RegionRequest, parse_answer
from uad_lite.errors import ConfigError, ProviderError
from uad_lite.plugins.anthropic import AnthropicProvider
from uad_lite.plugins.gemini import GeminiProvider
from uad_lite.plugins.openai import OpenAIProvider
from wire import ScriptedServer

GOOD = 'Sure.\nANSWER: {"handle of the mug -- region to grasp and lift": "Red", "rim of the mug -- region to drink from": "Green"}'
BAD_COLOUR = 'ANSWER: {"handle of the mug -- region to grasp": "Chartreuse"}'
PROVIDERS = {
    "openai": (OpenAIProvider, "/v1/chat/completions"),
    "anthropic": (AnthropicProvider, "/v1/messages"),
    "gemini": (GeminiProvider, "/v1beta/models/gemini-2.5-flash:generateContent"),
}


def request(seed=0):
    rng = np.random.default_rng(seed)
    asset = Asset("test/mug", "mug", "test", "MIT", "test", "mug.xml")
    img = rng.integers(0, 255, (32, 32, 3), dtype=np.uint8)
    return RegionRequest(asset, "mug", img, 255 - img, ["Red", "Green", "Yellow"])


def provider(api, server, tmp_path, **kw):
    cls, _ = PROVIDERS[api]
    base = server.url + ("/v1" if api == "openai" else "")
    return cls(base_url=base, api_key="test-key", backoff=0.01, timeout=kw.pop("timeout", 2.0),
               cache=str(tmp_path / "cache"), **kw)


def user_texts(api, body):
    """Texts of the user/assistant turns of a request, in order."""
    if api == "openai":
        msgs = body["messages"][1:]
        return [m["content"] if isinstance(m["content"], str) else m["content"][-1]["text"] for m in msgs]
    if api == "anthropic":
        return [m["content"][-1]["text"] for m in body["messages"]]
    return [c["parts"][-1]["text"] for c in body["contents"]]


def images(api, body):
    if api == "openai":
        return [p["image_url"]["url"].split(",", 1)[1] for p in body["messages"][1]["content"] if p["type"] == "image_url"]
    if api == "anthropic":
        return [p["source"]["data"] for p in body["messages"][0]["content"] if p["type"] == "image"]
    return [p["inlineData"]["data"] for p in body["contents"][0]["parts"] if "inlineData" in p]


@pytest.mark.parametrize("api", PROVIDERS)
def test_answer_and_wire_format(api, tmp_path):
    with ScriptedServer(api, [("answer", GOOD)]) as server:
        answer = provider(api, server, tmp_path).propose(request())
    assert answer == {"handle of the mug -- region to grasp and lift": "Red", "rim of the mug -- region to drink from": "Green"}
    (req,) = server.requests
    assert req["path"] == PROVIDERS[api][1]
    imgs = images(api, req["json"])
    assert len(imgs) == 2 and all(base64.b64decode(i).startswith(b"\x89PNG") for i in imgs)
    text = user_texts(api, req["json"])[0]
    assert "['Red', 'Green', 'Yellow']" in text and "object category:mug" in text
    headers = {k.lower(): v for k, v in req["headers"].items()}
    auth = {"openai": ("authorization", "Bearer test-key"), "anthropic": ("x-api-key", "test-key"),
            "gemini": ("x-goog-api-key", "test-key")}[api]
    assert headers[auth[0]] == auth[1]
    system = {"openai": lambda b: b["messages"][0]["content"], "anthropic": lambda b: b["system"],
              "gemini": lambda b: b["systemInstruction"]["parts"][0]["text"]}[api](req["json"])
    assert system.startswith("Given (a) the category of an object")


@pytest.mark.parametrize("api", PROVIDERS)
def test_retries_429_500_and_malformed_json(api, tmp_path):
    script = [("status", 429, "slow down"), ("status", 500, "boom"), ("raw", "{not json"), ("answer", GOOD)]
    with ScriptedServer(api, script) as server:
        answer = provider(api, server, tmp_path).propose(request())
    assert len(answer) == 2 and len(server.requests) == 4


@pytest.mark.parametrize("api", PROVIDERS)
def test_retries_timeouts(api, tmp_path):
    with ScriptedServer(api, [("sleep", 1.0, GOOD), ("answer", GOOD)]) as server:
        answer = provider(api, server, tmp_path, timeout=0.3).propose(request())
    assert len(answer) == 2 and len(server.requests) == 2


@pytest.mark.parametrize("api", PROVIDERS)
def test_gives_up_with_the_servers_message(api, tmp_path):
    with ScriptedServer(api, [("status", 503, "overloaded right now")]) as server:
        with pytest.raises(ProviderError, match="overloaded right now"):
            provider(api, server, tmp_path, retries=2).propose(request())
    assert len(server.requests) == 3
    with ScriptedServer(api, [("status", 401, "invalid api key")]) as server:
        with pytest.raises(ProviderError, match="401.*invalid api key"):
            provider(api, server, tmp_path).propose(request())
    assert len(server.requests) == 1          # not retried


@pytest.mark.parametrize("api", PROVIDERS)
def test_reasks_on_colours_that_do_not_exist(api, tmp_path):
    with ScriptedServer(api, [("answer", BAD_COLOUR), ("answer", "no idea"), ("answer", GOOD)]) as server:
        answer = provider(api, server, tmp_path).propose(request())
    assert set(answer.values()) == {"Red", "Green"}
    assert len(server.requests) == 3
    turns = user_texts(api, server.requests[1]["json"])
    assert len(turns) == 3 and "Chartreuse" in turns[1] and "'Chartreuse' is not one of the colours" in turns[2]
    turns = user_texts(api, server.requests[2]["json"])
    assert len(turns) == 5 and 'no "ANSWER: "' in turns[4]


@pytest.mark.parametrize("api", PROVIDERS)
def test_fails_after_max_asks(api, tmp_path):
    with ScriptedServer(api, [("answer", BAD_COLOUR)]) as server:
        with pytest.raises(ProviderError, match="no usable answer in 2 asks.*Chartreuse"):
            provider(api, server, tmp_path, max_asks=2).propose(request())
    assert len(server.requests) == 2


@pytest.mark.parametrize("api", PROVIDERS)
def test_cache_makes_a_rerun_free(api, tmp_path):
    with ScriptedServer(api, [("answer", BAD_COLOUR), ("answer", GOOD)]) as server:
        first = provider(api, server, tmp_path).propose(request())
        again = provider(api, server, tmp_path).propose(request())
        assert again == first and len(server.requests) == 2
        other = provider(api, server, tmp_path).propose(request(seed=1))    # other images: asked anew
        assert other == first and len(server.requests) == 3
        provider(api, server, tmp_path, model="another-model").propose(request())
        assert len(server.requests) == 4


@pytest.mark.parametrize("api,refusal", [
    ("openai", {"choices": [{"index": 0, "message": {"role": "assistant", "content": None, "refusal": "I can't help"},
                             "finish_reason": "stop"}]}),
    ("anthropic", {"type": "message", "content": [], "stop_reason": "refusal"}),
    ("gemini", {"promptFeedback": {"blockReason": "SAFETY"}}),
])
def test_refusal_is_a_provider_error(api, refusal, tmp_path):
    with ScriptedServer(api, [("json", refusal)]) as server:
        with pytest.raises(ProviderError, match="refus"):
            provider(api, server, tmp_path).propose(request())


def test_missing_api_key_is_a_config_error(monkeypatch):
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    with pytest.raises(ConfigError, match="OPENAI_API_KEY"):
        OpenAIProvider()
    OpenAIProvider(base_url="http://127.0.0.1:9/v1", cache="off")   # a local server needs no key


def test_parse_answer():
    colours = ["Red", "Green"]
    assert parse_answer('ANSWER: {"a -- b": "red"}', colours) == ({"a -- b": "Red"}, [])
    assert parse_answer('x\nANSWER: ```python\n{"a  --  b": "Green", "c": "Blue"}\n```', colours) == (
        {"a -- b": "Green"}, ["'Blue' is not one of the colours ['Red', 'Green']"])
    for bad in ["{'a': 'Red'}", "ANSWER: ['Red']", "ANSWER: {'a': Red}", "ANSWER: {}", 'ANSWER: {"a": "Blue"}']:
        with pytest.raises(AnswerError):
            parse_answer(bad, colours)


def test_another_server_gets_asked_not_replayed_and_a_huge_reply_is_cut(tmp_path, monkeypatch):
    """The cache key names the server; a reply longer than the answer limit is refused, never cached."""
    from uad_lite import http

    with ScriptedServer("openai", [("answer", GOOD)]) as first, ScriptedServer("openai", [("answer", GOOD)]) as second:
        provider("openai", first, tmp_path).propose(request())
        provider("openai", second, tmp_path).propose(request())
        assert len(first.requests) == 1 and len(second.requests) == 1
    monkeypatch.setattr(http, "MAX_ANSWER_BYTES", 50_000)
    huge = "ANSWER: {" + " " * 100_000 + '"handle": "Red"}'
    with ScriptedServer("openai", [("answer", huge)]) as server:
        with pytest.raises(ProviderError, match="longer than 50,000 bytes"):
            provider("openai", server, tmp_path / "uncached").propose(request(seed=2))
