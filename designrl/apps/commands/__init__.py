"""One module per ``designrl`` command, each with ``run(overrides) -> exit code``.

``designrl.apps.cli`` imports a command's module only when that command runs, so that
``designrl simulate`` does not pay for importing Ray and MLflow, nor ``--help`` for torch.
"""
