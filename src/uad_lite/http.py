"""JSON over HTTP with retries, shared by the remote text encoder and the VLM provider plugins."""

from __future__ import annotations

import http.client
import ipaddress
import json
import time
import urllib.parse

from .errors import ProviderError
from .redact import is_secret, redact

RETRY_STATUS = frozenset({408, 409, 425, 429, 500, 502, 503, 504, 529})
MAX_RETRY_AFTER = 60.0
MAX_ANSWER_BYTES = 32 << 20  # the longest answer read: far above an embedding batch or a chat reply
CREDENTIAL_HEADERS = frozenset({"authorization", "proxy-authorization"})
LOOPBACK_NAMES = frozenset({"localhost", "127.0.0.1", "::1"})


def _httpx():
    try:
        import httpx
    except ImportError:
        raise ProviderError("this provider needs httpx: pip install 'uad-lite[openai]'") from None
    return httpx


def _error_message(raw: bytes, reason: str) -> str:
    try:
        body = json.loads(raw)
    except (ValueError, UnicodeDecodeError):
        return raw[:200].decode("utf-8", "replace").strip() or reason
    err = body.get("error", body) if isinstance(body, dict) else body
    if isinstance(err, dict):
        return str(err.get("message") or err)[:200]
    return str(err)[:200]


class _TooLong(Exception):
    """The answer did not arrive within the deadline."""


def _credentials(headers: dict) -> list[str]:
    """The secret values among request headers (``Authorization: Bearer KEY`` gives both forms)."""
    values = [str(v) for k, v in headers.items() if k.lower() in CREDENTIAL_HEADERS or is_secret(k)]
    return [s for v in values for s in {v, v.split()[-1] if v.split() else v} if len(s) >= 4]


def _check_transport(url: str, headers: dict, service: str) -> None:
    """Refuse to send credentials in clear text to another machine (plain http is for this machine only)."""
    parts = urllib.parse.urlsplit(url)
    if parts.scheme not in ("http", "https"):
        raise ProviderError(f"{service}: {redact(url)} is not an http(s) address")
    if parts.scheme == "http" and _credentials(headers) and not is_loopback(parts.hostname or ""):
        raise ProviderError(f"{service}: will not send an API key over plain http to {parts.hostname}; use https")


def is_loopback(host: str) -> bool:
    """Whether `host` (a name or an address) is this machine."""
    if host in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _scrub(message: str, secrets: list[str]) -> str:
    """`message` without the request's credentials (a server may echo them back) and URL credentials."""
    for secret in sorted(secrets, key=len, reverse=True):
        message = message.replace(secret, "***")
    return redact(message)


def _post(client, url: str, payload: dict, headers: dict, timeout: float, max_bytes: int) -> tuple[int, dict, bytes]:
    """(status, headers, body) of one POST: the body at most `max_bytes`, the whole answer within `timeout`."""
    deadline = time.monotonic() + timeout
    with client.stream("POST", url, json=payload, headers=headers, timeout=timeout) as response:
        chunks, size = [], 0
        for chunk in response.iter_bytes():
            size += len(chunk)
            if size > max_bytes:
                raise ProviderError(f"the answer is longer than {max_bytes:,} bytes")
            if time.monotonic() > deadline:
                raise _TooLong
            chunks.append(chunk)
        return response.status_code, response.headers, b"".join(chunks)


def post_json(url: str, payload: dict, *, headers: dict | None = None, timeout: float = 60.0,
              retries: int = 4, backoff: float = 1.0, service: str = "server", client=None,
              max_bytes: int | None = None) -> dict:
    """POST `payload` as JSON and return the decoded JSON object.

    Retries timeouts, connection errors, 429/5xx answers and bodies that are not JSON, up to `retries`
    times with exponential backoff (honouring ``Retry-After``); raises :class:`ProviderError` with the
    server's own message otherwise. Each answer must arrive within `timeout` seconds and hold at most
    `max_bytes` (default `MAX_ANSWER_BYTES`); credentials go over plain http to this machine only, and never into a message.
    """
    httpx = _httpx()
    headers = headers or {}
    max_bytes = MAX_ANSWER_BYTES if max_bytes is None else max_bytes
    _check_transport(url, headers, service)
    secrets = _credentials(headers)
    own_client = client is None
    client = client or httpx.Client(timeout=timeout, follow_redirects=False)
    last = "no attempt made"
    try:
        for attempt in range(retries + 1):
            delay = backoff * (2 ** attempt)
            try:
                status, response_headers, raw = _post(client, url, payload, headers, timeout, max_bytes)
            except (httpx.TimeoutException, _TooLong):
                last = f"{service} timed out after {timeout:g} s"
            except httpx.TransportError as e:
                last = f"cannot reach {service} at {url}: {e}"
            except ProviderError as e:
                raise ProviderError(_scrub(f"{service}: {e}", secrets)) from None
            else:
                reason = http.client.responses.get(status, "")
                if status == 200:
                    try:
                        body = json.loads(raw)
                    except (ValueError, UnicodeDecodeError, RecursionError):
                        last = f"{service} answered with malformed JSON"
                    else:
                        if isinstance(body, dict):
                            return body
                        last = f"{service} answered JSON that is not an object"
                elif status in RETRY_STATUS:
                    last = f"{service} answered HTTP {status}: {_error_message(raw, reason)}"
                    retry_after = response_headers.get("retry-after")
                    if retry_after:
                        try:
                            delay = min(max(float(retry_after), delay), MAX_RETRY_AFTER)
                        except ValueError:
                            pass
                else:
                    raise ProviderError(_scrub(f"{service} answered HTTP {status}: {_error_message(raw, reason)}",
                                               secrets))
            if attempt < retries:
                time.sleep(delay)
        raise ProviderError(_scrub(f"{last} (gave up after {retries + 1} attempts)", secrets))
    finally:
        if own_client:
            client.close()
