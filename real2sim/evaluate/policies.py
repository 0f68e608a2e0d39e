"""Trained policies on disk in a form that cannot run code: tensors plus a JSON of parameters.

A policy trained for key ``K`` is two files in the policy folder::

    <agent>-<K[:16]>.weights.pt     torch.save(model.policy.state_dict()): tensors only
    <agent>-<K[:16]>.policy.json    a real2sim/policy document: the training parameters
                                    (agent, reward, steps, seed, no_stay, n_envs), the
                                    key, what
                                    rebuilds the same MaskablePPO (``model``: observation
                                    size, action count, net arch) and the weights' sha256

Loading reads the document, checks it against the key and the DOM, checks the weights' sha256, and
reads the weights with ``torch.load(weights_only=True)``, which refuses anything but tensors
and plain containers; the caller rebuilds the model from the parameters and loads the state
dict into it. Nothing here unpickles arbitrary objects: a ``.zip`` of the old format
(``MaskablePPO.save``, whose ``:serialized:`` entries are pickles) is never opened, only
noticed, so the caller can say it trains again.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, cast

from real2sim import documents
from real2sim.errors import DocumentError
from real2sim.strict_json import cut

WEIGHTS_SUFFIX = ".weights.pt"
PARAMS_SUFFIX = ".policy.json"
LEGACY_SUFFIX = ".zip"
"""The old format (MaskablePPO.save): never opened, since loading it unpickles."""

WEIGHTS_FORMAT = "torch.save of the policy's state_dict; read with torch.load(weights_only=True)"
POLICY_CLASS = "MlpPolicy"
DEFAULT_NET_ARCH: dict[str, list[int]] = {"pi": [64, 64], "vf": [64, 64]}
"""MlpPolicy's default network, the one training uses: a stored policy must have it, so a
planted parameters file cannot make the loader build a network of any other size."""
DEFAULT_ACTIVATION = "Tanh"


@dataclass(frozen=True)
class PolicyFiles:
    """Where one policy's files are (or go)."""

    params: Path
    weights: Path
    legacy: Path

    @classmethod
    def of(cls, directory: Path, agent: str, key: str) -> PolicyFiles:
        stem = f"{agent}-{key[:16]}"
        return cls(
            params=directory / f"{stem}{PARAMS_SUFFIX}",
            weights=directory / f"{stem}{WEIGHTS_SUFFIX}",
            legacy=directory / f"{stem}{LEGACY_SUFFIX}",
        )


@dataclass(frozen=True)
class Stored:
    """A stored policy read back: its real2sim/policy document and its weights (tensors)."""

    document: dict[str, Any]
    state: dict[str, Any]


def expected_model(observation_size: int, action_count: int) -> dict[str, Any]:
    """The network a policy for a DOM of this size has (what :func:`model_params` records):
    the sizes of the DOM, and MlpPolicy's default architecture."""
    architecture = {"net_arch": DEFAULT_NET_ARCH, "activation": DEFAULT_ACTIVATION}
    sizes = {"observation_size": observation_size, "action_count": action_count}
    return {"policy": POLICY_CLASS, **sizes, **architecture}


def model_params(model: Any) -> dict[str, Any]:
    """What rebuilds ``model``'s network: sizes, net arch and activation (the defaults)."""
    policy = model.policy
    return {
        "policy": POLICY_CLASS,
        "observation_size": int(model.observation_space.shape[0]),
        "action_count": int(model.action_space.n),
        "net_arch": _plain(policy.net_arch),
        "activation": policy.activation_fn.__name__,
    }


def _plain(value: Any) -> Any:
    """net_arch as JSON: a dict of lists of ints, or a list of ints."""
    if isinstance(value, Mapping):
        return {str(k): [int(n) for n in v] for k, v in value.items()}
    return [int(n) for n in value]


def save(
    files: PolicyFiles,
    model: Any,
    params: Mapping[str, Any],
    dom_sha256: str,
    facts: Mapping[str, Any],
) -> dict[str, Any]:
    """Write the weights, then the real2sim/policy document naming their sha256 (both
    atomically); returns the document. A kill between the two leaves weights without a
    document: never used, rewritten by the next training."""
    import torch

    with documents.atomic_writer(files.weights, "wb") as handle:
        torch.save(model.policy.state_dict(), cast("IO[bytes]", handle))
    document = documents.new_document(
        "policy",
        params=params,
        inputs=[{"path": "dom", "sha256": dom_sha256, "kind": "dom"}],
        producer_info=documents.producer(**_library_versions()),
        **facts,
        model=model_params(model),
        weights={
            "file": files.weights.name,
            "sha256": documents.sha256_file(files.weights),
            "format": WEIGHTS_FORMAT,
        },
    )
    documents.write_document(document, files.params)
    return document


def _library_versions() -> dict[str, str]:
    import sb3_contrib
    import torch

    return {"torch": torch.__version__, "sb3_contrib": sb3_contrib.__version__}


def load(
    files: PolicyFiles,
    key: str,
    expected_model: Mapping[str, Any],
    expected_params: Mapping[str, Any] | None = None,
) -> Stored | str | None:
    """The stored policy for ``key``; None when there is none; a one-line reason (str) when
    there is one that cannot be used (damaged, for another DOM, trained otherwise, e.g. with
    another ``n_envs`` in ``expected_params``, not tensors): the caller trains again and says
    why. Never runs code from the files."""
    if not files.params.is_file() or not files.weights.is_file():
        if files.legacy.is_file():
            return (
                f"{files.legacy}: a policy in the old format (a pickle: loading it could run "
                "code) is never opened; trained again. Delete it when you no longer need it."
            )
        return None
    try:
        document = documents.read_document(files.params, expected="policy")
    except DocumentError as unreadable:
        return f"{cut(str(unreadable))}; trained again."
    mismatch = _mismatch(document, files, key, expected_model) or _other_params(
        document, expected_params or {}
    )
    if mismatch is not None:
        return f"{files.params}: {mismatch}; trained again."
    try:
        state = _read_tensors(files.weights)
    except Exception as error:  # a cache entry that is not plain tensors: retrain, never trust
        return (
            f"{files.weights}: not a file of tensors ({type(error).__name__}: "
            f"{cut(str(error), 120)}); trained again."
        )
    return Stored(document=document, state=state)


def _mismatch(
    document: Mapping[str, Any], files: PolicyFiles, key: str, expected_model: Mapping[str, Any]
) -> str | None:
    """Why ``document`` does not describe a usable policy for ``key``, or None."""
    if document.get("key") != key:
        return "the document of another policy (another key)"
    try:
        float(document["seconds"]), int(document["params"]["steps"])
        weights, model = document["weights"], document["model"]
        recorded = {name: model[name] for name in expected_model}
        sha256 = weights["sha256"]
    except (KeyError, TypeError, ValueError):
        return "an incomplete policy document"
    if recorded != dict(expected_model):
        return "the document of a network other than this DOM's"
    if documents.sha256_file(files.weights) != sha256:
        return f"{files.weights.name} does not match the sha256 recorded for it"
    return None


def _other_params(document: Mapping[str, Any], expected: Mapping[str, Any]) -> str | None:
    """Which training parameter of ``document`` differs from ``expected`` (a policy trained
    with another n_envs is another policy, even under a planted key), or None."""
    params = document.get("params")
    for name, value in expected.items():
        recorded = params.get(name) if isinstance(params, Mapping) else None
        if recorded != value:
            shown = cut(repr(recorded), 40)
            return f"a policy trained with {name} {shown}, not {value!r}"
    return None


def _read_tensors(path: Path) -> dict[str, Any]:
    """A state dict of tensors; torch's weights-only reader refuses any other object."""
    import torch

    state = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(state, dict) or not all(
        isinstance(name, str) and isinstance(value, torch.Tensor) for name, value in state.items()
    ):
        raise DocumentError("not a mapping of names to tensors")
    return state
