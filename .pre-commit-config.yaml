# The quality tier's checks before each commit: `pre-commit install` once (pip install pre-commit).
# Local hooks run the tools of the project's virtual environment (pip install -e '.[test]'), the
# same versions as `pytest -m quality` and CI; nothing is downloaded. docs/testing.md, "quality".
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: .venv/bin/ruff check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: ruff-format
        name: ruff format --check
        entry: .venv/bin/ruff format --check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: mypy
        name: mypy (the package, as pyproject.toml's [tool.mypy] files)
        entry: .venv/bin/python -m mypy
        language: system
        pass_filenames: false
        files: ^cascadesweep/.*\.py$
