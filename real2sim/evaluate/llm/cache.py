"""Every answer an endpoint gave, kept so that a re-run asks nothing and gives the same bytes.

One SQLite file, ``<cache dir>/answers.sqlite``, holds one row per request: the key (the
sha256 of the canonical JSON of ``{"model", "messages", "temperature"}``), the model, the
messages as JSON and the answer text. A ``meta`` table names the format
(``real2sim/llm-cache``, version 1); a file of another format or version is refused with a
message naming it. Writes commit at once (WAL journal), so an interrupted run keeps every
answer it paid for; one connection is shared by the threads of a run behind a lock.
"""

from __future__ import annotations

import json
import sqlite3
import threading
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from real2sim import documents
from real2sim.errors import DocumentError, InputError
from real2sim.strict_json import cut

CACHE_FORMAT = "real2sim/llm-cache"
CACHE_VERSION = 1
CACHE_NAME = "answers.sqlite"
TEMPERATURE = 0.0
"""Every request is made at temperature 0 (part of the key)."""


def request_key(model: str, messages: Sequence[Mapping[str, Any]]) -> str:
    """The cache key of one request: model, messages (role and content) and temperature."""
    chat = [{"role": str(m["role"]), "content": str(m["content"])} for m in messages]
    return documents.sha256_json({"model": model, "messages": chat, "temperature": TEMPERATURE})


class AnswerCache:
    """The answers of one cache folder (module docstring)."""

    def __init__(self, directory: Path) -> None:
        self.path = Path(directory) / CACHE_NAME
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=NORMAL")
            self._db.execute("CREATE TABLE IF NOT EXISTS meta (name TEXT PRIMARY KEY, value TEXT)")
            self._db.execute(
                "CREATE TABLE IF NOT EXISTS answers (key TEXT PRIMARY KEY, model TEXT NOT NULL, "
                "messages TEXT NOT NULL, answer TEXT NOT NULL)"
            )
            self._check_format()
        except (OSError, sqlite3.Error) as error:
            raise InputError(
                f"{cut(str(self.path))}: cannot be used as the LLM answer cache "
                f"({cut(str(error))}); give another folder with --llm-cache DIR."
            ) from None
        self._lock = threading.Lock()
        self.hits = 0

    def _check_format(self) -> None:
        rows = dict(self._db.execute("SELECT name, value FROM meta").fetchall())
        if not rows:
            self._db.executemany(
                "INSERT INTO meta VALUES (?, ?)",
                [("format", CACHE_FORMAT), ("version", str(CACHE_VERSION))],
            )
            return
        if rows.get("format") != CACHE_FORMAT or rows.get("version") != str(CACHE_VERSION):
            raise DocumentError(
                f"{cut(str(self.path))}: field 'format' is {cut(str(rows.get('format')))!r} "
                f"version {cut(str(rows.get('version')))}, expected {CACHE_FORMAT} version "
                f"{CACHE_VERSION}; give another folder with --llm-cache DIR."
            )

    def get(self, key: str) -> str | None:
        with self._lock:
            row = self._db.execute("SELECT answer FROM answers WHERE key = ?", (key,)).fetchone()
        if row is None:
            return None
        self.hits += 1
        return str(row[0])

    def put(self, key: str, model: str, messages: Sequence[Mapping[str, Any]], answer: str) -> None:
        text = json.dumps(list(messages), ensure_ascii=False, separators=(",", ":"))
        with self._lock:
            self._db.execute(
                "INSERT OR REPLACE INTO answers VALUES (?, ?, ?, ?)", (key, model, text, answer)
            )

    def count(self, model: str | None = None) -> int:
        """Answers held (for ``model``, or all)."""
        with self._lock:
            if model is None:
                return int(self._db.execute("SELECT COUNT(*) FROM answers").fetchone()[0])
            query = "SELECT COUNT(*) FROM answers WHERE model = ?"
            return int(self._db.execute(query, (model,)).fetchone()[0])

    def close(self) -> None:
        with self._lock:
            self._db.close()
