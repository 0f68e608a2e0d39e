"""The options and arguments several commands share, and the checks of their values.

Checks raise :class:`~real2sim.errors.InputError` from inside the command, so a bad value gets
the same one red line (and exit status 1) as any other real2sim error.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from real2sim.domify import DomifyConfig
from real2sim.errors import InputError
from real2sim.ingest.stage import IngestConfig
from real2sim.pipeline import field_docs
from real2sim.tag.config import TagConfig


def described(config_class: type, field: str, *flags: str, extra: str = "", **settings: Any) -> Any:
    """A ``typer.Option`` whose help is the docstring of ``config_class.field``: each option is
    described once, beside the setting it controls (``extra`` adds what only the command line
    has, such as its default's source)."""
    text = field_docs(config_class).get(field, "")
    # Docstrings are written for readers of the code: no reST quotes, no line breaks, and
    # rich would read "[...]" as markup.
    text = f"{text} {extra}".replace("``", "").replace("None: ", "If not given: ")
    text = " ".join(text.split()).replace("[", "\\[")
    return typer.Option(*flags, help=text, **settings)


WorkspaceOption = Annotated[
    Path | None,
    typer.Option(
        "--workspace",
        "-w",
        help="Workspace folder \\[default: found from here: ./.real2sim, a parent's, or the one "
        "in a subfolder; or $REAL2SIM_WORKSPACE].",
        show_default=False,
    ),
]
NewWorkspaceOption = Annotated[
    Path | None,
    typer.Option(
        "--workspace",
        "-w",
        help="Workspace folder \\[default: PHOTOS/.real2sim].",
        show_default=False,
    ),
]
PhotosArgument = Annotated[Path, typer.Argument(help="The photo folder.", show_default=False)]
MaxSizeOption = Annotated[int, described(IngestConfig, "max_size", "--max-size")]
ManifestOption = Annotated[
    Path | None, described(IngestConfig, "manifest", "--manifest", show_default=False)
]
ModelOption = Annotated[
    str | None,
    described(
        TagConfig,
        "model",
        "--model",
        "-m",
        extra="yolov8n.pt is downloaded where there is network.",
        show_default=False,
    ),
]
DeviceOption = Annotated[str, described(TagConfig, "device", "--device")]
StepsOption = Annotated[int, described(DomifyConfig, "steps", "--steps", "-T")]
EpisodesOption = Annotated[int, described(DomifyConfig, "episodes", "--episodes", "-E")]
JsonOption = Annotated[bool, typer.Option("--json", help="Print a JSON summary on stdout.")]
DocumentArgument = Annotated[
    str | None,
    typer.Argument(
        help="A document file, or a workspace revision (head, r0002, ...) "
        "\\[default: the workspace's newest DOM, else its newest revision].",
        show_default=False,
    ),
]


def revision_argument(purpose: str) -> Any:
    """The optional REVISION argument of a stage that works on one revision (``purpose``:
    what the stage does to it, e.g. "tag")."""
    return typer.Argument(
        help=f"The workspace revision to {purpose} (head, r0001, ...) \\[default: head].",
        show_default=False,
    )


# --------------------------------------------------------------------------- value checks


def check_photo_folder(photos: Path) -> None:
    """Refuse a PHOTOS argument that is not an existing folder."""
    if not photos.exists():
        raise InputError(f"{photos}: no such folder. Give the folder that holds your photos.")
    if not photos.is_dir():
        raise InputError(f"{photos}: not a folder. Give the folder that holds your photos.")


def check_choice(option: str, value: str, choices: tuple[str, ...]) -> None:
    """Refuse a ``value`` of ``option`` that is not one of ``choices``."""
    if value not in choices:
        allowed = f"{', '.join(choices[:-1])} or {choices[-1]}"
        raise InputError(f"{option}: {value!r}; use {allowed}.")


def comma_list(text: str | None, option: str | None = None) -> tuple[str, ...] | None:
    """``"cup, bottle,,chair"`` -> ("cup", "bottle", "chair"); None (or "") -> None.

    With ``option`` (its flag), a list that names nothing (``","``) is refused here, so the
    message is about the list and not about whatever an empty list leads to later."""
    if not text:
        return None
    items = tuple(filter(None, (item.strip() for item in text.split(","))))
    if option is not None and not items:
        raise InputError(
            f"{option}: {text[:40]!r} names nothing; give names separated by commas "
            f"(e.g. {option} mug,phone), or leave {option} out."
        )
    return items


def parse_box(text: str | None) -> tuple[int, int, int, int] | None:
    """``--box x1,y1,x2,y2`` as whole pixels; None when the option was not given."""
    if text is None:
        return None
    parts = [part.strip() for part in text.split(",")]
    try:
        x1, y1, x2, y2 = (int(float(part)) for part in parts)
    except ValueError:
        raise InputError(f"--box: {text!r} is not x1,y1,x2,y2 (four numbers, pixels).") from None
    if x2 <= x1 or y2 <= y1:
        raise InputError(f"--box: {text!r} has no area (x2 must exceed x1, y2 must exceed y1).")
    return (x1, y1, x2, y2)
