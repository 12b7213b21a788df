"""Every report: figures (matplotlib, Agg canvas) and the self-contained HTML pages.

One module per result kind (``baseline``, ``smoother``, ``comparison`` of the two, ``allan``
and ``inertial`` for the noise, ``study``, ``tune``, ``reading`` for the reader's counts) over
shared ``figures``, ``html`` and ``settings``. It draws results the estimators computed and
never estimates; the only package that imports matplotlib.
"""
