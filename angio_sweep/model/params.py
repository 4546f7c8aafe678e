"""The model's parameters, declared once.

Each parameter carries its default, unit, bounds and a one-line description. The
same declaration drives validation of experiment files, ``angio-sweep params``
and the netCDF attributes of every run. Values follow Table 1 of the paper;
``M_q`` (no value in the paper) and ``noise`` are ours, see docs/model.md (departure 4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Param:
    name: str
    default: float
    unit: str
    description: str
    lower: float = -math.inf
    upper: float = math.inf
    lower_inclusive: bool = True
    source: str = "Table 1"
    sampling: tuple[float, float] | None = None  # the default range of sampling designs (sweep.designs)

    @property
    def sample_range(self) -> tuple[float, float] | None:
        """The range a sampling design explores by default: ``sampling``, else half to twice the default
        (within the valid range); None for a default of 0."""
        if self.sampling is not None:
            return self.sampling
        if self.default == 0:
            return None
        return (self.default / 2, min(self.default * 2, self.upper))

    def check(self, value: float) -> str | None:
        """Return why ``value`` is out of range, or None when it is fine."""
        if not math.isfinite(value):
            return "a finite number"
        lo_ok = value >= self.lower if self.lower_inclusive else value > self.lower
        if not lo_ok or value > self.upper:
            return f"a number in {self.range_text()}"
        return None

    def range_text(self) -> str:
        lo = "[" if self.lower_inclusive else "("
        hi = "inf)" if math.isinf(self.upper) else f"{self.upper:g}]"
        return f"{lo}{self.lower:g}, {hi}"


_ND = "1"  # nondimensional: the paper gives no units, lengths and times are its own
_L = "length unit"
_T = "time unit"

PARAMS: dict[str, Param] = {
    p.name: p
    # sampling ranges of d_*_factor are disjoint: every sample keeps d_neutral < d_adh < d_reach
    for p in [
        Param("a1", 10.0, f"{_L}/{_T}", "cell mobility (phi(f) = a1 exp(-4 f))", 0.0),
        Param("a2", 1.0, f"{_L}^2/{_T}", "repulsion of cells by the fibronectin gradient", 0.0),
        Param("a3", 1.0, _ND, "chemotaxis: weight of grad c in the polarity equation", 0.0),
        Param("a4", 0.1, _ND, "alignment: weight of dx/dt in the polarity equation", 0.0),
        Param("a5", 0.1, _L, "radius of influence of a cell in H = sum exp(-r/a5)", 0.0, lower_inclusive=False),
        Param("D", 1.0, f"{_L}^2", "square of the transition width of f (Cahn-Hilliard eps1)", 0.0),
        Param("M", 1.0, f"{_L}^2/{_T}", "mobility of fibronectin; 0 gives the pointwise ODE model", 0.0),
        Param(
            "mu",
            10.0,
            f"1/{_T}",
            "fibronectin degradation rate by the cells (paper: 1, 10, 100)",
            0.0,
            sampling=(1.0, 100.0),
        ),
        Param("q0", 10.0, _ND, "reference size of the polarity |q|", 0.0),
        Param(
            "alpha",
            0.1,
            _ND,
            "noise persistence: zeta <- (1 - alpha) zeta + sqrt(dt) N",
            0.0,
            1.0,
            sampling=(0.02, 0.5),
        ),
        Param("M_q", 1.0, f"1/{_T}", "polarity relaxation rate (value ours: not in Table 1)", 0.0, source="ours"),
        Param("d_core", 12.0, _L, "cell diameter, repulsive range of g1", 0.0, lower_inclusive=False),
        Param("d_neutral_factor", 1.5, _ND, "d_neutral / d_core", 1.0, sampling=(1.2, 1.5)),
        Param("d_adh_factor", 1.534, _ND, "d_adh / d_core", 1.0, sampling=(1.52, 1.7)),
        Param("d_reach_factor", 1.834, _ND, "d_reach / d_core", 1.0, sampling=(1.72, 2.2)),
        Param("F_rep", 5.0, _ND, "intercellular repulsion strength", 0.0),
        Param("F_att", 1.0, _ND, "intercellular attraction strength", 0.0),
        Param(
            "noise", 1.0, _ND, "noise amplitude multiplying N(0,1) in eq 3.5 (0 switches noise off)", 0.0, source="ours"
        ),
    ]
}


def default_params() -> dict[str, float]:
    return {name: p.default for name, p in PARAMS.items()}


def interaction_radii(params: dict[str, float]) -> tuple[float, float, float, float]:
    """(d_core, d_neutral, d_adh, d_reach) in length units."""
    d_core = params["d_core"]
    return (
        d_core,
        params["d_neutral_factor"] * d_core,
        params["d_adh_factor"] * d_core,
        params["d_reach_factor"] * d_core,
    )


def params_table() -> str:
    """Plain-text table of all parameters, for ``angio-sweep params``."""
    rows = [("name", "default", "unit", "range", "sampling", "source", "description")]
    for p in PARAMS.values():
        sampling = "-" if p.sample_range is None else f"{p.sample_range[0]:g}..{p.sample_range[1]:g}"
        rows.append((p.name, f"{p.default:g}", p.unit, p.range_text(), sampling, p.source, p.description))
    widths = [max(len(r[i]) for r in rows) for i in range(6)]
    lines = []
    for r in rows:
        lines.append("  ".join(c.ljust(w) for c, w in zip(r[:6], widths)) + "  " + r[6])
    lines.append("(sampling: the default range of a sampling design, [[sweep.ranges]] without bounds)")
    return "\n".join(lines)
