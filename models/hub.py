"""Resolving model weights offline-first: a local folder, a package that ships weights, or a hub id."""
from __future__ import annotations

import os
from pathlib import Path


class ModelUnavailableError(RuntimeError):
    """The weights are neither local nor in the Hugging Face cache, and may not be downloaded here."""


def _offline() -> bool:
    return any(os.environ.get(k, "").lower() in ("1", "true", "yes") for k in ("HF_HUB_OFFLINE", "TRANSFORMERS_OFFLINE"))


def resolve_pretrained(name_or_path: str | Path, kind: str, required_file: str = "config.json") -> tuple[str, bool]:
    """``(what to pass to from_pretrained, local_files_only)`` for a local folder or a hub id.

    A folder must hold ``required_file``. A hub id is used from the local Hugging Face cache when it is
    there; otherwise, when the hub is switched off (``HF_HUB_OFFLINE=1`` / ``TRANSFORMERS_OFFLINE=1``),
    this raises :class:`ModelUnavailableError` at once with instructions instead of waiting on the network.
    """
    path = Path(name_or_path).expanduser()
    if path.exists():
        if not (path / required_file).exists():
            raise ModelUnavailableError(f"{kind}: {path} has no {required_file}; point to a folder written by "
                                        f"save_pretrained()")
        return str(path), True
    name = str(name_or_path)
    try:
        from huggingface_hub import try_to_load_from_cache

        cached = isinstance(try_to_load_from_cache(name, required_file), str)
    except Exception:                      # a malformed id, or no huggingface_hub
        cached = False
    if cached:
        return name, True
    if _offline():
        raise ModelUnavailableError(
            f"{kind}: the weights of {name!r} are not in the local Hugging Face cache and the hub is offline "
            f"(HF_HUB_OFFLINE/TRANSFORMERS_OFFLINE). Download them on a connected machine "
            f"(`huggingface-cli download {name}`) and copy the cache, or pass a local folder saved with "
            f"save_pretrained().")
    return name, False
