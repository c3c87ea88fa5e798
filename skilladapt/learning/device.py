"""Where the networks train and run: :func:`resolve_device`.

The default is the CPU (bit-identical to what the presets' measurements used); ``"auto"`` takes
CUDA when torch sees a GPU, else the CPU; any name torch knows (``"cuda"``, ``"cuda:1"``) is used
as given, and refused with :class:`~skilladapt.errors.InvalidInputError` when it is not there.
"""

from __future__ import annotations

import torch

from skilladapt.errors import InvalidInputError

DEFAULT_DEVICE = "cpu"


def resolve_device(name: str | torch.device | None = None) -> torch.device:
    """The torch device for ``name``: None -> CPU, ``"auto"`` -> CUDA when present else CPU."""
    if isinstance(name, torch.device):
        dev = name
    else:
        key = DEFAULT_DEVICE if name is None else str(name).strip().lower()
        if key == "auto":
            return torch.device("cuda" if torch.cuda.is_available() else "cpu")
        try:
            dev = torch.device(key)
        except (RuntimeError, ValueError) as e:
            raise InvalidInputError(f"unknown device {name!r}; use 'cpu', 'cuda', 'cuda:<n>' or 'auto'") from e
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise InvalidInputError(f"device {name!r} asked for but torch sees no CUDA GPU; use 'cpu' or 'auto'")
    if dev.type not in ("cpu", "cuda"):
        raise InvalidInputError(f"device {name!r}: only 'cpu' and 'cuda' are supported")
    return dev
