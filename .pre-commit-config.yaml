# python -m pip install -e ".[test]" && pre-commit install: these run before each commit.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: ruff check --fix
        language: system
        types: [python]
      - id: ruff-format
        name: ruff format
        entry: ruff format
        language: system
        types: [python]
      - id: mypy
        name: mypy (src/)
        entry: mypy
        language: system
        pass_filenames: false
        types: [python]
      - id: lint-imports
        name: import-linter (the three floors)
        entry: lint-imports
        language: system
        pass_filenames: false
        types: [python]
