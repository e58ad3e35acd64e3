"""Helpers used only by the tests, the docs and the notebooks, outside the library's core path."""
