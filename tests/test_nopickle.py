"""Loading never executes code: pickles planted in a run and an imitation directory (as .pt, .pkl and an
SB3-style .zip, each writing a sentinel file when unpickled) are never loaded by evaluate, figures or
load_imitation; and no module of the package can unpickle (torch.load, pickle, allow_pickle=True...)."""

from __future__ import annotations

import ast
import pickle
import zipfile
from pathlib import Path

import pytest
from cli_harness import cli, train_tiny

SRC = Path(__file__).resolve().parents[1] / "src" / "tpil"
UNPICKLERS = {"pickle", "cPickle", "cloudpickle", "dill", "joblib", "shelve", "marshal", "_pickle"}
LOADERS = {"torch.load", "torch.jit.load", "PPO.load", "load_from_zip_file", "load_from_pkl"}


class _Payload:
    def __init__(self, sentinel: Path) -> None:
        self.sentinel = str(sentinel)

    def __reduce__(self) -> tuple[object, tuple[str]]:
        return exec, (f"open({self.sentinel!r}, 'w').write('unpickled')",)


def plant(folder: Path, sentinel: Path) -> list[Path]:
    """Pickles under the names a careless loader would pick up."""
    blob = pickle.dumps(_Payload(sentinel))
    names = ["model.pt", "policy.pt", "trainer.pkl", "vecnormalize.pkl"]
    for name in names:
        (folder / name).write_bytes(blob)
    for name in ("best_model.zip", "policy.zip"):
        with zipfile.ZipFile(folder / name, "w") as z:
            z.writestr("data.pkl", blob)
            z.writestr("policy.pth", blob)
        names.append(name)
    return [folder / n for n in names]


def test_the_planted_pickle_is_live(tmp_path: Path) -> None:
    """The payload does write the sentinel when unpickled: the tests below would catch a load."""
    sentinel = tmp_path / "sentinel"
    (planted,) = [p for p in plant(tmp_path, sentinel) if p.name == "trainer.pkl"]
    pickle.loads(planted.read_bytes())  # noqa: S301 - the point of the test
    assert sentinel.read_text() == "unpickled"


@pytest.fixture(scope="module")
def planted(tiny_dataset: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    """(a run, its finished imitation, the sentinel), both folders planted with pickles."""
    from tpil.rl.config import ImitateConfig
    from tpil.rl.imitate import imitate

    root = tmp_path_factory.mktemp("nopickle")
    run = train_tiny(tiny_dataset, root / "run")
    im = root / "imitation"
    imitate(ImitateConfig(run=str(run), out=str(im), steps=16, n_envs=1, vec="dummy", eval_every=16,
                          eval_episodes=1, final_episodes=1, n_steps=8, batch_size=8, episode_length=4,
                          check_episodes=0),
            progress=False)  # fmt: skip
    sentinel = root / "sentinel"
    plant(run, sentinel)
    plant(im, sentinel)
    return run, im, sentinel


def test_no_command_loads_a_planted_pickle(planted: tuple[Path, Path, Path], tmp_path: Path) -> None:
    from tpil.rl.imitate import load_imitation

    run, im, sentinel = planted
    assert cli("evaluate", run, "--no-probes").code == 0
    assert cli("figures", run, "--out", tmp_path / "f-run").code == 0
    assert cli("figures", im, "--out", tmp_path / "f-im").code == 0
    pol = load_imitation(im)
    dim = pol.reward_config["policy"]["obs_dim"]  # h, and the ordered reward's pointer
    assert dim == 17 and pol.act(__import__("numpy").zeros((1, dim), "float32")).shape[0] == 1
    assert (tmp_path / "f-im" / "imitation.png").exists() and (tmp_path / "f-run" / "tsne.png").exists()
    assert not sentinel.exists()


def unpickling_uses(source: str, name: str = "<src>") -> list[str]:
    """Every import of an unpickling module, call of a loader that unpickles, or ``allow_pickle=True`` /
    ``weights_only=False`` in ``source`` (docstrings and comments do not count)."""
    found = []
    for node in ast.walk(ast.parse(source, name)):
        if isinstance(node, ast.Import | ast.ImportFrom):
            mods = [a.name for a in node.names] + ([node.module] if isinstance(node, ast.ImportFrom) else [])
            found += [
                f"{name}:{node.lineno}: import {m}" for m in mods if m and m.split(".")[0] in UNPICKLERS
            ]
        elif isinstance(node, ast.Attribute | ast.Name):
            dotted = ast.unparse(node)
            if dotted in LOADERS or dotted.split(".")[0] in UNPICKLERS:
                found.append(f"{name}:{node.lineno}: {dotted}")
        elif isinstance(node, ast.keyword) and node.arg in ("allow_pickle", "weights_only"):
            if isinstance(node.value, ast.Constant) and node.value.value is (node.arg == "allow_pickle"):
                found.append(f"{name}:{node.value.lineno}: {node.arg}={node.value.value}")
    return found


def test_the_scanner_sees_each_way_to_unpickle() -> None:
    snippets = [
        "import pickle", "from cloudpickle import loads", "torch.load(p)", "x = dill.loads(b)",
        "np.load(p, allow_pickle=True)", "torch.load(p, weights_only=False)", "PPO.load('m.zip')",
    ]  # fmt: skip
    for snippet in snippets:
        assert unpickling_uses(snippet), snippet
    assert not unpickling_uses('"""torch.load and pickle are never used"""\nnp.load(p, allow_pickle=False)')


def test_the_package_never_unpickles() -> None:
    files = sorted(SRC.rglob("*.py"))
    assert len(files) > 30  # the package, not an empty folder
    found = [hit for f in files for hit in unpickling_uses(f.read_text(), str(f.relative_to(SRC)))]
    assert not found, found
