"""Shared set-up of the rod tests: makes the PyElastica reference helper importable
(pytest runs with --import-mode=importlib, which does not put test folders on sys.path)."""
import os
import sys

sys.path.insert(0, os.path.dirname(__file__))
