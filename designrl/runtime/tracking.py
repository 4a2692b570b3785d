"""The MLflow layer: the only module that imports mlflow.

``import mlflow`` costs about a second, so it is imported inside the functions that use it
(see ``designrl/__init__.py``): processes that never track (rollout actors, ``simulate``,
``select`` with a checkpoint file) do not pay for it.

Metrics are buffered and written in batches when the trainer checkpoints, so a run resumed
from its last checkpoint continues at the next step with no step logged twice; the buffer is
written again at the end (or on failure, before the run is marked FAILED).

A tracking server that goes away in the middle of a run does not stop training: whatever
it does not take stays buffered, goes into every checkpoint, and is written when the server
is back. The end of the run waits ``logger.retry_s`` for it, then stops with a
``ServiceError`` naming the checkpoint that holds the rest. Nothing is dropped.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch

from designrl.config.schema import LoggerConfig
from designrl.errors import ServiceError, UsageError, first_line

MAX_BATCH = 1000


class Tracker(Protocol):
    """What the trainer needs from experiment tracking."""

    run_id: str | None

    def log_metrics(self, metrics: Mapping[str, float], step: int) -> None: ...

    def flush(self) -> bool: ...

    def unlogged_metrics(self) -> list[list[Any]]: ...

    def restore_metrics(self, rows: list[list[Any]]) -> None: ...

    def log_artifact(self, path: Path, artifact_path: str | None = None) -> bool: ...

    def log_text(self, text: str, artifact_file: str) -> None: ...

    def set_tags(self, tags: Mapping[str, str]) -> None: ...

    def wait_for_store(self, what: str, checkpoint: Path | None = None) -> None: ...

    def log_model(self, model: Any, signature: Any) -> None: ...

    def finish(self, status: str, wait: bool = True) -> None: ...


class NullTracker:
    """Tracking switched off (``logger=none``): everything is accepted and dropped."""

    run_id: str | None = None

    def log_metrics(self, metrics: Mapping[str, float], step: int) -> None:
        pass

    def flush(self) -> bool:
        return True

    def unlogged_metrics(self) -> list[list[Any]]:
        return []

    def restore_metrics(self, rows: list[list[Any]]) -> None:
        pass

    def log_artifact(self, path: Path, artifact_path: str | None = None) -> bool:
        return True

    def log_text(self, text: str, artifact_file: str) -> None:
        pass

    def set_tags(self, tags: Mapping[str, str]) -> None:
        pass

    def wait_for_store(self, what: str, checkpoint: Path | None = None) -> None:
        pass

    def log_model(self, model: Any, signature: Any) -> None:
        pass

    def finish(self, status: str, wait: bool = True) -> None:
        pass


def default_tracking_uri(config: LoggerConfig) -> str:
    """``logger.tracking_uri``, else ``MLFLOW_TRACKING_URI``, else ./mlflow.db as an absolute
    SQLite URI (absolute so a later ``chdir`` cannot split one store into two)."""
    if config.tracking_uri:
        return config.tracking_uri
    if os.environ.get("MLFLOW_TRACKING_URI"):
        return os.environ["MLFLOW_TRACKING_URI"]
    return f"sqlite:///{Path.cwd().resolve() / 'mlflow.db'}"


def flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, str]:
    """Nested config -> dotted keys with string values (MLflow does not flatten)."""
    flat: dict[str, str] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(flatten(value, f"{name}."))
        else:
            flat[name] = json.dumps(value) if isinstance(value, list | tuple) else str(value)
    return flat


def git_commit() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        )
        return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"


class MlflowTracker:
    """One MLflow run: params, tags, buffered metrics, artifacts and the final model."""

    def __init__(self, client: Any, run_id: str, uri: str = "", retry_s: float = 120.0) -> None:
        self._client = client
        self.run_id: str | None = run_id
        self._buffer: list[Any] = []
        self._uri = uri
        self._retry_s = retry_s
        self._away = False
        self._nonfinite: set[str] = set()

    @classmethod
    def start(
        cls,
        config: LoggerConfig,
        run_name: str,
        params: Mapping[str, str],
        tags: Mapping[str, str],
        resume_run_id: str | None = None,
    ) -> MlflowTracker:
        """Create (or reopen, when resuming) a run; fails clearly if the store is unreachable."""
        import mlflow
        from mlflow.exceptions import MlflowException
        from mlflow.tracking import MlflowClient

        uri = default_tracking_uri(config)
        if uri.startswith(("http://", "https://")):
            # MLflow's default retries take minutes to give up on a server that is not there.
            os.environ.setdefault("MLFLOW_HTTP_REQUEST_MAX_RETRIES", "2")
            os.environ.setdefault("MLFLOW_HTTP_REQUEST_TIMEOUT", "10")
        mlflow.set_tracking_uri(uri)
        client = MlflowClient(tracking_uri=uri)
        try:
            if resume_run_id:
                run = client.get_run(resume_run_id)
                client.update_run(resume_run_id, status="RUNNING")
                return cls(client, run.info.run_id, uri, config.retry_s)
            experiment = client.get_experiment_by_name(config.experiment_name)
            experiment_id = (
                experiment.experiment_id
                if experiment is not None
                else client.create_experiment(config.experiment_name)
            )
            run = client.create_run(experiment_id, run_name=run_name, tags=dict(tags))
        except MlflowException as error:
            text = str(error)
            if "Failed to establish a new connection" in text or "Max retries" in text:
                raise UsageError(
                    f"MLflow tracking at {uri} is unreachable (connection refused); start the "
                    "server or set logger.tracking_uri"
                ) from None
            raise UsageError(f"MLflow tracking at {uri} refused: {text.splitlines()[0]}") from None
        except Exception as error:  # connection errors surface as many types
            raise UsageError(f"MLflow tracking at {uri} is unreachable: {error}") from None
        tracker = cls(client, run.info.run_id, uri, config.retry_s)
        try:
            tracker._log_params(params)
        except Exception:
            tracker.finish("FAILED", wait=False)  # never leave a half-started run RUNNING
            raise
        return tracker

    def _log_params(self, params: Mapping[str, str]) -> None:
        from mlflow.entities import Param

        items = [Param(k, v[:6000]) for k, v in sorted(params.items())]
        for start in range(0, len(items), 100):
            self._client.log_batch(self.run_id, params=items[start : start + 100])

    def log_metrics(self, metrics: Mapping[str, float], step: int) -> None:
        """Buffer metrics; a NaN or infinity is never sent (it would poison every chart and
        comparison): it is reported on stderr, once per metric name, instead."""
        from mlflow.entities import Metric

        now = int(time.time() * 1000)
        for key, value in metrics.items():
            value = float(value)
            if math.isfinite(value):
                self._buffer.append(Metric(key, value, now, step))
            elif key not in self._nonfinite:
                self._nonfinite.add(key)
                print(
                    f"designrl: warning: metric {key} is {value} at step {step}; not logged "
                    "(reported once per metric)",
                    file=sys.stderr,
                    flush=True,
                )

    def _went_away(self, error: Exception) -> None:
        if not self._away:
            self._away = True
            reason = first_line(error)[:200]
            print(
                f"designrl: warning: MLflow at {self._uri} is not answering ({reason}); "
                f"training goes on, {len(self._buffer)} metrics are kept and retried at "
                "every checkpoint",
                file=sys.stderr,
                flush=True,
            )

    def _came_back(self) -> None:
        if self._away:
            self._away = False
            print(f"designrl: MLflow at {self._uri} is back", file=sys.stderr, flush=True)

    def flush(self) -> bool:
        """Write buffered metrics. False if the store did not take them all: the rest stay
        buffered (and go into the next checkpoint) for the next try."""
        while self._buffer:
            chunk = self._buffer[:MAX_BATCH]
            try:
                self._client.log_batch(self.run_id, metrics=chunk)
            except Exception as error:  # connection errors surface as many types
                self._went_away(error)
                return False
            del self._buffer[: len(chunk)]
        self._came_back()
        return True

    def unlogged_metrics(self) -> list[list[Any]]:
        """The buffer as plain rows, for the checkpoint: [key, value, timestamp, step]."""
        return [[m.key, m.value, m.timestamp, m.step] for m in self._buffer]

    def restore_metrics(self, rows: list[list[Any]]) -> None:
        """Put a checkpoint's unlogged metrics back in the buffer, less those the store
        already has (a process killed after its checkpoint but before or while writing
        them; see ``Trainer.save``). A store that does not answer now keeps them all."""
        from mlflow.entities import Metric

        restored = [Metric(str(k), float(v), int(t), int(s)) for k, v, t, s in rows]
        try:
            logged = {
                (key, m.step)
                for key in {m.key for m in restored}
                for m in self._client.get_metric_history(self.run_id, key)
            }
        except Exception as error:  # connection errors surface as many types
            self._went_away(error)
            logged = set()
        self._buffer[:0] = [m for m in restored if (m.key, m.step) not in logged]

    def log_artifact(self, path: Path, artifact_path: str | None = None) -> bool:
        try:
            self._client.log_artifact(self.run_id, str(path), artifact_path)
        except Exception as error:  # the next checkpoint uploads a newer file anyway
            self._went_away(error)
            return False
        return True

    def wait_for_store(self, what: str, checkpoint: Path | None = None) -> None:
        """Retry the buffer for up to ``logger.retry_s``, then stop with what was kept."""
        deadline = time.monotonic() + self._retry_s
        while not self.flush():
            if time.monotonic() > deadline:
                kept = f"; the checkpoint {checkpoint} holds them" if checkpoint else ""
                raise ServiceError(
                    f"MLflow at {self._uri} stayed away for {self._retry_s:.0f} s (logger."
                    f"retry_s) while {what}: {len(self._buffer)} metrics not logged{kept}; "
                    f"run `designrl train resume={checkpoint or self.run_id}` when it is back"
                )
            time.sleep(min(5.0, max(0.0, deadline - time.monotonic())))

    def log_text(self, text: str, artifact_file: str) -> None:
        self._client.log_text(self.run_id, text, artifact_file)

    def set_tags(self, tags: Mapping[str, str]) -> None:
        from mlflow.entities import RunTag

        self._client.log_batch(self.run_id, tags=[RunTag(k, v) for k, v in tags.items()])

    def log_model(self, model: Any, signature: Any) -> None:
        """The Q-network as an MLflow model (a traced torch.export graph, no pickle)."""
        import mlflow
        import mlflow.pytorch

        # A batch of two: torch.export would fix a batch dimension of 1 into the graph.
        example = tuple(
            np.zeros((2, *spec.shape[1:]), dtype=np.float32) for spec in signature.inputs.inputs
        )
        with mlflow.start_run(run_id=self.run_id):
            mlflow.pytorch.log_model(
                model,
                name="q_network",
                signature=signature,
                input_example=example,
                pip_requirements=[f"torch=={torch.__version__.split('+')[0]}"],
            )

    def finish(self, status: str, wait: bool = True) -> None:
        """Write what is buffered (waiting up to ``logger.retry_s`` for a server that went
        away, unless ``wait`` is False), then close the run."""
        if wait:
            self.wait_for_store(f"closing the run as {status}")
        else:
            self.flush()
        deadline = time.monotonic() + (self._retry_s if wait else 0.0)
        while True:
            try:
                self._client.set_terminated(self.run_id, status=status)
                return
            except Exception as error:
                if time.monotonic() >= deadline:
                    reason = first_line(error)[:200]
                    raise ServiceError(
                        f"MLflow at {self._uri} did not take the end of run {self.run_id} "
                        f"as {status} ({reason}); {len(self._buffer)} metrics not logged"
                    ) from None
                time.sleep(min(5.0, max(0.0, deadline - time.monotonic())))


def q_network_signature(grid_shape: tuple[int, int], state_size: int, n_actions: int) -> Any:
    """Tensor signature of the Q-network: terrain grid and design state in, Q-values out."""
    from mlflow.models import ModelSignature
    from mlflow.types import Schema, TensorSpec

    return ModelSignature(
        inputs=Schema(
            [
                TensorSpec(np.dtype(np.float32), (-1, *grid_shape), "terrain"),
                TensorSpec(np.dtype(np.float32), (-1, state_size), "state"),
            ]
        ),
        outputs=Schema([TensorSpec(np.dtype(np.float32), (-1, n_actions), "q_values")]),
    )


def existing_store(config: LoggerConfig, key: str, value: str) -> str:
    """The tracking URI to look ``value`` (a run id or model URI) up in. A SQLite store that
    does not exist is refused instead of opened: opening it would create an empty one, and
    a refused command must leave nothing behind."""
    uri = default_tracking_uri(config)
    if uri.startswith("sqlite:///") and not Path(uri.removeprefix("sqlite:///")).is_file():
        raise UsageError(
            f"{key}={value!r}: not a checkpoint file, and there is no MLflow store at {uri} "
            "to look it up in (set logger.tracking_uri or MLFLOW_TRACKING_URI)"
        )
    return uri


def _quiet_downloads() -> None:
    """No MLflow progress bar for an artifact read as input: a checkpoint downloads in a
    moment, and its bar on stderr would turn a one-line refusal into several lines (a user
    may still turn it on with the variable)."""
    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")


def download_checkpoint(
    config: LoggerConfig, run_id: str, destination: Path, key: str = "resume"
) -> Path:
    """The latest checkpoint artifact of an MLflow run; ``key`` is the setting that named
    the run, for the message when it has none."""
    from mlflow.exceptions import MlflowException
    from mlflow.tracking import MlflowClient

    _quiet_downloads()
    client = MlflowClient(tracking_uri=existing_store(config, key, run_id))
    try:
        client.get_run(run_id)
        local = client.download_artifacts(run_id, "checkpoints/checkpoint.pt", str(destination))
    except MlflowException as error:
        raise UsageError(
            f"{key}={run_id!r}: no checkpoint in that MLflow run ({first_line(error)})"
        ) from None
    return Path(local)


@dataclass(frozen=True)
class LoggedModel:
    """A Q-network logged by ``designrl train``: its weights, the training run's resolved
    config (read from the run's ``config.yaml`` with a safe YAML loader) and the run id."""

    state_dict: dict[str, Any]
    config: dict[str, Any]
    run_id: str


def load_logged_model(uri: str, config: LoggerConfig) -> LoggedModel:
    """An MLflow model URI (``models:/<id>`` or ``models:/<name>/<version>``)."""
    import mlflow
    import mlflow.pytorch
    import yaml
    from mlflow.exceptions import MlflowException

    _quiet_downloads()
    mlflow.set_tracking_uri(existing_store(config, "checkpoint", uri))
    try:
        info = mlflow.models.get_model_info(uri)
        model = mlflow.pytorch.load_model(uri)
        with tempfile.TemporaryDirectory(prefix="designrl-model-") as folder:
            local = mlflow.artifacts.download_artifacts(
                run_id=info.run_id, artifact_path="config.yaml", dst_path=folder
            )
            recorded = yaml.safe_load(Path(local).read_text())
    except MlflowException as error:
        raise UsageError(f"checkpoint={uri!r}: {str(error).splitlines()[0]}") from None
    return LoggedModel(dict(model.state_dict()), dict(recorded), str(info.run_id))


def training_history(
    config: LoggerConfig, run_id: str, keys: tuple[str, ...]
) -> dict[str, list[tuple[int, float]]]:
    """Metric histories of a run; empty when the run lives in another store."""
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=default_tracking_uri(config))
    history = {}
    for key in keys:
        try:
            history[key] = [(m.step, m.value) for m in client.get_metric_history(run_id, key)]
        except Exception:  # the training run lives in another store: no curves
            return {}
    return history


def run_git_commit(config: LoggerConfig, run_id: str) -> str:
    """The ``git_commit`` tag of a run, or ``unknown`` when the store does not have it."""
    from mlflow.tracking import MlflowClient

    try:
        run = MlflowClient(existing_store(config, "run", run_id)).get_run(run_id)
        return str(run.data.tags.get("git_commit", "unknown"))
    except Exception:  # the training store is elsewhere: the commit stays unknown
        return "unknown"
