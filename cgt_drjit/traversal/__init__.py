"""Ray traversals over the particle grids: CGT packets, single rays, shared ray/sphere math."""

from .cgt import trace_cgt
from .hits import NO_HIT, Hits

__all__ = ["NO_HIT", "Hits", "trace_cgt"]
