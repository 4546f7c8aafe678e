"""The paper's qualitative claims, measured on its scenes at 128 x 128 to t = 30.

The README reports the same table at 128 and 256 (``python -m angio_sweep.analysis.claims``).
Claims that hold at this resolution are asserted here; the others are asserted
not to hold, so that a change in the model's behaviour shows up either way.
"""

import pytest

from angio_sweep.analysis.claims import measure_claims

EXPECTED_AT_128 = {
    "cells first spread apart by repulsion": True,
    "then drift slowly outwards": True,
    "after the first spread, all cells move towards larger x": False,  # 9 of 10 cells
    "ODE: fast spreading, then slow motion in +x": True,
    "PDE: fast spreading, then slow motion in +x": True,
    "the PDE model gives sharper vessels than the ODE model": False,  # at 128: CH smooths f to > 0.5
    "some cells move very differently between M = 0 and M = 1": True,
    "cells head for (50, 0)": True,
    "some cells go to the lower right (adhesion keeps followers behind a leader)": True,
    "a larger mu gives more vessel (mu = 1 least, mu = 100 most) at t = 30": True,
}


@pytest.mark.slow
def test_paper_claims_at_128():
    claims = {c.claim: c for c in measure_claims(128, 30.0)}
    assert set(claims) == set(EXPECTED_AT_128)
    for text, expected in EXPECTED_AT_128.items():
        assert claims[text].holds == expected, (text, claims[text].measured)
