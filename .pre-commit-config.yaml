# pre-commit hooks: pip install pre-commit && pre-commit install
# The same checks as CI (.ci/run): ruff (rules in pyproject.toml [tool.ruff]) and mypy.
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.17.7
    hooks:
      - id: ruff-check
  - repo: local
    hooks:
      - id: mypy
        name: mypy (pyproject.toml [tool.mypy])
        entry: python -m mypy
        language: system
        types: [python]
        pass_filenames: false
