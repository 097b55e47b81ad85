"""The layout contract of a compiled variant: named blocks of x, theta, z, u, y (from meta.json).

Every consumer reads vectors by block name through this module; nothing slices
by counts. ``sig.x["p_hat"]`` is a `Block`; ``sig.theta.pack({...})`` builds
the flat parameter vector from values given per block.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from codegen.errors import ConfigError


@dataclass(frozen=True)
class Block:
    """A named block of a vector: ``offset``, ``size`` and its elements' ``names``."""
    name: str
    offset: int
    size: int
    names: tuple

    @property
    def slice(self) -> slice:
        """The block's elements as a slice of its vector."""
        return slice(self.offset, self.offset + self.size)


class Layout:
    """One vector (x, theta, z, u, y) as an ordered sequence of blocks."""

    def __init__(self, vector: str, rows: list[dict]):
        self.vector = vector
        self.blocks = {}
        off = 0
        for r in rows:
            if r["offset"] != off or r["size"] != len(r["names"]):
                raise ConfigError(f"signature of {vector}: block {r['block']!r} is not contiguous")
            self.blocks[r["block"]] = Block(r["block"], r["offset"], r["size"], tuple(r["names"]))
            off += r["size"]
        self.size = off
        self.names = [n for b in self.blocks.values() for n in b.names]

    def __contains__(self, block: str) -> bool:
        return block in self.blocks

    def __getitem__(self, block: str) -> Block:
        try:
            return self.blocks[block]
        except KeyError:
            raise KeyError(f"{self.vector} has no block {block!r} (blocks: {list(self.blocks)})") from None

    def __iter__(self):
        return iter(self.blocks.values())

    def __len__(self) -> int:
        return self.size

    def get(self, vec, block: str):
        """The block's part of ``vec`` (last axis), or None if the vector has no such block."""
        b = self.blocks.get(block)
        return None if b is None else np.asarray(vec)[..., b.slice]

    def index(self, name: str) -> int:
        """Offset of the element called ``name``."""
        return self.names.index(name)

    def unpack(self, vec) -> dict:
        """Block name -> the block's part of ``vec`` (last axis)."""
        vec = np.asarray(vec)
        return {b.name: vec[..., b.slice] for b in self.blocks.values()}

    def pack(self, values: Mapping[str, Mapping[str, float] | Sequence[float]]) -> np.ndarray:
        """Flat vector from per-block values: a mapping by element name or a sequence in order.

        Every block of the layout must be given (an empty block may be omitted).
        """
        out = np.empty(self.size)
        extra = set(values) - set(self.blocks)
        if extra:
            raise ConfigError(f"{self.vector}: no block(s) {sorted(extra)} (blocks: {list(self.blocks)})")
        for b in self.blocks.values():
            v = values.get(b.name, {} if b.size == 0 else None)
            if v is None:
                raise ConfigError(f"{self.vector}: no values for block {b.name!r} ({list(b.names)})")
            if isinstance(v, Mapping):
                missing = [n for n in b.names if n not in v]
                if missing:
                    raise ConfigError(f"{self.vector} block {b.name!r}: missing {missing}")
                v = [v[n] for n in b.names]
            v = np.asarray(v, dtype=float).ravel()
            if v.size != b.size:
                raise ConfigError(f"{self.vector} block {b.name!r}: {v.size} values for "
                                  f"{b.size} ({list(b.names)})")
            out[b.slice] = v
        return out


class Signature:
    """All vectors of one variant, as named blocks.

    Attributes
    ----------
    x, xdot, theta, z, u, y : Layout
        Each vector's blocks: ``sig.x["p_hat"]`` is a Block (name, offset, size, names);
        ``sig.x.get(array, "p_hat")`` its columns of an array.
    """

    VECTORS = ("x", "theta", "z", "u", "y")

    def __init__(self, variant: str, sig: dict):
        self.variant = variant
        for v in self.VECTORS:
            setattr(self, v, Layout(v, sig.get(v, [])))
        self.xdot = Layout("xdot", sig.get("xdot", []))

    def __repr__(self):
        return f"Signature({self.variant}: " + ", ".join(
            f"{v}=[{', '.join(f'{b.name}:{b.size}' for b in getattr(self, v))}]" for v in self.VECTORS) + ")"
