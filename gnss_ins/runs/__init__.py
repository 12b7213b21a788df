"""One function per command: from the files the user named to the files it writes.

Each reads its inputs, runs the library (estimators, evaluation, simulator), writes the
run folder (data, report, exports) and returns a result the CLI prints; the command modules
in :mod:`gnss_ins.commands` only parse arguments and call one of them. ``study`` and
``tune`` have packages of their own on this floor.
"""
