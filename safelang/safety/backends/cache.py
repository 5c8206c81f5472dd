"""A disk cache for cold value solves: the floor plan's first BRT is the same every time a map is driven
(the paper computes it offline), so it is solved once and read back afterwards.

An entry is keyed by everything the published value depends on — the (capped) margin's bytes, the grid, the
dynamics, the solver and sampled-data settings, the device, the torch version and the source of the code that
computes it — so a hit is the value a fresh solve would publish, bit for bit on the same machine. Reading
fails closed: an entry that does not load, or whose key, shape or margin does not match, or whose values are
not finite, is ignored (and rewritten by the solve that follows).
"""
from __future__ import annotations

import hashlib
import json
import logging
import os
import tempfile
from pathlib import Path
from typing import Any

import torch
from torch import Tensor

log = logging.getLogger(__name__)

FORMAT = 1
_ROOT = Path(__file__).resolve().parents[3]
SOURCES = ("solvers/hji", "solvers/dynamics.py", "solvers/grid.py", "safelang/safety/backends/base.py",
           "safelang/safety/backends/grid.py", "safelang/safety/filter.py")


def source_digest() -> str:
    """SHA-256 of the code that computes a grid value (:data:`SOURCES`)."""
    h = hashlib.sha256()
    for name in SOURCES:
        path = _ROOT / name
        for f in sorted(path.rglob("*.py")) if path.is_dir() else [path]:
            h.update(f.relative_to(_ROOT).as_posix().encode())
            h.update(f.read_bytes())
    return h.hexdigest()


class ValueCache:
    """Cold solves under ``directory`` (created on first write), one ``<key>.pt`` file each."""

    def __init__(self, directory: str | os.PathLike) -> None:
        self.directory = Path(os.path.expanduser(str(directory)))
        self._source = source_digest()

    def key(self, margin: Tensor, **parts: Any) -> str:
        """The entry's name: SHA-256 of ``margin``'s bytes and ``parts`` (JSON-serialisable, ``repr`` else)."""
        h = hashlib.sha256()
        h.update(json.dumps({"format": FORMAT, "torch": torch.__version__, "source": self._source, **parts},
                            sort_keys=True, default=repr).encode())
        m = margin.detach().to("cpu").contiguous()
        h.update(str((tuple(m.shape), m.dtype)).encode())
        h.update(m.numpy().tobytes())
        return h.hexdigest()

    def load(self, key: str, margin: Tensor) -> dict | None:
        """The entry ``key`` if it is there and sound for ``margin`` (see the module docstring), else ``None``."""
        path = self.directory / f"{key}.pt"
        if not path.is_file():
            return None
        try:
            entry = torch.load(path, map_location=margin.device, weights_only=True)
            result = entry["result"]
            ok = (entry.get("key") == key and result["values"].shape == margin.shape
                  and torch.equal(result["margin"], margin) and torch.isfinite(entry["values"]).all()
                  and entry["values"].shape == margin.shape)
        except Exception as e:                                 # a partial or foreign file: solve instead
            log.warning("value cache entry %s is unreadable (%s: %s); solving instead", path, type(e).__name__, e)
            return None
        if not ok:
            log.warning("value cache entry %s does not match its key; solving instead", path)
            return None
        return entry

    def save(self, key: str, entry: dict) -> None:
        """Write ``entry`` atomically (a reader never sees half a file); a failure is logged, not raised."""
        tmp = None
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=self.directory, suffix=".tmp")
            os.close(fd)
            torch.save({**entry, "key": key}, tmp)
            os.replace(tmp, self.directory / f"{key}.pt")
        except Exception as e:
            log.warning("could not write the value cache under %s (%s: %s)", self.directory, type(e).__name__, e)
            if tmp is not None and os.path.exists(tmp):
                os.remove(tmp)
