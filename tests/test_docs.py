"""The README's Python blocks run as written, and every reference to the model and NLP
documentation points at a file of the repository."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text(encoding="utf-8")
PYTHON_BLOCKS = re.findall(r"^```python\n(.*?)^```", README, flags=re.S | re.M)


def test_readme_has_python_blocks():
    assert len(PYTHON_BLOCKS) >= 2


@pytest.mark.parametrize("index", range(len(PYTHON_BLOCKS)))
def test_readme_python_block_runs_as_written(index, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # blocks may write files (figures)
    code = compile(PYTHON_BLOCKS[index], f"README.md python block {index}", "exec")
    exec(code, {"__name__": f"readme_block_{index}"})


USER_MODELS_BLOCKS = re.findall(
    r"^```python\n(.*?)^```", (ROOT / "docs" / "user-models.md").read_text(), flags=re.S | re.M
)


@pytest.mark.parametrize("index", range(len(USER_MODELS_BLOCKS)))
def test_user_models_python_block_runs_as_written(index):
    pytest.importorskip("casadi")
    code = compile(USER_MODELS_BLOCKS[index], f"docs/user-models.md python block {index}", "exec")
    exec(code, {"__name__": f"user_models_block_{index}"})


SQP_DOC = (ROOT / "docs" / "sqp.md").read_text(encoding="utf-8")


def test_sqp_doc_python_block_runs_as_written():
    (block,) = re.findall(r"^```python\n(.*?)^```", SQP_DOC, flags=re.S | re.M)
    exec(compile(block, "docs/sqp.md python block", "exec"), {"__name__": "sqp_doc_block"})


def test_sqp_doc_sweep_spec_loads(tmp_path):
    from rusttraj.benchmark.spec import load_spec

    (block,) = re.findall(r"^```toml\n(.*?)^```", SQP_DOC, flags=re.S | re.M)
    path = tmp_path / "sweep.toml"
    path.write_text(block, encoding="utf-8")
    (experiment,) = load_spec(path).experiments
    assert experiment.options == {"sqp": {"globalization": "filter"}}
    assert experiment.nodes == tuple(range(10, 201, 10))


def _sources():
    for sub in ("python", "crates", "tests", "docs"):
        for path in (ROOT / sub).rglob("*"):
            wanted = path.suffix in {".py", ".rs", ".md", ".pyi", ".toml"}
            if wanted and "target" not in path.parts and path != Path(__file__).resolve():
                yield path
    yield ROOT / "README.md"


def test_every_model_doc_reference_points_into_docs():
    refs = set()
    for path in _sources():
        text = path.read_text(encoding="utf-8")
        for ref in re.findall(r"[\w./-]*(?:ballbot|quadrotor)\.md", text):
            assert ref in {"docs/ballbot.md", "docs/quadrotor.md"}, f"{path}: {ref}"
            refs.add(ref)
    assert refs == {"docs/ballbot.md", "docs/quadrotor.md"}
    for ref in refs:
        assert (ROOT / ref).is_file(), ref


def test_docs_sections_referred_to_exist():
    """References like `docs/ballbot.md 6.5` name a numbered section of that page."""
    headings = {
        name: set(re.findall(r"^#+ (\d+(?:\.\d+)?)\.? ", (ROOT / "docs" / name).read_text(), re.M))
        for name in ("ballbot.md", "quadrotor.md")
    }
    for path in _sources():
        text = path.read_text(encoding="utf-8")
        for name, section in re.findall(r"docs/(ballbot\.md|quadrotor\.md),? (\d+\.\d+)", text):
            assert section in headings[name], f"{path}: docs/{name} {section}"
