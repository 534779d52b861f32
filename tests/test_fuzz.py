"""Property-based fuzzing of every numeric flag of every command (hypothesis, bounded and derandomized, so
CI is fast and repeatable). Builds on tests/test_configs.py's fixed-list fuzz (its command table and its
numeric-field scan): here the values are drawn (negative, zero, huge, NaN, inf, non-numbers, odd text),
and a refused value goes through the whole CLI in-process.

The property, per drawn (flag, value):
- the value is refused while parsing or building the config: the full command exits 2 with one line that
  names the flag, no traceback, and nothing is written;
- or it is accepted: commands whose input is missing (every command but collect, demo and reproduce, which
  would start real work) then end in a clean refusal naming the flag or that input, and write nothing.
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import pytest
from cli_harness import assert_refused, cli, snapshot
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_configs import FUZZ, _command_configs, numeric_fields

from tpil.cliconfig import config_from_args, flag
from tpil.errors import TpilError

MISSING = "missing-input"
# fixed arguments: the command's inputs are missing (a cheap refusal), its output a fresh name in the cwd
FIXED: dict[str, list[str]] = {
    "collect": ["panda", "--out", "new.h5"],
    "demo": ["--out", "new.h5", "--runs", "runs"],
    "reproduce": ["--table", "1", "--data", MISSING, "--out", "rep"],
    "train": ["--data", MISSING, "--out", "r", "--quiet"],
    "evaluate": [MISSING],
    "imitate": [MISSING, "--quiet"],
    "reward-check": [MISSING],
    "export-video": [MISSING, "--traj", "traj_0000"],
    "import": ["ftpv", MISSING, "--out", "new.h5", "--quiet"],
}
WOULD_RUN = {"collect", "demo", "reproduce"}  # an accepted value would start real work: stop at the config
EXTRA_FLAGS: dict[str, list[str]] = {}  # numeric flags that are not config fields (none left)

VALUES = st.one_of(
    st.integers(-(10**12), 10**12).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(FUZZ + ["-0", "1e-300", "0x10", " 3", "1_000", "nan(1)", "²"]),
    st.text(max_size=6),
)


def _flags(command: str) -> list[str]:
    return [flag(n) for n in numeric_fields(_command_configs()[command])] + EXTRA_FLAGS.get(command, [])


def _config_refuses(command: str, argv: list[str]) -> bool:
    """Whether parsing ``argv`` or building the command's config refuses it (never another exception)."""
    from tpil.cli import build_parser

    try:
        with contextlib.redirect_stderr(io.StringIO()):
            ns = build_parser().parse_args(argv)
        config_from_args(_command_configs()[command], ns)
    except SystemExit as e:
        assert e.code == 2, (argv, e.code)
        return True
    except TpilError as e:
        assert "\n" not in str(e), argv
        return True
    return False


@pytest.mark.parametrize("command", sorted(FIXED))
def test_a_fuzzed_numeric_flag_is_accepted_or_refused_naming_it(
    command: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    flags = _flags(command)
    assert flags, command

    @settings(max_examples=25, deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.function_scoped_fixture])  # fmt: skip
    @given(name=st.sampled_from(flags), value=VALUES)
    def check(name: str, value: str) -> None:
        argv = [command, *FIXED[command], f"{name}={value}"]
        refused = _config_refuses(command, argv)
        if not refused and command in WOULD_RUN:
            return
        before = snapshot(tmp_path)
        r = cli(*argv)
        assert_refused(r)
        named = name in r.err or name.lstrip("-").replace("-", "_") in r.err
        assert named or (not refused and MISSING in r.err), (argv, r.err)
        assert snapshot(tmp_path) == before

    check()


def test_every_command_with_numeric_flags_is_fuzzed() -> None:
    """A new command with a numeric flag needs its fixed arguments above."""
    with_numbers = {c for c in _command_configs() if numeric_fields(_command_configs()[c])}
    assert with_numbers <= set(FIXED), sorted(with_numbers - set(FIXED))
