"""Asking any OpenAI-compatible chat endpoint, through the official ``openai`` client.

Ollama, vLLM, llama.cpp's server and OpenAI itself all speak ``POST /v1/chat/completions``.
The endpoint is ``base_url`` (else ``$OPENAI_BASE_URL``, else OpenAI's own); the key is
``$OPENAI_API_KEY`` (a local server needs none: a placeholder is sent). Every request is at
temperature 0 and goes through the :class:`~real2sim.evaluate.llm.cache.AnswerCache` first.

What a request may take: ``timeout`` seconds per attempt; a 429, a 5xx, a time-out, a dropped
connection or a body that is not a chat completion is tried again up to ``retries`` times,
after ``backoff * 2**attempt`` seconds (at most :data:`MAX_BACKOFF`; a ``Retry-After`` header
is honoured within that cap); a refused key (401/403), an unknown model (404) or a refused
request (400/422) is an error at once. At most ``concurrency`` requests are in flight at a
time, whichever threads ask. ``max_calls`` caps the answers fetched (cache hits are free).
``openai`` is imported only here, when an endpoint is first needed.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from real2sim.errors import InputError, ModelUnavailable
from real2sim.evaluate.llm.cache import TEMPERATURE, AnswerCache, request_key
from real2sim.strict_json import cut

INSTALL_HINT = "pip install 'real2sim[llm]'"
KEY_VARIABLE = "OPENAI_API_KEY"
URL_VARIABLE = "OPENAI_BASE_URL"
LOCAL_KEY = "not-needed"
"""Sent as the key to an endpoint given without one (local servers ignore it)."""
MAX_BACKOFF = 30.0
MAX_ANSWER_CHARS = 2_000
"""Longer answers are cut before they are mapped and cached (a one-word reply is expected)."""


@dataclass(frozen=True)
class EndpointConfig:
    """Where and how to ask."""

    model: str
    """The model name the endpoint knows (``--llm-model``), e.g. ``gpt-4o`` or ``llama3.2``."""
    base_url: str | None = None
    """``--llm-base-url``, e.g. ``http://localhost:11434/v1``; None: $OPENAI_BASE_URL or
    OpenAI's."""
    timeout: float = 60.0
    """Seconds one attempt may take."""
    retries: int = 4
    """Attempts after the first for a 429, a 5xx, a time-out or a malformed body."""
    backoff: float = 1.0
    """Seconds before the first retry; doubled each time, at most MAX_BACKOFF."""
    concurrency: int = 4
    """Requests in flight at once, over every thread of the run."""
    max_calls: int | None = None
    """Answers that may be fetched (``--llm-max-calls``); None: no cap."""

    def worst_case_seconds(self) -> float:
        """How long one answer may take at most: every attempt timing out, every back-off."""
        waits = sum(min(MAX_BACKOFF, self.backoff * 2**k) for k in range(self.retries))
        return self.timeout * (self.retries + 1) + waits

    def resolved_url(self) -> str | None:
        return self.base_url or os.environ.get(URL_VARIABLE) or None


def openai_module() -> Any:
    """``openai``, or ModelUnavailable saying how to install it."""
    try:
        import openai
    except ImportError:
        raise ModelUnavailable(
            f"the llm agents need the openai client, which is not installed: {INSTALL_HINT}."
        ) from None
    return openai


def check_endpoint(config: EndpointConfig) -> None:
    """The checks that need no network: the package, a model, an endpoint or a key."""
    openai_module()
    if not config.model.strip():
        raise InputError("the llm agents need a model: give --llm-model NAME (e.g. gpt-4o).")
    if config.resolved_url() is None and not os.environ.get(KEY_VARIABLE):
        raise InputError(
            f"the llm agents have no endpoint: set {KEY_VARIABLE} for OpenAI, or give "
            "--llm-base-url of a local server (Ollama: http://localhost:11434/v1)."
        )
    for name, value in (("timeout", config.timeout), ("backoff", config.backoff)):
        if not value >= 0:
            raise InputError(f"the llm endpoint's {name} must be >= 0 seconds, got {value}.")
    if config.retries < 0 or config.concurrency < 1:
        raise InputError("the llm endpoint needs retries >= 0 and concurrency >= 1.")
    if config.max_calls is not None and config.max_calls < 0:
        raise InputError(f"--llm-max-calls must be 0 or more, got {cut(str(config.max_calls))}.")


class ChatClient:
    """Answers chat requests from the cache, else from the endpoint (module docstring)."""

    def __init__(self, config: EndpointConfig, cache: AnswerCache) -> None:
        check_endpoint(config)
        self.config = config
        self.cache = cache
        self.requests = 0
        """HTTP attempts made (retries included)."""
        self.calls = 0
        """Answers fetched from the endpoint."""
        self._slots = threading.BoundedSemaphore(config.concurrency)
        self._count_lock = threading.Lock()
        self._client: Any = None

    @property
    def where(self) -> str:
        return cut(self.config.resolved_url() or "OpenAI's API", 120)

    def _endpoint(self) -> Any:
        if self._client is None:
            openai = openai_module()
            url = self.config.resolved_url()
            key = os.environ.get(KEY_VARIABLE) or LOCAL_KEY
            self._client = openai.OpenAI(
                api_key=key, base_url=url, timeout=self.config.timeout, max_retries=0
            )
        return self._client

    def answer(self, messages: Sequence[Mapping[str, Any]]) -> tuple[str, bool]:
        """(answer text, True if it came from the cache)."""
        model = self.config.model
        key = request_key(model, messages)
        cached = self.cache.get(key)
        if cached is not None:
            return cached, True
        with self._count_lock:
            limit = self.config.max_calls
            if limit is not None and self.calls >= limit:
                raise InputError(
                    f"--llm-max-calls {limit}: reached; the run needs more answers than that. "
                    "Raise it (answers already fetched are cached and cost nothing next time)."
                )
            self.calls += 1
        text = self._ask(messages)
        self.cache.put(key, model, messages, text)
        return text, False

    def probe(self) -> None:
        """One cheap request (the model list) to show the endpoint answers; a clear error
        before any episode when it does not."""
        openai = openai_module()
        try:
            with self._slots:
                self._count_request()
                self._endpoint().models.list()
        except openai.APIStatusError as error:
            if error.status_code in (401, 403):
                raise self._refused_key(error) from None
            # Some servers do not list models; they answered, which is what is checked.
        except openai.APIError as error:
            raise ModelUnavailable(
                f"the llm endpoint {self.where} does not answer ({_reason(error)}); start the "
                "server or fix --llm-base-url."
            ) from None

    def _count_request(self) -> None:
        with self._count_lock:
            self.requests += 1

    def _ask(self, messages: Sequence[Mapping[str, Any]]) -> str:
        openai = openai_module()
        config = self.config
        chat = [{"role": str(m["role"]), "content": str(m["content"])} for m in messages]
        problem = ""
        for attempt in range(config.retries + 1):
            wait = min(MAX_BACKOFF, config.backoff * 2**attempt)
            try:
                with self._slots:
                    self._count_request()
                    response = self._endpoint().chat.completions.create(
                        model=config.model, messages=chat, temperature=TEMPERATURE
                    )
                return _content(response)
            except openai.APIStatusError as error:
                if error.status_code in (401, 403):
                    raise self._refused_key(error) from None
                if error.status_code != 429 and error.status_code < 500:
                    raise self._refused_request(error) from None
                problem = _reason(error)
                wait = _retry_after(error, wait)
            except (openai.APIConnectionError, openai.APIResponseValidationError) as error:
                problem = _reason(error)
            except _Malformed as error:
                problem = str(error)
            if attempt < config.retries:
                time.sleep(wait)
        raise ModelUnavailable(
            f"the llm endpoint {self.where} failed {config.retries + 1} times for model "
            f"{cut(config.model, 80)!r} (last: {problem}); check the server, or try again "
            "later: every answer so far is cached."
        )

    def _refused_key(self, error: Any) -> ModelUnavailable:
        return ModelUnavailable(
            f"the llm endpoint {self.where} refused the key ({_reason(error)}); set "
            f"{KEY_VARIABLE} to a valid key."
        )

    def _refused_request(self, error: Any) -> ModelUnavailable:
        hint = (
            f"is {cut(self.config.model, 80)!r} a model it serves? (--llm-model)"
            if error.status_code == 404
            else "check --llm-model and --llm-base-url"
        )
        return ModelUnavailable(
            f"the llm endpoint {self.where} refused the request ({_reason(error)}); {hint}"
        )


class _Malformed(Exception):
    """A 200 answer that is not a chat completion (a private signal, never raised out)."""


def _content(response: Any) -> str:
    """The first choice's message text, cut to MAX_ANSWER_CHARS; _Malformed when absent."""
    try:
        text = response.choices[0].message.content
    except (AttributeError, IndexError, TypeError):
        raise _Malformed("a body that is not a chat completion") from None
    if not isinstance(text, str):
        raise _Malformed("a chat completion without message content")
    return text[:MAX_ANSWER_CHARS]


def _reason(error: Any) -> str:
    status = getattr(error, "status_code", None)
    name = type(error).__name__
    return f"HTTP {status}, {name}" if status is not None else cut(f"{name}: {error}", 160)


def _retry_after(error: Any, wait: float) -> float:
    """The server's Retry-After (seconds), within MAX_BACKOFF; else ``wait``."""
    try:
        value = float(error.response.headers.get("retry-after", ""))
    except (AttributeError, TypeError, ValueError):
        return wait
    return min(MAX_BACKOFF, max(0.0, value))
