"""Ray/sphere intersection in float32, written once for every traversal.

The formulation is the numerically robust one of Haines et al. ("Precision
Improvements for Ray/Sphere Intersection", Ray Tracing Gems, ch. 7): the
discriminant is computed from the distance of the centre to the ray line
(``r^2 - |f - (f.d) d|^2``) instead of ``b^2 - c``, which cancels
catastrophically when the eye is far from a small sphere, and the near root
is ``c / q`` so that it keeps its relative precision.

Directions must be unit length. A ray that starts inside a sphere reports
the exit point (the first root after ``t_min``).

Mailbox (standard grid): a sphere is referenced in every cell its box overlaps,
so a traversal meets it again in the next cells. Each lane keeps the records
it dealt with last in a ring of ``slots`` registers (the newest first) and
passes over a reference found there: testing a sphere again cannot change a
nearest hit, so the hits are bit-identical with and without it.
"""

from __future__ import annotations

import drjit as dr
from drjit.llvm import Array3f, Bool, Float, UInt32

MAILBOX_SLOTS = 4  # records a lane remembers (measured: see Mailbox)
_EMPTY_SLOT = 0xFFFFFFFF  # no record has this index


def intersect_sphere(
    o: Array3f, d: Array3f, center: Array3f, r: Float, t_min: Float | float = 0.0
) -> tuple[Bool, Float]:
    """Nearest root ``t > t_min`` of a unit-direction ray with a sphere (hit mask, t)."""
    f = o - center
    b = dr.dot(f, d)
    perp = f - b * d
    disc = r * r - dr.squared_norm(perp)
    hit = disc >= 0
    c = dr.squared_norm(f) - r * r
    q = -b - dr.copysign(dr.sqrt(dr.maximum(disc, 0.0)), b)
    t_near = c / q
    t_far = q
    t0 = dr.minimum(t_near, t_far)
    t1 = dr.maximum(t_near, t_far)
    t = dr.select(t0 > t_min, t0, t1)
    return hit & (t > t_min) & (q != 0), t


def keep_nearest(
    o: Array3f,
    d: Array3f,
    center: Array3f,
    r: Float,
    rec: UInt32,
    t_best: Float,
    best: UInt32,
    ignore: UInt32 | None = None,
    active: Bool | None = None,
    lower_on_tie: bool = False,
) -> tuple[Float, UInt32]:
    """Test sphere ``rec`` against a ray; keep it if it is hit before ``t_best``.

    ``ignore`` names a record never to report (the sphere a shadow ray leaves);
    ``active`` (if given) masks the lanes whose test counts. ``lower_on_tie``: an exact
    tie in t goes to the lower record, whatever order the spheres are met in (the
    standard grid, whose records are in input order but whose cells list them in the
    order the build's atomic slots came in).
    """
    hit, t = intersect_sphere(o, d, center, r)
    closer = hit & (t < t_best)
    if lower_on_tie:
        closer |= hit & (t == t_best) & (rec < best)
    if ignore is not None:
        closer &= rec != ignore
    if active is not None:
        closer &= active
    return dr.select(closer, t, t_best), dr.select(closer, rec, best)


class Mailbox:
    """The last records a lane dealt with, as a tuple of ``slots`` UInt32 registers.

    ==============  =====  ===================================================
    method          uses   meaning
    ==============  =====  ===================================================
    ``empty(k)``    init   k empty slots (k = 0: no mailbox, no code at all)
    ``holds(b, r)`` test   whether record r is in the ring (compare with all)
    ``push(b, r)``  store  shift r in as the newest where ``mask``
    ==============  =====  ===================================================

    The ring is plain loop state (a tuple), so a Dr.Jit loop carries it in
    registers. It only catches a sphere met again within ``slots`` tests, so it
    pays when ``slots`` is near the length of a cell's list. Measured on 100k
    spheres (uniform r = 0.5 / radii 0.1-1.0, λ = 1, 256^2 rays), ray/sphere
    tests left of those without a mailbox, single-ray DDA and CGT with 2 x 2
    rays a lane: 1 slot 98 % / 96 % and 99 % / 98.5 %; 4 slots 80 % / 73 % and
    86 % / 86 %; 8 slots 64 % / 60 % and 61 % / 63 %. A masked SIMD lane saves
    no arithmetic, so the single-ray kernel ran 1-15 % slower with 4 slots and
    4-27 % with 8; CGT ran 0.88-1.07x with either (two interleaved runs on a
    busy machine: indicative only).
    The order of a cell's references comes from atomic increments, so with a
    mailbox the counts vary slightly from build to build; the hits do not.
    """

    @staticmethod
    def empty(slots: int) -> tuple[UInt32, ...]:
        return tuple(UInt32(_EMPTY_SLOT) for _ in range(slots))

    @staticmethod
    def holds(box: tuple[UInt32, ...], rec: UInt32) -> Bool:
        seen = Bool(False)
        for slot in box:
            seen |= slot == rec
        return seen

    @staticmethod
    def push(box: tuple[UInt32, ...], rec: UInt32, mask: Bool) -> tuple[UInt32, ...]:
        if not box:
            return box
        shifted = (rec, *box[:-1])
        return tuple(dr.select(mask, new, old) for new, old in zip(shifted, box, strict=True))


def sphere_normal(o: Array3f, d: Array3f, t: Float, center: Array3f) -> Array3f:
    """Unit outward normal of a sphere where the ray ``o + t d`` meets it.

    Formed as ``(o - c) + t d``, not ``(o + t d) - c``: the difference of the eye and a
    nearby centre is exact in float32, while the hit point ``o + t d`` far from the world
    origin is rounded to an ulp of its coordinates (0.06 at 1e6, a fifth of a small
    sphere's radius).
    """
    return dr.normalize(dr.fma(d, t, o - center))
