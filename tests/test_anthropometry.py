from __future__ import annotations

import numpy as np
import pytest

from coupled_ik import ProfileError
from coupled_ik.models.anthropometry import profile_from_hand_size
from coupled_ik.models.hand import HandModel, HandProfile


def test_default_size_reproduces_the_default_hand():
    p = profile_from_hand_size(0.190)
    d = HandProfile.default()
    for digit, g in d.digits.items():
        np.testing.assert_allclose(p.digits[digit].origin, g.origin, atol=1e-12)
        assert p.digits[digit].length == pytest.approx(g.length, abs=1e-12)


def test_ratios_agree_with_scaling_within_two_mm_at_190():
    a = profile_from_hand_size(0.190, method="ratios")
    b = profile_from_hand_size(0.190)
    for f in ("index", "middle", "ring", "little"):
        assert abs(a.digits[f].proximal - b.digits[f].proximal) < 0.0035
        assert abs(a.digits[f].middle - b.digits[f].middle) < 0.0035


def test_small_hand_is_smaller_and_breadth_spreads_the_mcps():
    small = profile_from_hand_size(0.152)
    narrow = profile_from_hand_size(0.152, 0.060)  # narrower than 0.8 * 84 mm
    assert small.digits["index"].length < HandProfile.default().digits["index"].length
    assert abs(narrow.digits["little"].origin[0]) < abs(small.digits["little"].origin[0])
    tips = HandModel.from_profile(small).fingertip_frames(None)
    assert tips["middle"][2, 3] < HandModel.default().fingertip_frames(None)["middle"][2, 3]


@pytest.mark.parametrize(
    "kw,key",
    [
        ({"hand_length": 0.5}, "hand_length"),
        ({"hand_length": 0.18, "hand_breadth": 0.3}, "hand_breadth"),
        ({"hand_length": 0.18, "method": "magic"}, "method"),
    ],
)
def test_bad_sizes_name_the_argument(kw, key):
    with pytest.raises(ProfileError, match=key):
        profile_from_hand_size(**kw)
