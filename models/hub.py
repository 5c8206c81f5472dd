"""Resolving model weights offline-first: a local folder, a package that ships weights, or a hub id."""
from __future__ import annotations

import os
from pathlib import Path


class ModelUnavailableError(RuntimeError):
    """The weights are neither local nor in the Hugging Face cache, and may not be downloaded here."""


def _offline() -> bool:
    return any(os.environ.get(k, "").lower() in ("1", "true", "yes") for k in ("HF_HUB_OFFLINE", "TRANSFORMERS_OFFLINE"))


def hub_reachable(timeout: float = 5.0) -> str | None:
    """``None`` when the Hugging Face hub (``HF_ENDPOINT``) answers within ``timeout`` seconds, else why not.

    A short probe before a download: without it, ``from_pretrained`` on a machine with no route to the hub
    retries for many minutes before it gives up."""
    import urllib.error
    import urllib.request

    try:
        from huggingface_hub import constants

        endpoint = constants.ENDPOINT
    except Exception:
        endpoint = os.environ.get("HF_ENDPOINT", "https://huggingface.co")
    try:
        urllib.request.urlopen(urllib.request.Request(f"{endpoint.rstrip('/')}/api/models?limit=1", method="HEAD"),
                               timeout=timeout).close()
    except urllib.error.HTTPError:
        return None                         # it answered (an error status is still an answer)
    except Exception as e:                  # DNS, refused, timed out, TLS: no usable hub
        return f"{endpoint} did not answer within {timeout:g} s ({type(e).__name__}: {e})"
    return None


def _unavailable(kind: str, name: str, why: str) -> ModelUnavailableError:
    return ModelUnavailableError(
        f"{kind}: the weights of {name!r} are not in the local Hugging Face cache and {why}. Download them on a "
        f"connected machine (`huggingface-cli download {name}`) and copy the cache, or pass a local folder saved "
        f"with save_pretrained().")


def resolve_pretrained(name_or_path: str | Path, kind: str, required_file: str = "config.json") -> tuple[str, bool]:
    """``(what to pass to from_pretrained, local_files_only)`` for a local folder or a hub id.

    A folder must hold ``required_file``. A hub id is used from the local Hugging Face cache when it is
    there; otherwise, when the hub is switched off (``HF_HUB_OFFLINE=1`` / ``TRANSFORMERS_OFFLINE=1``),
    this raises :class:`ModelUnavailableError` at once with instructions instead of waiting on the network;
    otherwise the hub is probed first (:func:`hub_reachable`, a few seconds at most) and, when it does not
    answer, the same error is raised; a connected machine downloads as usual.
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
        raise _unavailable(kind, name, "the hub is offline (HF_HUB_OFFLINE/TRANSFORMERS_OFFLINE)")
    problem = hub_reachable()
    if problem:
        raise _unavailable(kind, name, f"the hub cannot be reached: {problem}")
    return name, False
