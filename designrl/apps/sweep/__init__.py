"""Hydra multirun sweeps (``designrl train -m``): ``plan`` checks every job before the first
starts, ``runner`` runs the sweep as one MLflow parent run with a child run per job, and
``records`` holds what its processes share and the summary they leave."""
