"""Figures (matplotlib, Agg canvas) and the self-contained HTML page. The only package
that imports matplotlib."""
