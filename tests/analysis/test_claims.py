"""The paper's qualitative claims, measured on its scenes at 128 x 128 to t = 30.

The README reports the same table at 128 and 256 (``python -m angio_sweep.analysis.claims``).
Claims that hold at this resolution are asserted to hold; the others are asserted
not to hold, so that a change in the model's behaviour shows up either way.

A test that a correct model passes proves little unless a wrong model fails it:
the same criteria are measured on models with one term switched off (no
intercellular repulsion, F_rep = 0; no chemotaxis, a3 = 0) at the same grid, and
the claims that term is responsible for must come out false there.
"""

import pytest

from angio_sweep.analysis import claims as C
from angio_sweep.analysis.claims import measure_claims

N, T_END = 128, 30.0

EXPECTED_AT_128 = {
    "cells first spread apart by repulsion": True,
    "then drift slowly outwards": True,
    "after the first spread, all cells move towards larger x": False,  # 9 of 10 cells
    "ODE: fast spreading, then slow motion in +x": True,
    "PDE: fast spreading, then slow motion in +x": True,
    "the PDE model gives sharper vessels than the ODE model": False,  # at 128: CH smooths f to > 0.5
    "some cells move very differently between M = 0 and M = 1": True,
    # 49.6 -> 41.4, but 41.4 without chemotaxis too: at 128 to t = 30 the cells' initial +x polarity,
    # not the tumour's VEGF, brings them nearer
    "cells head for (50, 0)": False,
    "some cells go to the lower right (adhesion keeps followers behind a leader)": True,  # 3 of 20
    "a larger mu gives more vessel (mu = 1 least, mu = 100 most)": True,  # int(1 - f) 3.3, 33, 364
}


@pytest.mark.slow
def test_paper_claims_at_128():
    claims = {c.claim: c for c in measure_claims(N, T_END)}
    assert set(claims) == set(EXPECTED_AT_128)
    for text, expected in EXPECTED_AT_128.items():
        assert claims[text].holds == expected, (text, claims[text].measured)
    for c in claims.values():  # every time named is a time of the runs: their end, or the first phase's
        text = c.measured + c.criterion
        assert "t = 20" not in text, c.claim
        assert ("t = 30" in text) == (c.claim != "cells first spread apart by repulsion"), c.claim


@pytest.mark.slow
def test_without_repulsion_cells_do_not_spread():
    """F_rep = 0: nothing pushes the ten cells of the collision scene apart."""
    claims = {c.claim: c for c in C.collision_claims(N, T_END, {"F_rep": 0.0})}
    assert not claims["cells first spread apart by repulsion"].holds, claims  # 1.26 -> 1.54 by t = 2
    assert not claims["then drift slowly outwards"].holds  # its slow drift is faster than its "spread"


@pytest.mark.slow
def test_without_chemotaxis_cells_neither_follow_the_gradient_nor_head_for_the_tumour():
    """a3 = 0: in the chemotaxis scene the cells' gain in x after the spread collapses (at 128, fourth order:
    5.5 on average with chemotaxis, 1.9 without; second order: 5.8 and 2.0), and the tumour claim, whose
    criterion compares with exactly this model, fails. The share of the ten cells that gain x is not
    asserted: it moves in steps of one cell (80 % against 70 % at fourth order, 90 % against 60 % at second).

    Measured, and so not asserted as broken: without chemotaxis the sprouting cells still advance in +x
    (mean x 2.6 -> 19.9 at t = 30 against 20.6; their initial +x polarity persists) and the tumour cells
    still get nearer to (50, 0) (41.4 both): at 128 to t = 30 those two claims measure motion, not its cause.
    """
    paper = C.chemotaxis_claims(N, T_END)[0]
    blind = C.chemotaxis_claims(N, T_END, {"a3": 0.0})[0]
    assert not blind.holds
    assert blind.values["mean_gain"] < 0.5 * paper.values["mean_gain"], (paper.measured, blind.measured)
    heading = {c.claim: c for c in C.tumour_claims(N, T_END, {"a3": 0.0}, mus=(10.0,))}["cells head for (50, 0)"]
    assert not heading.holds and heading.values["no_chemotaxis"] == pytest.approx(heading.values["t_end"])


def test_claim_times_come_from_the_runs():
    """A run shorter than the paper's first phase is refused, not measured at a time it never reached."""
    spread, drift = C.collision_claims(24, 2.5)
    assert "t = 2 " in spread.measured + " " and "t = 2.5" in drift.measured and "t = 2.5" in drift.criterion
    claims = (spread, drift)
    assert "t = 30" not in " ".join(c.measured + c.criterion for c in claims)
    with pytest.raises(ValueError, match="beyond t = 2"):
        C.collision_claims(24, 1.0)
