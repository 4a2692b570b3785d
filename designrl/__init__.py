"""designrl: terrain-conditioned selection of modular mobile robot designs.

Packages, top layer first (imports go downward only; ``make lint`` checks it):
``apps`` (the command line, explorer, benchmarks), ``evaluate``, ``select``, ``rl``,
``sim``, ``runtime`` (Ray, MLflow, atomic files), ``config``, and ``errors``.

Imports are at module level, except four kept lazy: the command table of
``designrl.apps.cli`` (a command imports only what it runs), ``mlflow`` in
``designrl.runtime.tracking`` (about a second, paid only when tracking), matplotlib in
``designrl.evaluate.plots`` (paid only when plotting) and Playwright in
``designrl.apps.bench.browser`` (a development dependency, needed by ``bench explore`` only).
"""

__version__ = "0.1.0"
