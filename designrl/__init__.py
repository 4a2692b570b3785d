"""designrl: terrain-conditioned selection of modular mobile robot designs.

Packages, top layer first (imports go downward only; ``make lint`` checks it):
``apps`` (the command line, explorer, benchmarks), ``evaluate``, ``select``, ``rl``,
``sim``, ``runtime`` (Ray, MLflow, atomic files), ``config``, and ``errors``.

Imports are at module level, except three kept lazy for start-up time: the command table
of ``designrl.apps.cli`` (a command imports only what it runs), ``mlflow`` in
``designrl.runtime.tracking`` (about a second, paid only when tracking) and matplotlib in
``designrl.evaluate.plots`` (paid only when plotting).
"""

__version__ = "0.1.0"
