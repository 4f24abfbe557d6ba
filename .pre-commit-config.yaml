# Hooks run by `pre-commit run` (install once with `pre-commit install`). Configuration lives
# in pyproject.toml ([tool.ruff]) and .clang-format; the versions match the tools CI uses.
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.17.8
    hooks:
      - id: ruff
        args: [--fix]
      - id: ruff-format
  - repo: https://github.com/pre-commit/mirrors-clang-format
    rev: v14.0.6
    hooks:
      - id: clang-format
        types_or: [c++]
        files: ^(cpp|bindings)/
