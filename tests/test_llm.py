"""The LGX agents: the supplement's prompts, the answer-to-move rule, TAP's memory horizon, the
endpoint path end to end (the real openai client against a local HTTP server started here),
the answer cache, the call budget, and lgx-embed with the real packaged weights."""

from __future__ import annotations

import contextlib
import json
import random
import re
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

import pytest

from real2sim import documents, domify, mp3d
from real2sim.errors import DocumentError, InputError, ModelUnavailable
from real2sim.evaluate import llm, protocol
from real2sim.evaluate.agents import Observation, run_episode
from real2sim.evaluate.llm import prompts
from real2sim.evaluate.llm.cache import AnswerCache
from real2sim.evaluate.llm.lgx import LgxAgent
from real2sim.evaluate.llm.mapping import choose_move
from real2sim.evaluate.task import DomView

REPO = Path(__file__).resolve().parent.parent
MODEL = "test-model"
SMALL_SCAN = "8194nk5LbLH"


# --------------------------------------------------------------------------- the test double


class ChatServerDouble:
    """A TEST DOUBLE of an OpenAI-compatible endpoint: a real HTTP server on 127.0.0.1 that
    speaks ``POST /v1/chat/completions`` and ``GET /v1/models`` and answers from a fixed
    table: the first of ``PREFERRED`` in the prompt's object list (as "Sink."), else the
    list's first object. ``faults`` are served first, one per chat request: an HTTP status,
    "slow" (sleeps past the client's time-out) or "malformed" (a 200 that is not a
    completion)."""

    PREFERRED = ("sink", "mug", "armchair", "bed", "toilet")

    def __init__(self) -> None:
        self.chats: list[dict[str, Any]] = []
        self.model_lists = 0
        self.faults: list[int | str] = []
        self.slow_seconds = 1.5
        self._lock = threading.Lock()
        double = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args: Any) -> None:
                pass

            def do_GET(self) -> None:
                with double._lock:
                    double.model_lists += 1
                self._send(200, {"object": "list", "data": [{"id": MODEL, "object": "model"}]})

            def do_POST(self) -> None:
                body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
                with double._lock:
                    double.chats.append(body)
                    fault = double.faults.pop(0) if double.faults else None
                if fault == "slow":
                    time.sleep(double.slow_seconds)
                if fault == "malformed":
                    self._send(200, {"unexpected": "not a chat completion"})
                elif isinstance(fault, int):
                    self._send(fault, {"error": {"message": "test double fault", "code": fault}})
                else:
                    self._send(200, completion(double.answer(body)))

            def _send(self, status: int, payload: dict[str, Any]) -> None:
                data = json.dumps(payload).encode()
                self.send_response(status)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                with contextlib.suppress(OSError):  # the client gave up (a time-out test)
                    self.wfile.write(data)

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.server.daemon_threads = True
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}/v1"
        self._thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self._thread.start()

    def answer(self, body: dict[str, Any]) -> str:
        user = body["messages"][-1]["content"]
        found = re.search(r"Which object from \[(.*)\] should I go towards", user)
        names = found.group(1).split(", ") if found else []
        choice = next((n for n in self.PREFERRED if n in names), names[0] if names else "")
        return choice.capitalize() + "."

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()


def completion(text: str) -> dict[str, Any]:
    return {
        "id": "chatcmpl-test",
        "object": "chat.completion",
        "created": 0,
        "model": MODEL,
        "choices": [
            {"index": 0, "message": {"role": "assistant", "content": text}, "finish_reason": "stop"}
        ],
        "usage": {"prompt_tokens": 1, "completion_tokens": 1, "total_tokens": 2},
    }


@pytest.fixture
def needs_openai() -> None:
    pytest.importorskip("openai", reason="needs real2sim[llm] (the openai client)")


@pytest.fixture
def server(needs_openai: None) -> Iterator[ChatServerDouble]:
    double = ChatServerDouble()
    yield double
    double.close()


def options_for(url: str, cache: Path, **endpoint: Any) -> llm.LlmOptions:
    settings = {"timeout": 5.0, "retries": 3, "backoff": 0.01, **endpoint}
    return llm.LlmOptions(endpoint=llm.EndpointConfig(MODEL, url, **settings), cache_dir=cache)


# --------------------------------------------------------------------------- hand-built DOMs


def star_dom(static: dict[str, list[str]], paths: dict[str, list[str]], centre: str = "c") -> dict:
    """A DOM: ``centre`` joined to every other node of ``static`` (node -> static objects),
    one path per portable object."""
    nodes = [centre, *[n for n in static if n != centre]]
    steps = len(next(iter(paths.values())))
    return {
        "format": "real2sim/dom",
        "version": 1,
        "params": {"scenario": "random"},
        "graph": {
            "directed": False,
            "multigraph": False,
            "graph": {},
            "nodes": [{"id": n, "objects": static.get(n, [])} for n in nodes],
            "edges": [{"source": centre, "target": n, "distance": 1.0} for n in nodes[1:]],
        },
        "steps": steps,
        "objects": [{"name": name} for name in paths],
        "episodes": [{"episode": 1, "seed": 0, "paths": paths}],
    }


BATHROOM_DOM = star_dom(
    {"c": [], "bath": ["Sink", "toilet"], "kitchen": ["oven"], "hall": []},
    {"toothbrush": ["hall"] * 4, "mug": ["kitchen"] * 4},
)


class TableChooser:
    """A TEST DOUBLE of the LLM: answers from a list, in order, and keeps every request."""

    model = "table"

    def __init__(self, answers: list[str]) -> None:
        self.answers = answers
        self.requests: list[list[dict]] = []

    def choose(self, chat: list[dict], names: Any, observation: Any, memory: Any) -> tuple:
        self.requests.append(chat)
        return self.answers[(len(self.requests) - 1) % len(self.answers)], "request"


# --------------------------------------------------------------------------- prompts


def _supplement_quotes(paper: Path) -> list[str]:
    """The supplement's two prompt blocks (section TAP-LLM), as plain text."""
    text = paper.read_text(encoding="utf-8")
    section = text[text.index("\\subsection{TAP-LLM}") :]
    blocks = re.findall(r"\\begin\{quote\}(.*?)\\end\{quote\}", section, flags=re.S)

    def plain(block: str) -> str:
        block = block.replace("\\textit{$<$OBJECT\\_LIST$>$}", "<OBJECT_LIST>")
        block = block.replace("$<$OBJECT\\_LIST$>$", "<OBJECT_LIST>").replace("\\dots", "...")
        block = re.sub(r"\\textbf\{([^}]*)\}", r"\1", block)
        lines = [line.strip() for line in block.replace("\\\\", "\n").splitlines()]
        return "\n".join(line for line in lines if line)

    return [plain(block) for block in blocks[:2]]


def test_prompts_are_the_supplements_text_verbatim(shared_dir: Path) -> None:
    base, tap = _supplement_quotes(shared_dir / "reference" / "paper.tex")
    system = re.search(r"System Prompt - ``(.*?)''", base).group(1)  # type: ignore[union-attr]
    user = re.search(r"User Prompt - ``(.*?)''", base).group(1)  # type: ignore[union-attr]
    assert system == prompts.SYSTEM_PROMPT
    assert prompts.USER_TEMPLATE.format(object_list="<OBJECT_LIST>") == user
    memory, tap_user = re.findall(r"``(.*?)''", tap, flags=re.S)
    header, first, second, dots = memory.splitlines()
    assert header == prompts.MEMORY_HEADER
    assert (first, second, dots) == ("1. <OBJECT_LIST>: ACTION", "2. <OBJECT_LIST>: ACTION", "...")
    assert prompts.MEMORY_LINE.format(number=1, object_list="<OBJECT_LIST>", action="ACTION") == (
        first
    )
    assert prompts.USER_TEMPLATE.format(object_list="<OBJECT_LIST>") == tap_user


def test_the_prompt_for_a_node_its_neighbours_and_memory_is_the_template() -> None:
    dom = DomView(BATHROOM_DOM)
    chooser = TableChooser(["Sink.", "nothing at all"])
    agent = LgxAgent("tap-llm", chooser, tap=True)
    agent.start_trial(dom, "c")
    run = run_episode(agent, dom.episode(0), "c")
    first, second = chooser.requests
    listed = "[mug, oven, sink, toilet, toothbrush]"
    assert first == [
        {
            "role": "system",
            "content": "I am a smart robot trying to find as many portable objects as I can at "
            "home.",
        },
        {
            "role": "user",
            "content": f"Which object from {listed} should I go towards to find a new portable "
            "object? Reply in ONE word.",
        },
    ]
    assert run.trajectory[:3] == ("c", "bath", "c")  # "Sink." -> the neighbour with the sink
    # From "bath" the only neighbour, the centre, shows no object: a seeded move, no request.
    assert second[0]["content"] == (
        "I am a smart robot trying to find as many portable objects as I can at home.\n"
        "I have seen the following objects and taken the following actions so far -\n"
        f"1. {listed}: sink"
    )
    assert second[1] == first[1]
    assert dict(agent.counts) == {
        "decisions": 3, "request": 2, "matched": 1, "empty": 1, "unparsed": 1
    }  # fmt: skip
    assert agent.memory.lines[-1] == (tuple(listed[1:-1].split(", ")), "nothing at all")


def test_memory_keeps_lines_across_episodes_of_a_trial_and_a_new_trial_clears_it() -> None:
    dom = DomView({**BATHROOM_DOM, "episodes": BATHROOM_DOM["episodes"] * 2})
    chooser = TableChooser(["mug"])
    agent = LgxAgent("tap-llm", chooser, tap=True)
    agent.start_trial(dom, "c")
    run_episode(agent, dom.episode(0), "c")
    kept = len(agent.memory.lines)
    assert kept >= 1
    run_episode(agent, dom.episode(1), "c")
    assert "1. [mug, oven, sink, toilet, toothbrush]: mug" in chooser.requests[-1][0]["content"]
    assert len(agent.memory.lines) == 2 * kept
    agent.start_trial(dom, "c")
    assert not agent.memory.lines


def test_the_memory_horizon_drops_the_oldest_line_first() -> None:
    memory = prompts.Memory(context_chars=500)
    for number in range(20):
        memory.append([f"thing{number}", "sink"], f"thing{number}")
    chat = memory.messages(["sink", "oven"])
    system = chat[0]["content"]
    assert prompts.characters(chat) <= 500
    kept = system.splitlines()[2:]
    assert kept[-1] == f"{len(kept)}. [thing19, sink]: thing19"
    assert kept[0].startswith(f"1. [thing{20 - len(kept)},")
    assert memory.dropped == 20 - len(kept) and len(memory.lines) == len(kept)
    memory.append(["thing20", "sink"], "thing20")  # as long as the others: one more dropped
    after = memory.messages(["sink", "oven"])[0]["content"].splitlines()[2:]
    assert after[-1] == f"{len(kept)}. [thing20, sink]: thing20"
    assert after[0].startswith(f"1. [thing{21 - len(kept)},")


# --------------------------------------------------------------------------- the mapping rule


LISTS = {"n1": ("mug", "sink"), "n2": ("oven", "coffee table"), "n3": ("mug", "bed")}


@pytest.mark.parametrize(
    ("answer", "node", "rule", "matched"),
    [
        ("Mug.", None, "tie", "mug"),
        ("mugs", None, "tie", "mug"),
        ("the sink", "n1", "matched", "sink"),
        ("SINKS!", "n1", "matched", "sink"),
        ("Table", "n2", "matched", "coffee table"),
        ("I would go towards the oven.", "n2", "matched", "oven"),
        ("", None, "unparsed", None),
        ("telescope", None, "unparsed", None),
    ],
)
def test_the_answer_to_move_rule(answer: str, node: str | None, rule: str, matched: str) -> None:
    move = choose_move(answer, LISTS, random.Random("seed"))
    again = choose_move(answer, LISTS, random.Random("seed"))
    assert (move.rule, move.object) == (rule, matched)
    assert move == again  # ties and unparsed answers: drawn with the seeded generator
    if node is not None:
        assert move.node == node
    if rule == "tie":
        assert move.candidates == ("n1", "n3") and move.node in move.candidates
    if rule == "unparsed":
        assert move.node in LISTS and move.candidates == ()


def test_ties_and_unparsed_answers_are_counted() -> None:
    dom = DomView(
        star_dom({"c": [], "a": ["mug"], "b": ["mug"]}, {"spoon": ["c"] * 6}),
    )
    agent = LgxAgent("llm", TableChooser(["mug", "zebra"]))
    run_episode(agent, dom.episode(0), "c")
    counts = agent.counts
    assert counts["decisions"] == 5
    assert counts["tie"] + counts["unparsed"] + counts["empty"] == 5
    assert counts["tie"] >= 1 and counts["unparsed"] >= 1


# --------------------------------------------------------------------------- the endpoint


@pytest.fixture(scope="module")
def small_doms(mp3d_dir: Path) -> dict[str, dict[str, Any]]:
    scans = mp3d.run(mp3d.ImportConfig(connectivity=(mp3d_dir,)))
    scan = next(s.document for s in scans if s.scan == SMALL_SCAN)
    return {
        scenario: domify.run(
            domify.DomifyConfig(scenario=scenario, steps=6, episodes=2, seed=0), scan
        ).document
        for scenario in ("static", "routine")
    }


def _evaluate(agents: list[Any], doms: dict[str, Any]) -> dict[str, Any]:
    config = protocol.EvaluationConfig(agents=tuple(agents), starts=2, episodes=2, seed=0)
    llm.prepare(agents, config, [doms])
    results = protocol.evaluate(doms, agents, starts=2, episodes=2, seed=0)
    return protocol.for_storage(results)


def test_endpoint_end_to_end_then_the_cache_answers_a_rerun_with_zero_requests(
    server: ChatServerDouble, small_doms: dict[str, Any], tmp_path: Path
) -> None:
    def one_run(folder: str) -> tuple[str, list[str], list[str]]:
        options = llm.LlmOptions(
            endpoint=llm.EndpointConfig(MODEL, server.url, timeout=5, retries=1, backoff=0.01),
            cache_dir=tmp_path / "cache",
            results=tmp_path / folder / "run.results.json",
        )
        agents = llm.make_agents(["llm", "tap-llm"], options)
        stored = _evaluate(agents, small_doms)
        summary = llm.finish(agents)
        transcripts = [
            (tmp_path / folder / f"run.{name}.transcript.jsonl").read_text(encoding="utf-8")
            for name in ("llm", "tap-llm")
        ]
        return documents.dumps(stored), transcripts, summary

    first, first_transcripts, first_summary = one_run("first")
    chats = len(server.chats)
    decisions = 2 * 2 * 2 * 5  # scenarios x starts x episodes x (T - 1), per agent
    assert 0 < chats <= 2 * decisions
    request = server.chats[0]
    assert request["model"] == MODEL and request["temperature"] == 0
    assert request["messages"][0] == {"role": "system", "content": prompts.SYSTEM_PROMPT}
    assert request["messages"][1]["content"].startswith("Which object from [")
    assert any("so far -\n1. [" in c["messages"][0]["content"] for c in server.chats)  # TAP
    assert server.model_lists == 1  # the start-up check, the cache being empty
    assert f"{chats:,} answers fetched" in first_summary[-1]
    header, line = (json.loads(text) for text in first_transcripts[0].splitlines()[:2])
    assert header["format"] == "real2sim/llm-transcript" and header["model"] == MODEL
    assert {"user", "answer", "rule", "object", "move", "memory_lines"} <= set(line)

    second, second_transcripts, second_summary = one_run("second")
    assert len(server.chats) == chats and server.model_lists == 1  # zero requests
    assert second == first and second_transcripts == first_transcripts
    assert "0 answers fetched in 0 HTTP requests" in second_summary[-1]


def test_retries_on_429_and_500_a_timeout_and_a_malformed_body(
    server: ChatServerDouble, tmp_path: Path
) -> None:
    options = options_for(server.url, tmp_path, timeout=0.5, retries=4)
    client = llm.make_agent("llm", options).agent.chooser.client  # type: ignore[attr-defined]
    server.faults = [429, 500, "slow", "malformed"]
    chat = prompts.messages(["oven", "sink"])
    assert client.answer(chat) == ("Sink.", False)
    assert len(server.chats) == 5 and client.requests == 5 and client.calls == 1
    assert client.answer(chat) == ("Sink.", True) and len(server.chats) == 5

    server.faults = [503] * 10
    with pytest.raises(ModelUnavailable, match=r"failed 5 times .*HTTP 503") as failure:
        client.answer(prompts.messages(["bed"]))
    assert "\n" not in str(failure.value)
    server.faults = [401]
    with pytest.raises(ModelUnavailable, match=r"refused the key.*OPENAI_API_KEY"):
        client.answer(prompts.messages(["mug"]))
    server.faults = [404]
    with pytest.raises(ModelUnavailable, match=r"refused the request.*--llm-model"):
        client.answer(prompts.messages(["toilet"]))


def test_max_calls_refuses_before_any_episode_with_the_calls_needed(
    server: ChatServerDouble, small_doms: dict[str, Any], tmp_path: Path
) -> None:
    agents = llm.make_agents(["llm"], options_for(server.url, tmp_path, max_calls=10))
    config = protocol.EvaluationConfig(agents=tuple(agents), starts=2, episodes=2)
    with pytest.raises(InputError, match=r"--llm-max-calls 10: this run may need 40 requests"):
        llm.prepare(agents, config, [small_doms])
    assert server.chats == [] and server.model_lists == 0
    assert llm.decisions(config, [small_doms]) == 40
    paper = 10 * 4 * 10 * 20 * 29
    assert paper == 232_000  # the paper's protocol, per agent (docs/llm.md)


def test_a_missing_endpoint_key_or_server_is_one_error_before_any_episode(
    needs_openai: None, small_doms: dict[str, Any], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    monkeypatch.delenv("OPENAI_BASE_URL", raising=False)
    with pytest.raises(InputError, match=r"no endpoint: set OPENAI_API_KEY.*--llm-base-url"):
        llm.make_agents(["llm"], llm.LlmOptions(llm.EndpointConfig(MODEL), cache_dir=tmp_path))
    with pytest.raises(InputError, match="need an endpoint: give --llm-model"):
        llm.make_agents(["tap-llm"], llm.LlmOptions(cache_dir=tmp_path))
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        closed = f"http://127.0.0.1:{probe.getsockname()[1]}/v1"  # nothing listens there
    agents = llm.make_agents(["llm"], options_for(closed, tmp_path, timeout=1, retries=0))
    config = protocol.EvaluationConfig(agents=tuple(agents), starts=1, episodes=1)
    with pytest.raises(ModelUnavailable, match=r"does not answer .*start the server") as failure:
        llm.prepare(agents, config, [small_doms])
    assert closed in str(failure.value) and "\n" not in str(failure.value)


def test_without_openai_an_llm_agent_is_one_error_naming_the_extra(tmp_path: Path) -> None:
    script = (
        "import sys; sys.modules['openai'] = None\n"
        "from real2sim.evaluate import llm\n"
        "from real2sim.errors import Real2SimError\n"
        "options = llm.LlmOptions(llm.EndpointConfig('m', 'http://127.0.0.1:9/v1'))\n"
        "try:\n    llm.make_agents(['llm'], options)\n"
        "except Real2SimError as error:\n    print(error)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, cwd=tmp_path, check=True
    )
    assert "pip install 'real2sim[llm]'" in done.stdout and done.stdout.count("\n") == 1


def test_importing_real2sim_does_not_import_openai() -> None:
    script = "import real2sim.evaluate.llm, sys; print('openai' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert done.stdout.strip() == "False", done.stderr


def test_a_cache_of_another_format_is_refused(tmp_path: Path) -> None:
    cache = AnswerCache(tmp_path)
    cache._db.execute("UPDATE meta SET value = '9' WHERE name = 'version'")
    cache.close()
    with pytest.raises(DocumentError, match=r"answers\.sqlite: field 'format'.*--llm-cache"):
        AnswerCache(tmp_path)
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "answers.sqlite").write_bytes(b"not a database at all" * 100)
    with pytest.raises(InputError, match="cannot be used as the LLM answer cache"):
        AnswerCache(tmp_path / "other")


# --------------------------------------------------------------------------- lgx-embed


@pytest.fixture(scope="module")
def embedding_model() -> Any:
    pytest.importorskip("sentence_transformers", reason="needs real2sim[embed]")
    pytest.importorskip("all_minilm_l6_v2", reason="needs real2sim[embed] (the packaged weights)")
    from real2sim.evaluate.llm import embedding

    return embedding.load_model()


def test_lgx_embed_draws_a_toothbrush_towards_the_sink_and_toilet(embedding_model: Any) -> None:
    dom = DomView(
        star_dom(
            {"c": [], "bath": ["sink", "toilet"], "kitchen": ["oven", "refrigerator"]},
            {"toothbrush": ["c"] + ["hall"] * 0 + ["c"] * 2},
        )
    )
    agent = llm.make_agent("lgx-embed", llm.LlmOptions())
    for _ in range(3):  # deterministic: the same choice every time
        run = run_episode(agent, dom.episode(0), "c")
        assert run.trajectory[1] == "bath"
    scores = agent.chooser.scores(  # type: ignore[attr-defined]
        ["oven", "refrigerator", "sink", "toilet"],
        Observation(1, 3, "c", (), (), frozenset(), ("toothbrush",), dom.episode(0)),
        prompts.Memory(),
    )
    assert min(scores["sink"], scores["toilet"]) > max(scores["oven"], scores["refrigerator"])


def test_the_weights_are_checked_against_the_pinned_sha256(
    embedding_model: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from real2sim.evaluate.llm import embedding

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    folder = embedding.model_dir()  # unpacked from the package, checked
    assert folder.is_relative_to(tmp_path)
    (folder / "model.safetensors").write_bytes(b"planted")
    with pytest.raises(ModelUnavailable, match="do not have the pinned sha256"):
        embedding.model_dir()


def test_lgx_embed_and_its_tap_variant_run_the_protocol(
    embedding_model: Any, small_doms: dict[str, Any]
) -> None:
    agents = llm.make_agents(["lgx-embed", "tap-lgx-embed"], llm.LlmOptions())
    began = time.perf_counter()
    first = _evaluate(agents, small_doms)
    assert time.perf_counter() - began < 60
    again = _evaluate(["lgx-embed", "tap-lgx-embed"], small_doms)  # by name: the registry
    assert documents.dumps(first) == documents.dumps(again)
    assert {r["agent"] for r in first["records"]} == {"lgx-embed", "tap-lgx-embed"}


# --------------------------------------------------------------------------- the command line


def _cli(*arguments: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "real2sim", "evaluate", *arguments],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=600,
    )


@pytest.fixture
def dom_files(small_doms: dict[str, Any], tmp_path: Path) -> list[str]:
    paths = []
    for scenario, document in small_doms.items():
        path = tmp_path / f"{scenario}.dom.json"
        documents.write_document(document, path)
        paths.append(str(path))
    return paths


def test_evaluate_runs_llm_and_tap_llm_from_the_command_line_and_a_rerun_sends_nothing(
    server: ChatServerDouble, dom_files: list[str], tmp_path: Path
) -> None:
    common = ["--agents", "random,llm,tap-llm", "--starts", "2", "--episodes", "2"]
    endpoint = ["--llm-model", MODEL, "--llm-base-url", server.url, "--llm-cache", "cache"]
    first = _cli(*dom_files, *common, *endpoint, "--trajectories", "-o", "a.json", cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    assert "at most 80 requests" in first.stderr  # 2 agents x 40 decisions, said before
    assert "answers fetched" in first.stderr
    chats = len(server.chats)
    assert chats > 0 and (tmp_path / "cache" / "answers.sqlite").is_file()
    for name in ("llm", "tap-llm"):
        assert (tmp_path / f"a.{name}.transcript.jsonl").is_file()
    results = json.loads((tmp_path / "a.json").read_text(encoding="utf-8"))
    assert results["params"]["agents"] == ["random", "llm", "tap-llm"]

    second = _cli(*dom_files, *common, *endpoint, "--trajectories", "-o", "b.json", cwd=tmp_path)
    assert second.returncode == 0, second.stderr
    assert len(server.chats) == chats  # every answer from the cache
    assert (tmp_path / "b.json").read_bytes() == (tmp_path / "a.json").read_bytes()
    assert (tmp_path / "b.llm.transcript.jsonl").read_bytes() == (
        tmp_path / "a.llm.transcript.jsonl"
    ).read_bytes()


def test_evaluate_refuses_llm_agents_without_a_model_or_over_the_call_limit(
    server: ChatServerDouble, dom_files: list[str], tmp_path: Path
) -> None:
    missing = _cli(*dom_files, "--agents", "llm", "-o", "r.json", cwd=tmp_path)
    assert missing.returncode != 0 and "--llm-model" in missing.stderr
    assert "Traceback" not in missing.stderr and not (tmp_path / "r.json").exists()
    limited = _cli(
        *dom_files, "--agents", "llm", "--starts", "2", "--episodes", "2", "--llm-model", MODEL,
        "--llm-base-url", server.url, "--llm-max-calls", "10", "-o", "r.json", cwd=tmp_path,
    )  # fmt: skip
    assert limited.returncode != 0
    assert "--llm-max-calls 10: this run may need 40 requests" in limited.stderr
    assert server.chats == [] and not (tmp_path / "r.json").exists()


def test_an_endpoint_failing_mid_run_is_the_endpoint_error_not_the_agents(
    server: ChatServerDouble, dom_files: list[str], tmp_path: Path
) -> None:
    server.faults = [401] * 50  # the start-up check (a GET) passes; every chat is refused
    run = _cli(
        *dom_files, "--agents", "llm", "--starts", "1", "--episodes", "1", "--llm-model", MODEL,
        "--llm-base-url", server.url, "-o", "r.json", cwd=tmp_path,
    )  # fmt: skip
    assert run.returncode != 0 and "Traceback" not in run.stderr
    assert "refused the key" in run.stderr and "OPENAI_API_KEY" in run.stderr
    assert "agent 'llm' failed" not in run.stderr
    assert not (tmp_path / "r.json").exists()
