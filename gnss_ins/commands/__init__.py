"""One module per ``gnss-ins`` command: each has ``add_parser(sub)`` and its ``run(args)``.

The top-level parser (:mod:`gnss_ins.cli`) collects them in workflow order; the options that
several commands share live in :mod:`gnss_ins.commands.options`, which imports nothing from
the commands, so no import runs back up. The driver commands (``record``, ``replay``) live in
:mod:`drivers.cli`, the only place that imports pyserial.
"""
