"""The tests. Imported before any test module: importing :mod:`gnss_ins` here first makes
the numeric libraries single-threaded before numpy loads (``gnss_ins/__init__.py``), in
every pytest-xdist worker too."""

import gnss_ins  # noqa: F401
