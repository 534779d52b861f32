"""Every command's config refuses an out-of-range field with one line naming it, from Python, the CLI and
``--set``; and the CLI's flags are the config's fields. The loop covers every numeric field of every config:
a new field needs a bad value here or a reason it has none."""

from __future__ import annotations

import dataclasses
import math
import typing
from typing import Any

import pytest
from cli_harness import assert_refused, cli

from tpil.cli import build_parser
from tpil.cliconfig import parse_override
from tpil.data.collect import CollectConfig
from tpil.demo import DemoConfig
from tpil.errors import TpilError
from tpil.evaluate import EvaluateConfig
from tpil.models import ModelSpec
from tpil.reproduce.command import ReproduceConfig
from tpil.rl.check_config import RewardCheckConfig
from tpil.rl.config import ImitateConfig
from tpil.train import TrainConfig
from tpil.viz.video import ExportVideoConfig

NAN = math.nan
# config -> (the required fields, {field: an out-of-range value}, {field: why any value is fine})
CASES: dict[type, tuple[dict[str, Any], dict[str, Any], dict[str, str]]] = {
    TrainConfig: (
        {"data": "d.h5", "out": "r"},
        {"v_dim": 5, "h_dim": 0, "width": 0, "steps": 0, "lr": NAN, "groups": 0, "k": 1, "xi": 0,
         "pos_window": 0, "h_groups": 0, "h_views": 0, "tau": 0.0, "margin": -1.0, "alpha": -1.0,
         "beta": NAN, "shift": -1, "color": 1.0, "view_match": NAN, "camera_adv": NAN, "seed": -1,
         "hard_min": 0.0, "hard_weight": NAN, "eval_every": 0, "ckpt_every": 0, "threads": -1},
        {},
    ),
    ImitateConfig: (
        {"run": "r"},
        {"steps": 0, "demo_view": -1, "xi_r": 1.5, "xi_quantile": 2.0, "policy_width": -1,
         "log_std_init": NAN, "n_envs": 0, "eval_every": 0, "eval_episodes": 0, "final_episodes": 0,
         "seed": -1, "threads": -1, "frame_stack": 0,
         "n_steps": 0, "batch_size": 0, "n_epochs": 0, "learning_rate": 0.0, "gamma": 1.5, "ent_coef": -1.0,
         "episode_length": 0, "check_episodes": 1, "learning_starts": -1, "gradient_steps": 0, "window": 0,
         "stop_on_plateau": -1, "tau": 0.0, "action_repeat": 0, "td_steps": 0},
        {},
    ),
    RewardCheckConfig: (
        {"run": "r"},
        {"demo_view": -1, "episodes": 1, "seed": -1, "xi_r": -2.0, "xi_quantile": -0.1, "episode_length": 0,
         "window": 0, "gamma": 0.0, "tau": -1.0, "action_repeat": 0},
        {},
    ),
    ReproduceConfig: (
        {"table": "3"},
        {"steps": 0, "imitation_steps": 0, "jobs": 0, "ppo_steps": 0, "policy_width": -1, "seeds": (-1,),
         "n_envs": 0, "eval_episodes": 0, "final_episodes": 0, "fig5_trajectories": (0,), "demos": 0,
         "eval_every": 0, "fig5_demos": 0, "check_episodes": 1},
        {},
    ),
    EvaluateConfig: ({"runs": ("r",)}, {"frames": 1}, {}),
    ModelSpec: (
        {"name": "dual-ae", "image_size": 64}, {"image_size": 20, "h_dim": 0, "v_dim": 3, "width": 0}, {}
    ),
    CollectConfig: (
        {},
        {"trajectories": 0, "views": -1, "size": 8, "test_fraction": 1.0, "seed": -1, "workers": -1,
         "chunk_frames": 0, "expert_noise": 1.5, "off_path": -1},
        {"after_success": "any value: negative keeps the whole episode, None the env's default"},
    ),
    DemoConfig: ({}, {"steps": 0, "ppo_steps": 0, "policy_width": -1, "episodes": 0, "check_episodes": 1,
                      "trajectories": 4, "seed": -1},
                 {}),
    ExportVideoConfig: (
        {"file": "d.h5", "traj": "traj_0000"},
        {"scale": 0, "fps": -1.0},
        {"frame": "checked against the trajectory's length once it is read"},
    ),
}  # fmt: skip


def numeric_fields(cls: type) -> list[str]:
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        t = hints[f.name]
        inner = [a for a in typing.get_args(t) if a is not type(None)] or [t]
        if any(
            a in (int, float) or typing.get_origin(a) is tuple and typing.get_args(a)[0] is int for a in inner
        ):
            out.append(f.name)
    return out


@pytest.mark.parametrize("cls", list(CASES), ids=lambda c: c.__name__)
def test_every_numeric_field_has_a_bad_value(cls: type) -> None:
    _, bad, free = CASES[cls]
    missing = sorted(set(numeric_fields(cls)) - set(bad) - set(free))
    assert not missing, f"{cls.__name__}: numeric fields with no out-of-range case: {missing}"


@pytest.mark.parametrize(
    ("cls", "name"),
    [(c, n) for c, (_, bad, _) in CASES.items() for n in bad],
    ids=lambda x: getattr(x, "__name__", x),
)
def test_an_out_of_range_field_is_refused_naming_it(cls: type, name: str) -> None:
    required, bad, _ = CASES[cls]
    cls(**required)  # the defaults are valid
    with pytest.raises(TpilError) as e:
        cls(**{**required, name: bad[name]})
    msg = str(e.value)
    assert any(n in msg for n in (name, name.replace("_", "-"), name.replace("_", " "))), msg
    assert "\n" not in msg


def test_set_goes_through_the_field_types_and_refuses_unknown_keys() -> None:
    assert parse_override(TrainConfig, "h_groups=3") == ("h_groups", 3)
    assert parse_override(TrainConfig, "recon=false") == ("recon", False)
    assert parse_override(TrainConfig, "lr=1e-3") == ("lr", 1e-3)
    with pytest.raises(TpilError, match="not a field of TrainConfig"):
        parse_override(TrainConfig, "hgroups=3")
    with pytest.raises(TpilError, match="expected int"):
        parse_override(TrainConfig, "h_groups=two")
    with pytest.raises(TpilError, match="KEY=VALUE"):
        parse_override(TrainConfig, "h_groups")
    with pytest.raises(TpilError, match="unknown train field"):
        TrainConfig.from_dict({"data": "d", "out": "o", "typo": 1}, "config.json")


def test_the_cli_flags_are_the_config_fields() -> None:
    ap = build_parser()
    sub = next(a for a in ap._actions if isinstance(a, __import__("argparse")._SubParsersAction))
    commands = (("train", TrainConfig), ("imitate", ImitateConfig), ("reward-check", RewardCheckConfig),
                ("reproduce", ReproduceConfig), ("evaluate", EvaluateConfig), ("demo", DemoConfig),
                ("collect", CollectConfig), ("export-video", ExportVideoConfig))  # fmt: skip
    for command, cls in commands:
        dests = {a.dest for a in sub.choices[command]._actions}
        fields = {f.name for f in dataclasses.fields(cls) if f.name != "env_kwargs"}
        assert fields <= dests, f"{command}: fields without a flag: {sorted(fields - dests)}"
    ns = ap.parse_args(["reproduce", "--table", "3", "--seeds", "1,2", "--rows", "a,b"])
    assert ns.seeds == (1, 2) and ns.rows == ("a", "b")
    ns = ap.parse_args(["train", "--data", "d.h5", "--out", "r", "--no-recon", "--v-dim", "4"])
    assert ns.recon is False and ns.v_dim == 4 and ns.lr == 3e-4


@pytest.mark.parametrize(
    "args",
    [
        ["reproduce", "--table", "1", "--set", "h_groups=0"],
        ["reproduce", "--table", "1", "--set", "nope=1"],
        ["train", "--data", "d.h5", "--out", "r", "--k", "1"],
        ["train", "--data", "d.h5", "--out", "r", "--lr", "nan"],
        ["imitate", "r", "--gamma", "2"],
        ["reproduce", "--table", "9"],
        ["reproduce", "--table", "3", "--seeds", "0,x"],
    ],
)
def test_bad_flags_exit_2_with_one_line(args: list[str], tmp_path: Any, monkeypatch: pytest.MonkeyPatch
                                        ) -> None:  # fmt: skip
    monkeypatch.chdir(tmp_path)
    assert_refused(cli(*args))
    assert not list(tmp_path.iterdir())  # nothing written


FUZZ = ["-1", "0", "nan", "inf", "-inf", "1e999", "abc", "", "1,2", "0/0", "\x00", "9" * 40, "-0.5", "true"]


def _command_configs() -> dict[str, type]:
    from tpil.data.importers import ImportConfig
    from tpil.data.merge import MergeConfig
    from tpil.report import ReportConfig
    from tpil.train.command import TrainCommand
    from tpil.viz.figures import FiguresConfig

    return {"collect": CollectConfig, "train": TrainCommand, "evaluate": EvaluateConfig,
            "imitate": ImitateConfig, "reward-check": RewardCheckConfig, "reproduce": ReproduceConfig,
            "demo": DemoConfig, "export-video": ExportVideoConfig, "import": ImportConfig,
            "figures": FiguresConfig, "report": ReportConfig, "merge": MergeConfig}  # fmt: skip


@pytest.mark.parametrize("command", sorted(_command_configs()))
def test_fuzzed_flags_give_a_config_or_one_clean_refusal(command: str) -> None:
    """Every flag of the command, each fuzz value: parsing and building the config either succeeds or
    refuses with TpilError / argparse's exit 2, never another exception (which would be a traceback)."""
    import argparse
    import contextlib
    import io

    from tpil import cli

    ap = cli.build_parser()
    sub = next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction)).choices[command]
    valid = {"import": ["ftpv", "src"], "reproduce": ["--table", "1"], "collect": ["panda"]}
    positional = [a for a in sub._actions if not a.option_strings and a.dest != "help"]
    base = valid.get(command, ["x"] * len(positional))
    required = [a for a in sub._actions if a.option_strings and a.required]
    for a in required:
        base += [a.option_strings[0], "x.h5"]
    flags = [a for a in sub._actions if a.option_strings and a.nargs is None and a.dest != "help"]
    config_from_args_ok = 0
    for action in flags:
        for value in FUZZ:
            argv = [command, *base, action.option_strings[0], value]
            try:
                with contextlib.redirect_stderr(io.StringIO()):
                    ns = ap.parse_args(argv)
                from tpil.cliconfig import config_from_args

                config_from_args(_command_configs()[command], ns)
                config_from_args_ok += 1
            except SystemExit as e:
                assert e.code == 2, (argv, e.code)
            except TpilError as e:
                assert "\n" not in str(e), argv
    assert config_from_args_ok > 0  # the fixed arguments are valid: the fuzzed flag is what gets refused


def test_ppo_discount_follows_the_envs_episode_length_unless_given() -> None:
    from tpil.rl.check_config import RewardCheckConfig
    from tpil.rl.config import ImitateConfig, env_gamma

    assert env_gamma("tpil/PandaPick-v0") == 0.95  # 40-step episodes
    assert env_gamma("tpil/BlockWorldReach-v0") == 0.99  # 100-step episodes
    assert env_gamma("tpil/BlockWorldReach-v0", 0.9) == 0.9  # --gamma wins
    assert ImitateConfig(run="r").gamma is None and RewardCheckConfig(run="r").gamma is None
    for bad in (0.0, 1.5, float("nan")):
        with pytest.raises(TpilError, match="--gamma"):
            ImitateConfig(run="r", gamma=bad)
        with pytest.raises(TpilError, match="--gamma"):
            RewardCheckConfig(run="r", gamma=bad)
