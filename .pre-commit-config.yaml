# pre-commit hooks: the lint and type check of .ci/run, with the tools of the project's .venv
# (`make venv` first; then `pip install pre-commit` where you like and `pre-commit install`).
# Local hooks: nothing is downloaded at commit time.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check (pyproject.toml [tool.ruff], complexity <= 15)
        entry: .venv/bin/ruff check --force-exclude
        language: system
        types: [python]
        files: ^(spinefem|geometry|forms|studies|tests)/
      - id: mypy
        name: mypy (installed package layout, .ci/typecheck)
        entry: .ci/typecheck
        language: system
        types: [python]
        files: ^(spinefem|geometry|forms)/
        pass_filenames: false
