"""Every traversal against Mitsuba 3 on the same rays (sphere shapes as ground truth).

Metric and tolerance (issue: image validation): over all pixels the hit masks
agree on >= 99.9 %, over pixels both hit the particle ids agree on >= 99.9 %,
and the median relative depth error is <= 1e-5. The camera is kept close to the
data so that Mitsuba's own float32 error does not dominate (cgt_drjit.validation).
"""

from __future__ import annotations

import pytest

from cgt_drjit.render import Settings
from cgt_drjit.validation import SCENE_KINDS, validate

HIT_MASK_AGREEMENT = 0.999
ID_AGREEMENT = 0.999
MEDIAN_REL_DEPTH = 1e-5


@pytest.mark.parametrize("kind", SCENE_KINDS)
@pytest.mark.parametrize("method", ["cgt", "standard", "single"])
@pytest.mark.parametrize(("packet", "unroll"), [(2, 1), (4, 1), (8, 1), (16, 1), (2, 2), (8, 2)])
def test_matches_mitsuba_on_the_same_rays(kind, method, packet, unroll):
    a = validate(kind, Settings(method=method, packet=packet, unroll=unroll))
    assert a["hits"] > 0.1 * a["rays"], "the camera should see plenty of particles"
    assert a["hit_mask"] >= HIT_MASK_AGREEMENT, a
    assert a["same_id"] >= ID_AGREEMENT, a
    assert a["median_rel_depth"] <= MEDIAN_REL_DEPTH, a
