"""The base of every schema model, and problems located below the model that raises them."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


def located(problems: list[tuple[str, str]]) -> ValueError:
    """A ValueError carrying several problems, each at a key path relative to the validated model.

    Pydantic gives a model validator's error the model's own location (e.g.
    ``grid``); ``format_validation_error`` reads the ``@path<TAB>message`` lines
    this encodes and reports each at its own key (e.g. ``grid.shape[0]``).
    """
    return ValueError("\n".join(f"@{path}\t{message}" for path, message in problems))


class StrictModel(BaseModel):
    """The base of every schema model: unknown keys, type coercions and non-finite numbers are errors.

    ``allow_inf_nan=False`` here is the one rule for every float of every model,
    in lists and nested lists too (NaN or inf as a setting is a typo or a
    ``--set`` gone wrong: a run would start, write its folder and blow up); a
    field where inf means something (``checks.q_max``: never) allows it itself.
    """

    model_config = ConfigDict(extra="forbid", strict=True, validate_default=True, allow_inf_nan=False)
