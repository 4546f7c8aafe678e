"""The documentation: its example experiment files validate, and no user-facing page narrates machines or sessions."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from angio_sweep import load_experiment

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
NARRATION = re.compile(r"load average|this machine|later session|measured here", re.I)


def user_pages() -> list[Path]:
    pages = [ROOT / "README.md", *DOCS.rglob("*.md"), *DOCS.rglob("*.rst")]
    return sorted(p for p in pages if "_build" not in p.parts)


def example_files() -> list[Path]:
    return sorted(p for p in DOCS.rglob("*.toml") if "_build" not in p.parts)


def test_there_are_pages_and_examples():
    assert len(user_pages()) > 10 and len(example_files()) >= 5


@pytest.mark.parametrize("page", user_pages(), ids=lambda p: str(p.relative_to(ROOT)))
def test_no_page_narrates_machines_or_sessions(page):
    hits = [
        f"{page.name}:{n}: {line.strip()}"
        for n, line in enumerate(page.read_text().splitlines(), 1)
        if NARRATION.search(line)
    ]
    assert not hits, "\n".join(hits)


def test_no_message_or_docstring_of_the_package_speaks_of_this_machine():
    """The computer a user runs on is not the one the text was written on (benchmarks' own figures aside)."""
    hits = [
        f"{path.relative_to(ROOT)}:{n}: {line.strip()}"
        for path in sorted((ROOT / "angio_sweep").rglob("*.py"))
        for n, line in enumerate(path.read_text().splitlines(), 1)
        if re.search(r"this machine|measured here|later session", line, re.I)
    ]
    assert not hits, "\n".join(hits)


@pytest.mark.parametrize("path", example_files(), ids=lambda p: p.name)
def test_every_example_experiment_file_validates(path):
    experiment = load_experiment(path)
    assert experiment.runs


def test_the_api_docstring_examples_run(monkeypatch):
    """The Examples sections of the public API (the long-running ones are marked +SKIP)."""
    import doctest

    import angio_sweep.api

    monkeypatch.chdir(ROOT)
    result = doctest.testmod(angio_sweep.api, optionflags=doctest.ELLIPSIS, verbose=False)
    assert result.attempted >= 4 and result.failed == 0


def test_the_generated_key_reference_lists_every_key():
    """The Sphinx extension's tables name every key of the run schema, every parameter and every study key."""
    pytest.importorskip("sphinx")
    import sys

    sys.path.insert(0, str(DOCS / "_ext"))
    try:
        import angio_reference as reference
    finally:
        sys.path.remove(str(DOCS / "_ext"))
    from angio_sweep import RunConfig
    from angio_sweep.model.params import PARAMS

    keys = "\n".join(reference.config_key_lines())
    for section, field in RunConfig.model_fields.items():
        for model in reference._models_of(field.annotation):
            for name in model.model_fields:
                assert f"``{section}.{name}``" in keys, f"{section}.{name}"
    table = "\n".join(reference.params_lines())
    assert all(f"``{name}``" in table for name in PARAMS)
    study = "\n".join(reference.study_key_lines())
    assert "``study.kind``" in study and "``study.method.stepper``" in study and "``study.reference.dt``" in study


def _generator():
    import importlib.util

    spec = importlib.util.spec_from_file_location("docs_generate", DOCS / "generate.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_included_suggest_output_is_what_the_command_prints_now(tmp_path):
    """docs/generated/suggest-tumour.txt is the output of its command on a fresh clone (the shipped tables)."""
    fresh = _generator().suggest(out=tmp_path)
    assert fresh.read_text() == (DOCS / "generated" / fresh.name).read_text(), "run: python docs/generate.py suggest"


def _schema_keys(prefix: str, model) -> list[tuple[str, object]]:
    """(key, field) of every key of a schema, walked into the models its fields hold (each kind of a union too)."""
    import typing

    from pydantic import BaseModel

    def models_in(annotation) -> list[type[BaseModel]]:
        if isinstance(annotation, type) and issubclass(annotation, BaseModel):
            return [annotation]
        return [m for arg in typing.get_args(annotation) for m in models_in(arg)]

    out = []
    for name, field in model.model_fields.items():
        key = f"{prefix}.{name}" if prefix else name
        inner = models_in(field.annotation)
        if inner:
            out += [kv for m in inner for kv in _schema_keys(key, m)]
        else:
            out.append((key, field))
    return out


def test_every_experiment_file_key_has_a_description_in_the_schema():
    """The key reference is generated from the schema's Field(description=...): no key without one."""
    from angio_sweep import RunConfig
    from angio_sweep.config.study import StudySection

    keys = _schema_keys("", RunConfig) + _schema_keys("study", StudySection)
    assert len(keys) > 100
    missing = sorted({key for key, field in keys if not (field.description or "").strip()})
    assert not missing, f"keys without Field(description=...): {missing}"


def test_the_included_total_error_tables_are_what_the_shipped_tables_give(tmp_path):
    fresh = _generator().total_error(out=tmp_path)
    assert fresh.read_text() == (DOCS / "generated" / fresh.name).read_text(), (
        "run: python docs/generate.py total-error"
    )


def test_every_generated_file_is_included_beside_the_command_that_writes_it():
    """A measurement on a page is a file of docs/generated/ that the page includes, naming its generator."""
    generated = sorted(p for p in (DOCS / "generated").iterdir() if p.suffix in (".md", ".txt"))
    targets = _generator().TARGETS
    assert generated
    for path in generated:
        pages = [p for p in user_pages() if f"/generated/{path.name}" in p.read_text()]
        assert pages, f"{path.name}: no page includes it"
        for page in pages:
            text = page.read_text()
            assert re.search(r"python docs/generate\.py( [\w-]+)*", text), f"{page.name}: includes {path.name} unnamed"
        assert any(name in path.name for name in targets) or path.stem in {t.replace("-", "_") for t in targets}
