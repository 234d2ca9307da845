"""The render options are generated from the config models: one source of names, defaults,
help and checks (hiss_gen.options)."""

import argparse

import pytest

from hiss_gen.options import model_fields, option_specs
from hiss_gen.cli.render_args import add_render_args, render_config_from_args, run_options_from_args
from hiss_gen.errors import ConfigError
from hiss_gen.run.dataset_run import RunOptions
from hiss_gen.run.render import RenderJobConfig


def _parser():
    p = argparse.ArgumentParser(prog="hiss-gen render")
    add_render_args(p)
    return p


def _args(*argv):
    return _parser().parse_args(["--scenes", "1", "--out", "o", *argv])


def test_no_options_give_the_models_defaults():
    args = _args()
    assert render_config_from_args(args) == RenderJobConfig(scenes=1, out="o")
    assert run_options_from_args(args) == RunOptions()


def test_every_field_is_an_option_with_its_description_as_help():
    help_text = " ".join(_parser().format_help().split())
    for model in (RenderJobConfig, RunOptions):
        for name, spec in option_specs(model).items():
            assert spec.flag in help_text, spec.flag
            description = model_fields(model)[name].description
            assert " ".join(description.split())[:40] in help_text, name
    assert "--splits" not in help_text and "--progress" not in help_text  # hidden fields


def test_values_are_converted_and_checked_by_the_model():
    args = _args(
        "--spp-ir",
        "4",
        "--no-ir-noise",
        "--recipes",
        "office,kitchen",
        "--recipes",
        "bedroom",
        "--view-distance",
        "0.4,0.8",
        "--shard-size",
        "500M",
        "--worker-max-scenes",
        "0",
    )
    cfg, opts = render_config_from_args(args), run_options_from_args(args)
    assert (cfg.spp_ir, cfg.ir_noise, cfg.recipes) == (4, False, ["office", "kitchen", "bedroom"])
    assert cfg.view_distance == (0.4, 0.8)
    assert opts.max_shard_bytes == 500 << 20 and opts.max_scenes_per_worker is None


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--spp-ir", "0"], "--spp-ir 0 (field spp_ir): must be >= 1"),
        (["--spp-ir", "abc"], "--spp-ir abc (field spp_ir): must be an integer"),
        (["--threads", "nan"], "--threads nan (field threads): must be an integer"),
        (
            ["--layout", "folders"],
            "--layout folders (field layout): unknown value; allowed: hiss, shards, both",
        ),
        (["--ray-address", "x:1"], "--ray-address needs --executor ray"),
    ],
)
def test_bad_values_name_option_field_and_allowed(argv, needle):
    args = _args(*argv)
    with pytest.raises(ConfigError) as e:
        render_config_from_args(args)
        run_options_from_args(args)
    assert needle in str(e.value)
