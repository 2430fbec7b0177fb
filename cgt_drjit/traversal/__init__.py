"""Ray traversals over the particle grids: CGT packets, single rays, shared ray/sphere math."""

from .cgt import trace_cgt
from .hits import NO_HIT, Hits
from .single_ray import trace_single_ray

__all__ = ["NO_HIT", "Hits", "trace_cgt", "trace_single_ray"]
