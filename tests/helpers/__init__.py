"""Helpers shared by the tests (stand-in plants and models, reference implementations), not tests.

Importable as ``helpers.<module>``: pyproject's ``[tool.pytest.ini_options] pythonpath`` puts
tests/ on sys.path. Code that imports them by name in another process (CLI subprocesses,
``custom`` system factories such as ``helpers.standins:make_toy_arm``) needs tests/ on that
process's PYTHONPATH; Dask's spawned workers inherit sys.path.
"""
