"""MkDocs hook: the configuration reference, generated from the config dataclasses.

``docs/configuration.md`` holds the placeholder ``<!-- config-reference -->``; this hook
replaces it with one table per config section (key, type, default, doc), the top-level
keys, and the presets of every config group. Types and docs come from
``designrl.config.docs`` (the same source as ``designrl <command> --help``); defaults are
the composed ones (``load_config([])``: the dataclasses overlaid with ``designrl/conf``).
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[2]
PLACEHOLDER = "<!-- config-reference -->"

# MkDocs imports this module as a hook and only runs it as a script (``_generate``); designrl
# is imported inside the functions, so only the script's interpreter imports it.


def _code(value: str) -> str:
    """A code span that survives any backticks inside it."""
    fence = "``" if "`" in value else "`"
    pad = " " if "`" in value else ""
    return f"{fence}{pad}{value}{pad}{fence}"


def _default(value: Any) -> str:
    text = value if isinstance(value, str) else json.dumps(value)
    return _code(text) if text != "" else '`""`'


def _doc(text: str) -> str:
    """Docstring text for a table cell: ``rst`` literals as code, pipes outside code escaped."""
    text = re.sub(r"``(.+?)``", r"`\1`", text)
    parts = text.split("`")
    for i in range(0, len(parts), 2):
        parts[i] = parts[i].replace("|", "\\|")
    return "`".join(parts)


def _summary(cls: type) -> str:
    """The first paragraph of a dataclass's docstring, on one line."""
    first = (cls.__doc__ or "").strip().split("\n\n", 1)[0]
    return _doc(" ".join(first.split()))


def _table(rows: list[Any]) -> list[str]:
    lines = ["| key | type | default | allowed | doc |", "| --- | --- | --- | --- | --- |"]
    for row in rows:
        allowed = _doc(row.allowed) if row.allowed else ""
        lines.append(
            f"| {_code(row.key)} | {_code(row.type)} | {_default(row.default)} | {allowed} "
            f"| {_doc(row.doc)} |"
        )
    return lines


def _defaults_list() -> dict[str, str | None]:
    """``group -> default preset`` from the defaults list of ``conf/config.yaml``."""
    from omegaconf import OmegaConf

    from designrl.config.loading import CONF_DIR

    root: Any = OmegaConf.to_container(OmegaConf.load(CONF_DIR / "config.yaml"))
    chosen: dict[str, str | None] = {}
    for entry in root["defaults"]:
        if isinstance(entry, dict):
            chosen.update(entry)
    return chosen


def _changed_keys(group: str, option: str, base: dict[str, Any]) -> list[str]:
    from designrl.config.docs import walk
    from designrl.config.loading import load_config
    from designrl.config.schema import AppConfig

    config = load_config([f"{group}={option}"])
    changed = []
    for row in walk(AppConfig, values=config):
        if row.default != base[row.key]:
            changed.append(f"{_code(row.key)} = {_default(row.default)}")
    return changed


def _sweeper_params(group: str, option: str) -> list[str]:
    """What a search preset sweeps: its ``hydra.sweeper`` params (and trial count)."""
    from omegaconf import OmegaConf

    from designrl.config.loading import CONF_DIR

    node = OmegaConf.load(CONF_DIR / group / f"{option}.yaml")
    sweeper: Any = OmegaConf.to_container(node.hydra.sweeper, resolve=False)
    items = [f"{_code(key)}: {_code(str(value))}" for key, value in sweeper["params"].items()]
    if "n_trials" in sweeper:
        items.append(f"{_code('hydra.sweeper.n_trials')} = {_code(str(sweeper['n_trials']))}")
    return items


def _presets(base: dict[str, Any]) -> list[str]:
    from designrl.config.loading import GROUPS, group_options

    defaults = _defaults_list()
    lines = [
        "## Presets",
        "",
        "Each config group is a folder of YAML presets in `designrl/conf/<group>/`; pick one",
        "with `group=name` (`terrain=high`, `experiment=quick`). The tables list what each",
        "preset changes from the composed defaults above. A group whose default is `null`",
        "adds nothing unless you name a preset.",
        "",
    ]
    for group in GROUPS:
        options = group_options(group)
        if not options:
            continue
        default = defaults.get(group)
        lines += [f"### `{group}`", ""]
        if group == "terrain":
            train_default = defaults.get("terrain@train.terrain")
            lines += [
                "The same presets also set the training distribution: "
                f"`terrain@train.terrain=NAME` (default `{train_default}`).",
                "",
            ]
        lines += ["| preset | changes from the defaults |", "| --- | --- |"]
        for option in options:
            label = _code(option) + (" (default)" if option == default else "")
            if group == "hparams_search":
                items = _sweeper_params(group, option)
                text = "sweeps " + "; ".join(items) + " (with `train -m`)"
            else:
                items = _changed_keys(group, option, base)
                text = "<br>".join(items) if items else "nothing (the default)"
            lines.append(f"| {label} | {text} |")
        if default is None:
            lines += ["", "Default: none."]
        lines.append("")
    return lines


def reference_markdown() -> str:
    """The whole generated part of the configuration page."""
    from designrl.apps.help import COMMANDS
    from designrl.config.docs import section_class, top_level_keys, walk
    from designrl.config.loading import group_options, load_config
    from designrl.config.schema import AppConfig

    composed = load_config([])
    rows = list(walk(AppConfig, values=composed))
    base = {row.key: row.default for row in rows}
    top = top_level_keys()

    lines = [
        "## Top-level keys",
        "",
        "Set as `key=value` on any command line; each command reads only some of them",
        "(`designrl <command> --help` lists which).",
        "",
        *_table([row for row in rows if row.key in top]),
        "",
    ]
    for field in dataclasses.fields(AppConfig):
        try:
            cls = section_class(field.name)
        except KeyError:
            continue
        readers = [name for name, spec in COMMANDS.items() if field.name in spec.sections]
        presets = group_options(field.name)
        lines += [f"## `{field.name}`", "", f"{_summary(cls)} (`{cls.__name__}`)", ""]
        if presets:
            lines += [f"Presets: {', '.join(_code(p) for p in presets)} (see below).", ""]
        if readers:
            lines += [f"Read by: {', '.join(_code(name) for name in readers)}.", ""]
        lines += [*_table([row for row in rows if row.key.startswith(f"{field.name}.")]), ""]
    lines += _presets(base)
    return "\n".join(lines)


def _generate() -> str:
    """Run this file as a script: a fresh interpreter sees the current schema and YAML
    (``mkdocs serve`` keeps its own imports across rebuilds) and keeps Hydra's global
    state out of MkDocs."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
    env["PYTHONDONTWRITEBYTECODE"] = "1"  # no .pyc writes that mkdocs serve would watch
    done = subprocess.run(
        [sys.executable, __file__], cwd=REPO, env=env, capture_output=True, text=True
    )
    if done.returncode != 0:
        from mkdocs.exceptions import PluginError

        raise PluginError(f"config reference: {done.stderr.strip() or done.returncode}")
    return done.stdout


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    if PLACEHOLDER not in markdown:
        return markdown
    return markdown.replace(PLACEHOLDER, _generate())


def on_serve(server: Any, config: Any, builder: Any) -> Any:
    # mkdocs serve: rebuild after a change to the schema or the YAML.
    server.watch(str(REPO / "designrl" / "config"))
    server.watch(str(REPO / "designrl" / "conf"))
    return server


if __name__ == "__main__":
    print(reference_markdown())
