"""Folders the tests use, independent of how deep a test file sits (tests/<package>/test_x.py)."""
from pathlib import Path

TESTS = Path(__file__).resolve().parent     # tests/: the C test models, sweep data, helper modules
ROOT = TESTS.parent                         # the repository: scenarios/, README.md, docs/
