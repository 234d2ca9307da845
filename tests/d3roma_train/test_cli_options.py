"""The d3roma CLIs' options come from the config dataclasses: help = the field docstring's first
sentence and the dataclass default; a changed default changes the help; bad values exit 2."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import pytest

from hiss_gen.options import field_default, field_docs, first_sentence, show_default
from d3roma.config import DataConfig, TrainConfig
from d3roma.train import build_parser, main, section_class, train_options


def _flat(text: str) -> str:
    return " ".join(text.split())


def _help_of(parser, dest: str) -> str:
    (action,) = [a for a in parser._actions if a.dest == dest]
    return action.help


def test_every_train_option_shows_its_dataclass_default():
    parser = build_parser()
    text = _flat(parser.format_help())
    options = train_options()
    for dest, (section, spec) in options.items():
        cls, name = section_class(TrainConfig, section), spec.name
        default = field_default(cls, name)
        shown = f"(default: {show_default(default)})"
        help_ = _help_of(parser, dest)
        assert help_.startswith(first_sentence(field_docs(cls)[name])), dest
        if default in (None, "", ()) or isinstance(default, bool):  # nothing to show
            assert help_ == first_sentence(field_docs(cls)[name]), dest
        else:
            assert help_.endswith(shown) or "(default" in first_sentence(field_docs(cls)[name]), (
                dest
            )
        assert spec.flag in text and _flat(help_) in text, dest
        # unset stays None: the preset / saved config keeps its value
        assert parser.get_default(dest) is None, dest
    # the options kept from the hand table it replaced, and no model-architecture field
    flags = {spec.flag for _, spec in options.values()}
    assert {
        "--timesteps",
        "--val-steps",
        "--val-data",
        "--pretrained",
        "--sceneflow-raw",
        "--skip-words",
        "--max-depth",
        "--ema-decay",
        "--cond",
    } <= flags
    assert (
        not {"--block-out-channels", "--preset", "--out", "--adam-betas", "--path", "--weight"}
        & flags
    )
    assert "(default: 320x240)" in _help_of(parser, "crop")
    assert "(default: 100000)" in _help_of(parser, "max_steps")


def test_a_changed_dataclass_default_changes_the_help(monkeypatch):
    @dataclass
    class MyTrain(TrainConfig):
        seed: int = 7
        max_steps: int = 123

    parser = build_parser(MyTrain)
    assert _help_of(parser, "seed").endswith("(default: 7)")
    assert _help_of(parser, "seed").startswith("Seed of everything random")  # inherited docs
    assert _help_of(parser, "max_steps").endswith("(default: 123)")
    assert _help_of(build_parser(), "seed").endswith("(default: 0)")

    monkeypatch.setattr(DataConfig.__dataclass_fields__["batch_size"], "default", 11)
    assert _help_of(build_parser(), "batch_size").endswith("(default: 11)")


@pytest.mark.parametrize(
    "flag,value", [("--max-steps", "abc"), ("--crop", "32"), ("--lr", "fast"), ("--resize", "0x24")]
)
def test_a_bad_value_exits_2_naming_the_option(tmp_path, capsys, flag, value):
    out = tmp_path / "run"
    assert (
        main(["--out", str(out), "--data", str(tmp_path), flag, value]) == 2
    )  # argparse's exit, as a code
    err = capsys.readouterr().err
    assert f"argument {flag}:" in err and value in err, err
    assert not out.exists()


def test_eval_and_infer_options_come_from_their_dataclasses():
    from d3roma.evaluate import EvalOptions, build_parser as eval_parser
    from d3roma.guidance import StereoGuidanceConfig
    from d3roma.infer import (
        SAMPLING_FIELDS,
        STEREO_FIELDS,
        InferOptions,
        build_parser as infer_parser,
    )

    for parser, cls in ((eval_parser(), EvalOptions), (infer_parser(), InferOptions)):
        dests = {a.dest: a for a in parser._actions}
        for f in dataclasses.fields(cls):
            a = dests[f.name]
            assert a.default == field_default(cls, f.name), f.name  # no preset: the default applies
            assert a.help.startswith(first_sentence(field_docs(cls)[f.name])), f.name
        assert dests["guidance_form"].default == StereoGuidanceConfig().form
        assert all(name in dests for name in SAMPLING_FIELDS)
        assert all(name in dests or name == "form" for name in STEREO_FIELDS)
    assert eval_parser().get_default("guidance") == "none,stereo"
    assert infer_parser().get_default("guidance") == "none"


def test_field_docs_and_first_sentence():
    @dataclass
    class Opts:
        a: int = 1
        """First, e.g. this. Second sentence."""
        b: str = ""
        c: float = 0.5
        """Only ``one``
        sentence, over two lines"""

    assert field_docs(Opts) == {
        "a": "First, e.g. this. Second sentence.",
        "c": "Only ``one``\nsentence, over two lines",
    }
    assert first_sentence(field_docs(Opts)["a"]) == "First, e.g. this."
    assert first_sentence(field_docs(Opts)["c"]) == "Only one sentence, over two lines"
    assert [show_default(v) for v in ((320, 240), True, "", None, 1e-4, ("a", "b"))] == [
        "320x240",
        "on",
        "none",
        "none",
        "0.0001",
        "a,b",
    ]
