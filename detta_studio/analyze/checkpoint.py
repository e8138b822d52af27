"""Reading the ``.pt`` weights files that ``detta train head`` / ``detta train skeleton`` write."""

from __future__ import annotations

from pathlib import Path

import torch

from detta_studio.errors import DettaError


def load_checkpoint(path: str | Path, weights_format: str, made_by: str) -> dict:
    """The checkpoint dict of a weights file whose ``format`` field is ``weights_format``.

    Raises DettaError naming the file when it is missing, not a torch file, or another kind of weights
    (``made_by`` names the command that writes the expected kind, for the message).
    """
    path = Path(path)
    if not path.is_file():
        raise DettaError(f"{path}: no such weights file")
    try:
        checkpoint = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # torch raises many types for foreign files
        raise DettaError(f"{path}: not a torch weights file ({type(error).__name__})") from None
    if not isinstance(checkpoint, dict) or checkpoint.get("format") != weights_format:
        raise DettaError(f"{path}: not weights from {made_by} (format {weights_format!r})")
    return checkpoint
