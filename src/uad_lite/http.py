"""JSON over HTTP with retries, shared by the remote text encoder and the VLM provider plugins."""

from __future__ import annotations

import json
import time

from .errors import ProviderError
from .redact import redact

RETRY_STATUS = frozenset({408, 409, 425, 429, 500, 502, 503, 504, 529})
MAX_RETRY_AFTER = 60.0


def _httpx():
    try:
        import httpx
    except ImportError:
        raise ProviderError("this provider needs httpx: pip install 'uad-lite[openai]'") from None
    return httpx


def _error_message(response) -> str:
    try:
        body = response.json()
    except ValueError:
        return response.text[:200].strip() or response.reason_phrase
    err = body.get("error", body) if isinstance(body, dict) else body
    if isinstance(err, dict):
        return str(err.get("message") or err)
    return str(err)[:200]


def post_json(url: str, payload: dict, *, headers: dict | None = None, timeout: float = 60.0,
              retries: int = 4, backoff: float = 1.0, service: str = "server", client=None) -> dict:
    """POST `payload` as JSON and return the decoded JSON object.

    Retries timeouts, connection errors, 429/5xx answers and bodies that are not JSON, up to `retries`
    times with exponential backoff (honouring ``Retry-After``); raises :class:`ProviderError` with the
    server's own message otherwise.
    """
    httpx = _httpx()
    own_client = client is None
    client = client or httpx.Client(timeout=timeout)
    last = "no attempt made"
    try:
        for attempt in range(retries + 1):
            delay = backoff * (2 ** attempt)
            try:
                response = client.post(url, json=payload, headers=headers or {}, timeout=timeout)
            except httpx.TimeoutException:
                last = f"{service} timed out after {timeout:g} s"
            except httpx.TransportError as e:
                last = f"cannot reach {service} at {url}: {e}"
            else:
                if response.status_code == 200:
                    try:
                        body = response.json()
                    except (ValueError, json.JSONDecodeError):
                        last = f"{service} answered with malformed JSON"
                    else:
                        if isinstance(body, dict):
                            return body
                        last = f"{service} answered JSON that is not an object"
                elif response.status_code in RETRY_STATUS:
                    last = f"{service} answered HTTP {response.status_code}: {_error_message(response)}"
                    retry_after = response.headers.get("retry-after")
                    if retry_after:
                        try:
                            delay = min(max(float(retry_after), delay), MAX_RETRY_AFTER)
                        except ValueError:
                            pass
                else:
                    raise ProviderError(
                        redact(f"{service} answered HTTP {response.status_code}: {_error_message(response)}"))
            if attempt < retries:
                time.sleep(delay)
        raise ProviderError(redact(f"{last} (gave up after {retries + 1} attempts)"))
    finally:
        if own_client:
            client.close()
