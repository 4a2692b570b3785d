"""``designrl <command> --help`` and ``--cfg job`` for every command, in process."""

from __future__ import annotations

import pytest
import yaml

from designrl.apps.cli import main
from designrl.apps.help import BENCHMARK_HELP, COMMANDS
from designrl.config.docs import walk
from designrl.config.schema import AppConfig


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_help_names_every_key_with_type_default_and_doc(
    command: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main([command, "--help"]) == 0
    out = capsys.readouterr().out
    spec = COMMANDS[command]
    assert out.startswith(f"usage: designrl {command}")
    assert spec.purpose.split()[0] in out
    docs = {d.key: d for d in walk(AppConfig)}
    for key in spec.keys:
        doc = docs[key]
        assert f"  {key}: {doc.type} = " in out, key
        assert doc.doc.split()[0] in out
    for section in spec.sections:
        some_key = next(k for k in docs if k.startswith(f"{section}."))
        assert f"  {some_key}: {docs[some_key].type} = " in out
    assert out.count(f"designrl {command}") >= 3  # usage line and two examples
    for example in spec.examples:
        assert f"  {example}" in out


def test_help_shows_defaults_as_composed_with_the_overrides(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["train", "experiment=quick", "--help"]) == 0
    quick = capsys.readouterr().out
    assert "  train.episodes: int = 60" in quick
    assert main(["train", "--help"]) == 0
    assert "  train.episodes: int = 3000" in capsys.readouterr().out


def test_every_config_field_has_a_one_line_doc() -> None:
    undocumented = [d.key for d in walk(AppConfig) if not d.doc]
    assert undocumented == []


@pytest.mark.parametrize("benchmark", sorted(BENCHMARK_HELP))
def test_bench_help_per_benchmark(benchmark: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", benchmark, "--help"]) == 0
    out = capsys.readouterr().out
    assert f"designrl bench {benchmark}: {BENCHMARK_HELP[benchmark]}" in " ".join(out.split())


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_cfg_job_prints_the_composed_config(
    command: str, capsys: pytest.CaptureFixture[str]
) -> None:
    extra = {"bench": ["sim"], "urdf": ["/tmp/unused-urdf-dir"]}.get(command, [])
    assert main([command, *extra, "terrain=high", "seed=7", "--cfg", "job"]) == 0
    composed = yaml.safe_load(capsys.readouterr().out)
    assert composed["terrain"]["name"] == "high"
    assert composed["seed"] == 7
    assert composed["output"] == "table" and composed["sim"]["collision"] == "boxes"
    assert "hydra" not in composed


def test_cfg_job_of_a_sweep_and_bad_cfg_kinds(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", "-m", "experiment=quick", "--cfg", "job"]) == 0
    assert yaml.safe_load(capsys.readouterr().out)["train"]["episodes"] == 60
    assert main(["select", "--cfg", "hydra"]) == 2
    assert capsys.readouterr().err.strip() == "designrl: error: --cfg hydra: allowed: job"
    assert main(["select", "--cfg", "job", "output=xml"]) == 2
    assert capsys.readouterr().err.strip() == (
        "designrl: error: output='xml': allowed: table, json"
    )
