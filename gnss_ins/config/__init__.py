"""Every command's configuration: frozen dataclasses loaded from TOML.

``common`` holds the reader's and the rest detector's sections (every command reads a
recording) and the TOML machinery every section uses; ``calib``, ``baseline``, ``smoother``
and ``sim`` one module per estimator or tool. They live on the floor below everything that
reads them (the factors, the estimators, the reports), so no estimator imports another's
package for its settings.
"""
