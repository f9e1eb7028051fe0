"""The default files of config/ are the renderings of their schemas (one copy of every default: the schema's)."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys

import pytest
import yaml

from dra_mppi_ros.configuration import Field, Schema, config_path, load_validated, render_yaml
from dra_mppi_ros.configuration.files import source_config_dir
from dra_mppi_ros.configuration.render import WIDTH
from dra_mppi_ros.tools.config_files import CONFIG_FILES, ConfigFile, config_file, stale_files
from dra_mppi_ros.tools.write_configs import main

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NAMES = [entry.name for entry in CONFIG_FILES]


def test_the_registry_lists_the_six_default_files():
    assert NAMES == ["planner.yaml", "predictor.yaml", "tracker.yaml", "simulator.yaml", "scoring.yaml",
                     "experiments.yaml"]
    assert source_config_dir() == os.path.join(REPO, "config")
    with pytest.raises(KeyError, match="planner_paper.yaml is not a generated config file"):
        config_file("planner_paper.yaml")  # an override file stays hand-written


@pytest.mark.parametrize("name", NAMES)
def test_every_registered_file_is_its_rendering(name):
    entry = config_file(name)
    with open(os.path.join(REPO, "config", name), encoding="utf-8") as stream:
        text = stream.read()
    assert text == entry.render(), ("config/%s differs from the rendering of %s: run scripts/write_configs"
                                    % (name, entry.schema_ref))


@pytest.mark.parametrize("name", NAMES)
def test_the_rendering_reads_back_as_the_defaults(name):
    entry = config_file(name)
    schema = entry.schema()
    text = entry.render()
    back = yaml.safe_load(text)
    assert repr(back) == repr(schema.defaults())  # keys in schema order, types and values
    assert schema.validate(back) == schema.defaults()
    assert load_validated(config_path(name), schema) == schema.defaults()  # what the nodes and runs load
    lines = text.splitlines()
    assert lines[0].startswith("# ") and ("Generated from %s" % entry.schema_ref.replace(":", ".")) in text
    assert "scripts/write_configs" in text
    assert all(len(line) <= WIDTH for line in lines), [line for line in lines if len(line) > WIDTH]
    assert "\x00" not in text  # the wrap-keeping spaces are spaces again


def test_docs_choices_and_ranges_are_comments():
    schema = Schema({
        "mode": Field("str", "fast", "how to run", choices=("fast", "slow")),
        "gain": Field("float", 0.5, "a gain [1/s]", minimum=0.0, maximum=1.0),
        "rate": Field("float", 1e-6, "a rate", minimum=0.0, exclusive_minimum=True),
        "empty": Field("str", ""),
        "long": Field("list", ["x" * 40, "y" * 40, "z" * 40], "a list too long for one line", item="str"),
        "section": Schema({"nothing": Field("str", None, "null: unset " + "and so on " * 20, nullable=True)},
                          doc="A section."),
    })
    text = render_yaml(schema, "What the file is for.\n  an indented line")
    lines = text.splitlines()
    assert lines[:2] == ["# What the file is for.", "#   an indented line"]
    assert any(line.startswith("mode: fast") and line.endswith("# how to run; one of: fast, slow") for line in lines)
    assert any(line.startswith("gain: 0.5") and line.endswith("# a gain [1/s]; range [0, 1]") for line in lines)
    assert any(line.startswith("rate: 1.0e-06") and line.endswith("# a rate; range > 0") for line in lines)
    assert "empty: ''" in lines
    long = next(i for i, line in enumerate(lines) if line.startswith("long:"))
    assert lines[long].endswith("# a list too long for one line") and lines[long + 1] == "  - " + "x" * 40
    nothing = lines.index("  nothing: null")
    assert lines[nothing - 1].startswith("  # ") and lines[nothing - 2].startswith("  # null: unset")
    assert all(len(line) <= WIDTH for line in lines)
    assert repr(yaml.safe_load(text)) == repr(schema.defaults())
    with pytest.raises(ValueError, match="section.required: a required key has no default"):
        render_yaml(Schema({"section": Schema({"required": Field("int")})}), "")


def test_a_changed_default_renders_differently():
    entry = config_file("tracker.yaml")
    schema = entry.schema()
    changed = Schema(dict(schema.fields, agent_radius=dataclasses.replace(schema.fields["agent_radius"], default=0.4)),
                     doc=schema.doc)
    text = render_yaml(changed, entry.header())
    assert text != entry.render()
    assert yaml.safe_load(text)["agent_radius"] == 0.4


def test_check_fails_on_a_stale_or_missing_file_and_the_script_rewrites_it(tmp_path, capsys):
    folder = str(tmp_path)
    assert main(["--dir", folder]) == 0
    assert sorted(os.listdir(folder)) == sorted(NAMES)
    assert main(["--dir", folder, "--check"]) == 0
    capsys.readouterr()
    stale = tmp_path / "tracker.yaml"
    stale.write_text(stale.read_text().replace("agent_radius: 0.3", "agent_radius: 0.4"))
    (tmp_path / "scoring.yaml").unlink()
    assert main(["--dir", folder, "--check"]) == 1
    err = capsys.readouterr().err
    assert str(stale) in err and str(tmp_path / "scoring.yaml") in err and "run scripts/write_configs" in err
    assert "planner.yaml" not in err
    assert "agent_radius: 0.4" in stale.read_text()  # --check writes nothing
    assert main(["--dir", folder]) == 0
    assert sorted(capsys.readouterr().out.split()) == sorted(
        ["write_configs:", "wrote", str(stale), "write_configs:", "wrote", str(tmp_path / "scoring.yaml")])
    assert stale_files(folder) == []


def test_a_stale_file_of_a_changed_schema_is_named(tmp_path):
    entry = config_file("tracker.yaml")
    (tmp_path / entry.name).write_text(entry.render())
    assert stale_files(str(tmp_path), [entry]) == []
    changed = ConfigFile(entry.name, "dra_mppi_ros.simulation.social_force:SIMULATOR_SCHEMA", entry.purpose)
    assert stale_files(str(tmp_path), [changed]) == [str(tmp_path / entry.name)]


def test_the_script_runs_from_a_checkout():
    script = os.path.join(REPO, "scripts", "write_configs")
    assert os.access(script, os.X_OK)
    with open(os.path.join(REPO, "CMakeLists.txt")) as stream:
        assert "scripts/write_configs" in stream.read()  # installed like the other scripts
    done = subprocess.run([sys.executable, script, "--check"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
