# MLflow: SQLite store ./mlflow.db by default; set tracking_uri (or MLFLOW_TRACKING_URI)
# for a tracking server.
name: mlflow
tracking_uri: null
experiment_name: designrl
retry_s: 120.0
