"""An experiment: a checked experiment file turned into a planned sweep of RunConfigs.

``load_experiment(path)`` reads and checks the file (``config.experiment_file``),
merges it into its scene's defaults (``config.scenes``) and expands its design:
the axes of ``[sweep]`` (``plan``) or a sampling design (``designs``), the
methods of a ``[study]`` (``study``) or the first probes of an ``[explore]``
search (``explore``). Everything is checked before anything runs; running is
the runner's business (``runner``); loading never writes anything.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass
from pathlib import Path

from ..config.errors import ConfigError
from ..config.experiment_file import SECTIONS, document_problems, read_toml
from ..config.messages import format_validation_error
from ..config.overrides import blame, overridden, override_arg, override_pairs
from ..config.resources import memory_problems
from ..config.scenes import merge_overrides, scene_defaults
from ..config.schema import CONFIG_SECTIONS, RunConfig
from .designs import expand_design, parse_design
from .explore import Explorer, Search, check_probes, parse_explore
from .invocation import folder_name
from .multirun import add_axes, blame_axes, parse_sweeps
from .plan import Sweep, expand, points_sweep, sweep_axes
from .study import Study, study_from_section

RESULTS_ROOT = Path("results")


@dataclass(frozen=True)
class Experiment:
    """A validated experiment file: its text (kept for provenance) and the sweep it expands to.

    A file without ``[sweep]`` is a sweep with no axes and one run; a file with
    ``[study]`` is a sweep of the study's points, and ``study`` says how to
    analyse it.
    """

    path: Path
    text: str
    name: str
    description: str
    scene: str
    sweep: Sweep
    study: Study | None = None
    explore: Search | None = None  # an adaptive search (sweep.explore); its sweep holds the first probes
    overrides: tuple = ()  # (key, value) pairs of --set, applied to the file's document (config.overrides)
    trackers: tuple = ()  # py-pde trackers of every run ([trackers]: simulation.pypde_trackers), not in the run ids
    sweeps: tuple = ()  # --sweep axes added on the command line (multirun.CommandLineAxis)

    @property
    def runs(self) -> list[RunConfig]:
        return [run.config for run in self.sweep.runs]

    def output_dir(self, out_dir=None) -> Path:
        """``out_dir`` if given, else results/<name>/ under the current directory for the file as written, and
        results/<name>+<overrides>/ for an invocation with --set or --sweep (``invocation.folder_name``)."""
        if out_dir is not None:
            return Path(out_dir)
        return RESULTS_ROOT / folder_name(self.name, self.overrides, self.sweeps)


def _base(header: dict, document: dict) -> dict:
    """Every run's starting point: the scene's defaults with the file's sections merged in."""
    overrides = {key: document[key] for key in CONFIG_SECTIONS if key in document}
    overrides["name"] = header["name"]
    if "seed" in header:
        overrides["seed"] = header["seed"]
    if "study" in document:  # a study sets these per run (its placement check says so if the file does)
        overrides.pop("stepper", None)
        for section, key in (("grid", "shape"), ("time", "dt")):
            if isinstance(overrides.get(section), dict):
                overrides[section] = {k: v for k, v in overrides[section].items() if k != key}
    return merge_overrides(scene_defaults(header["scene"]), overrides)


def _sweep(header: dict, document: dict, source: str, problems: list[str]) -> Sweep:
    """The runs of the file: each sweep point merged into the base; ConfigError with ``problems`` (those found
    before) and every problem of the sweep and of its runs, in one round."""
    problems = list(problems)
    for problem in _masked_problems(header, document):
        problems.append(problem)
    section = document.get("sweep")
    sweep = None
    try:
        if isinstance(section, dict) and "design" in section:  # a sampling design (sweep.designs)
            sweep, record = expand_design(_base(header, document), parse_design(section, header.get("seed", 0)))
            sweep = dataclasses.replace(sweep, design=record)
        else:
            axes, axis_problems = sweep_axes(section, header.get("seed", 0)) if "sweep" in document else ((), [])
            problems += axis_problems
            try:
                sweep = expand(_base(header, document), axes)
            except ConfigError as err:  # with axes left out, two points may coincide: not a problem of the file
                problems += [p for p in err.problems if not (axis_problems and "duplicate runs" in p)]
    except ConfigError as err:
        problems += err.problems
    if problems or sweep is None:
        raise ConfigError(list(dict.fromkeys(problems)), source)
    return sweep


def _masked_problems(header: dict, document: dict) -> list[str]:
    """Bad values the file sets at keys its sweep varies: every run replaces them, so only the base shows them."""
    owners = [(key, by) for key, by, _ in _swept(document) if _sets(document, key)]
    if not owners:
        return []
    try:
        RunConfig.model_validate(_base(header, document))
        return []
    except Exception as err:  # noqa: BLE001 - ValidationError, or junk a merge cannot take (the sweep reports it)
        messages = format_validation_error(err) if hasattr(err, "errors") else []
    masked = []
    for message in messages:
        for key, by in owners:
            if message.startswith((f"'{key}'", f"'{key}.")):
                masked.append(
                    f"{message}: the file's own value, {by}, which replaces it in every run; fix it or remove it"
                )
                break
    return masked


def _sets(document: dict, key: str) -> bool:
    """Whether the file itself sets ``key`` (a dotted path), not the scene's defaults."""
    table = document
    for part in key.split("."):
        if not isinstance(table, dict) or part not in table:
            return False
        table = table[part]
    return True


def experiment_from_document(document: dict, path, text: str = "") -> Experiment:
    """Validate a parsed TOML document into an Experiment; ConfigError (naming ``path``) otherwise.

    Separate from reading so that property tests can feed it arbitrary documents.
    """
    path = Path(path)
    source = str(path)
    document, problems = document_problems(document, source)  # then the rest, checked in the same round
    header = document["experiment"]
    common = {
        "path": path,
        "text": text,
        "name": header["name"],
        "description": header.get("description", ""),
        "scene": header["scene"],
    }
    if "trackers" in document:
        from ..simulation.pypde_trackers import parse_trackers  # imports py-pde: only for files that name trackers

        common["trackers"], tracker_problems = parse_trackers(document["trackers"])
        problems += tracker_problems
    designs = [s for s in ("sweep", "study", "explore") if s in document]
    if len(designs) > 1:
        problems.append(
            f"sections {' and '.join(f'[{s}]' for s in designs)}: a file has one design: a sweep, a "
            f"study or a search; put the others in files of their own"
        )
        raise ConfigError(problems, source)
    if "study" in document:
        study = _checked(problems, source, _study, document, header, path, text)
        return Experiment(**common, sweep=study.sweep(), study=study)
    if "explore" in document:
        search = _checked(problems, source, _search, document, header)
        first = Explorer(None, search, None, None, None)
        for i in range(len(search.over_values)):
            for value in search.bracket:
                for rep in range(search.replicates):
                    first._point(i, search.to_scale(value), rep)
        return Experiment(**common, sweep=points_sweep("probe", first.points), explore=search)
    return Experiment(**common, sweep=_sweep(header, document, source, problems))


def _study(document: dict, header: dict, path: Path, text: str) -> Study:
    return study_from_section(document, _base(header, document), header, path, text)


def _search(document: dict, header: dict) -> Search:
    search = parse_explore(document["explore"], _base(header, document), header.get("seed", 0))
    check_probes(search)
    return search


def _checked(problems: list[str], source: str, make, document: dict, header: dict, *args):
    """``make(document, ...)``; ConfigError with ``problems`` (found before) and its own, if there are any.

    When ``make`` (a study, a search) stops at its own section, the values the file sets elsewhere are
    checked too (``_base_problems``), so that they are not left for another round.
    """
    try:
        value = make(document, header, *args)
    except ConfigError as err:
        found = problems + err.problems
        found += [p for p in _base_problems(header, document) if not any(q.startswith(p.split(":")[0]) for q in found)]
        raise ConfigError(list(dict.fromkeys(found)), source) from None
    if problems:
        raise ConfigError(problems + _base_problems(header, document), source)
    return value


def _base_problems(header: dict, document: dict) -> list[str]:
    """The problems of the values the file sets outside its design (the base every run starts from)."""
    try:
        RunConfig.model_validate(_base(header, document))
    except Exception as err:  # noqa: BLE001 - ValidationError, or junk a merge cannot take (reported elsewhere)
        return format_validation_error(err) if hasattr(err, "errors") else []
    return []


def _swept(document: dict) -> list[tuple[str, str, str]]:
    """(key, what sets it, the --set that changes that) for each key the file's [sweep] varies; malformed entries are the sweep parser's to report."""
    out = _searched(document.get("explore"))
    section = document.get("sweep")
    if not isinstance(section, dict):
        return out
    ranges = section.get("ranges") if "design" in section else None
    for i, entry in enumerate(ranges if isinstance(ranges, list) else []):
        if isinstance(entry, dict) and isinstance(entry.get("key"), str):
            by = f"sampled by the sweep's {section['design']} design (sweep.ranges[{i}])"
            out.append((entry["key"], by, f"--set sweep.ranges[{i}].bounds=[LOW, HIGH]"))
    axes = section.get("axes") if "design" not in section else None
    for i, axis in enumerate(axes if isinstance(axes, list) else []):
        if not isinstance(axis, dict):
            continue
        keys = [axis["key"]] if isinstance(axis.get("key"), str) else axis.get("keys")
        points = axis.get("labels", axis.get("values"))
        shown = ", ".join(map(str, points)) if isinstance(points, list) else "?"
        shown = shown if len(shown) <= 60 else shown[:56] + " ..."
        zipped = "zipped axis" if not isinstance(axis.get("key"), str) else "axis"
        for key in keys if isinstance(keys, list) else []:
            if isinstance(key, str):
                by = f"swept by {zipped} '{axis.get('name', i)}' (sweep.axes[{i}]: {shown})"
                labels = f" --set sweep.axes[{i}].labels=[...]" if "labels" in axis else ""
                out.append((key, by, f"--set sweep.axes[{i}].values=[...]{labels}"))
    return out


def _axis_aliases(document: dict, pairs) -> dict[str, tuple[str, ...]]:
    """{override key: the keys whose values it gives}: ``sweep.axes[i]...`` gives that axis's keys in every run."""
    section = document.get("sweep")
    axes = section.get("axes") if isinstance(section, dict) else None
    out = {}
    for key, _ in pairs:
        match = re.match(r"sweep\.axes\[(\d+)\]", key)
        if match and isinstance(axes, list) and int(match.group(1)) < len(axes):
            axis = axes[int(match.group(1))]
            keys = [axis.get("key")] if isinstance(axis, dict) and "key" in axis else (axis or {}).get("keys", [])
            out[key] = tuple(k for k in keys if isinstance(k, str)) if isinstance(keys, list) else ()
    return out


def _searched(section) -> list[tuple[str, str, str]]:
    """(key, what sets it, the --set that changes that) for the keys an [explore] search sets per probe."""
    if not isinstance(section, dict):
        return []
    out = []
    if isinstance(section.get("key"), str):
        bracket = section.get("bracket")
        shown = f", bracket {bracket}" if isinstance(bracket, list) else ""
        out.append((section["key"], f"searched by [explore] (explore.key{shown})", "--set explore.bracket=[LOW, HIGH]"))
    over = section.get("over")
    for i, entry in enumerate(over if isinstance(over, list) else []):
        if isinstance(entry, dict) and isinstance(entry.get("key"), str):
            values = entry.get("values")
            shown = ", ".join(map(str, values)) if isinstance(values, list) else "?"
            out.append(
                (
                    entry["key"],
                    f"set per search by [explore] (explore.over[{i}]: {shown})",
                    f"--set 'explore.over[{i}].values=[...]'",
                )
            )
    return out


def _swept_override_problems(document: dict, pairs, path: Path) -> list[str]:
    """An override of a key the sweep varies would be overwritten by every point: refuse it, naming the axis."""
    problems = []
    for key, value in pairs:
        for swept, by, change in _swept(document):
            if key == swept or key.startswith(swept + ".") or swept.startswith(key + "."):
                part = "" if key == swept else f" (part of '{min(key, swept, key=len)}')"
                problems.append(
                    f"{override_arg(key, value)}: '{key}'{part} is {by}, which replaces it in every run; "
                    f"to run other values, use {change} or edit {path.name}"
                )
    return problems


def load_experiment(path, overrides=(), sweeps=()) -> Experiment:
    """Read and fully validate an experiment file (nothing runs, nothing is written).

    ``overrides``: ``["params.mu=100", ...]`` or (key, value) pairs, applied to the
    document before validation (``config.overrides``); problems they cause name them.
    ``sweeps``: ``["params.mu=1,10,100", ...]``, axes added to the file's sweep
    (``multirun``), validated with the file's own; problems they cause name them.
    Also refuses runs that need more memory than is available (``resources``):
    a check of where the file is loaded, so not part of ``experiment_from_document``,
    which also reads back the experiments of results made elsewhere.
    """
    path = Path(path)
    text, document = read_toml(path, "experiment")
    pairs: tuple = ()
    command_line: list[str] = []  # problems of --set and --sweep themselves, reported with the file's
    if overrides:
        if all(isinstance(o, str) for o in overrides):
            parsed, command_line = override_pairs(overrides)
            pairs = tuple(parsed)
        else:
            pairs = tuple(overrides)
        document, problems = overridden(document, pairs, SECTIONS)
        command_line += problems + _swept_override_problems(document, pairs, path)
    axes: list = []
    n_file = 0
    if sweeps:
        axes, problems = parse_sweeps(sweeps)
        command_line += problems
        if axes:
            document, axes, n_file, problems = add_axes(document, axes, _swept(document), pairs, path.name)
            command_line += problems
    try:
        experiment = experiment_from_document(document, path, text)
    except ConfigError as err:
        err = blame(err, pairs, _axis_aliases(document, pairs)) if pairs else err
        err = blame_axes(err, axes, n_file) if axes else err
        raise ConfigError(command_line + err.problems, err.source) from None
    if command_line:
        raise ConfigError(command_line, "command line")
    if problems := memory_problems(run.config for run in experiment.sweep.unique_runs):
        raise ConfigError(problems, str(path))
    return dataclasses.replace(experiment, overrides=pairs, sweeps=tuple(axes)) if pairs or axes else experiment
