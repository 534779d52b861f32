"""``tpil report RESULTS --out report.html``: one self-contained HTML page of a reproduction: Tables I,
II and III (ours beside the paper's, with seeds and spreads), the ladder, Fig. 5 and the reward check, every
figure, the dataset's summary with a strip of frames from every view, the machine, the versions and the
command behind each number. Images are embedded (base64 PNG); the page needs no network."""

from __future__ import annotations

import base64
import html
import importlib.metadata as md
import io
import json
import os
import platform
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tpil.data.dataset import open_dataset
from tpil.errors import TpilError
from tpil.outputs import Claim, disk_error
from tpil.reproduce.markdown import REWARD_CHECK_HEAD, reward_check_rows
from tpil.rl.config import PRESETS
from tpil.rl.registry import ORDERED_RULES
from tpil.viz.common import pyplot


@dataclass(frozen=True)
class ReportConfig:
    """``tpil report``. :param results: a results folder (``tpil reproduce --out``). :param out: the HTML
    file (default RESULTS/report.html). :param data: the dataset to summarise (default: the one the
    tables name)."""

    results: str
    out: str | None = None
    data: str | None = None


CSS = """body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:.5em 0 1.5em}td,th{border:1px solid #ccc;padding:3px 8px;font-size:13px}
th{background:#f2f2f2}code,pre{background:#f6f6f6;font-size:12px}pre{padding:6px;overflow-x:auto}
img{max-width:100%;border:1px solid #eee;margin:4px 0}h2{border-bottom:1px solid #ddd;margin-top:2em}
.note{color:#666;font-size:13px}"""
# every image reports whether it decoded: the browser test reads data-images-loaded="ok/total"
LOADED_JS = """window.addEventListener('load',function(){var i=document.images,ok=0;
for(var k=0;k<i.length;k++){if(i[k].complete&&i[k].naturalWidth>0)ok++;}
document.body.setAttribute('data-images-loaded',ok+'/'+i.length);});"""


def _img(png: bytes, alt: str) -> str:
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{base64.b64encode(png).decode()}">'


def _table(head: list[str], rows: list[list[Any]]) -> str:
    th = "".join(f"<th>{html.escape(str(h))}</th>" for h in head)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><tr>{th}</tr>{body}</table>"


def _seeds(xs: list[float], digits: int) -> str:
    return ", ".join(f"{x:.{digits}f}" for x in xs)


def alignment_section(t: dict[str, Any]) -> str:
    n = t["table"]
    rows = []
    off_path = any("off_path" in r for r in t["rows"])
    for r in t["rows"]:
        mean = f"{r['alignment_error_mean']:.4f} ± {r['alignment_error_std']:.4f}"
        rows.append([r["row"], mean, _seeds(r["per_seed"], 4), f"{r['paper']:.4f}"])
        if off_path:
            p = r.get("off_path") or {}
            rows[-1] += [f"{p[k]['mean']:.3f}" if k in p else "-"
                         for k in ("decay_spearman", "decay_ceiling", "false_match_rate")]  # fmt: skip
    seeds = ",".join(str(s) for s in t["seeds"])
    cmd = f"tpil reproduce --table {n} --env {t.get('env', 'panda')} --steps {t['steps']} --seeds {seeds}"
    what = "alignment error against v_dim and TCN" if n == "1" else "loss ablations (8-d v)"
    note = (f"{t['steps']} training steps, dataset {html.escape(str(t['data']))}, "
            f"{t.get('wall_seconds', 0):.0f} s wall.")  # fmt: skip
    return (f"<h2>Table {'I' if n == '1' else 'II'}: {what}</h2>"
            + _table(["row", "ours (mean ± std)", "per seed", "paper"]
                     + (["off-path decay", "its ceiling", "false matches"] if off_path else []), rows)
            + f"<p class=note>{note} Command: <code>{html.escape(cmd)}</code></p>")  # fmt: skip


def imitation_section(t: dict[str, Any]) -> str:
    name = {
        "3": "Table III: imitation from one demonstration",
        "ladder": "Learnability ladder: PPO on the env's reward",
    }
    rows = []
    for r in t["rows"]:
        paper = r.get("paper")
        succ = f"{r['success_mean']:.2f} ± {r['success_std']:.2f}"
        cont = f"{r['continuous_reward_mean']:.1f} ± {r['continuous_reward_std']:.1f}"
        cells = [r["row"], succ, _seeds(r["success_per_seed"], 2), cont]
        if t["table"] == "3":
            cells.append(f"{paper[0]:.2f} / {paper[1]:.1f}" if paper else "-")
        rows.append(cells)
    head = ["row", "success (mean ± std)", "per seed", "continuous reward"]
    head += ["paper"] if t["table"] == "3" else []
    cmd = f"tpil reproduce --table {t['table']} --env {t['env']} --steps {t['rep_steps']}"
    cmd += f" --ppo-steps {t['ppo_steps']}"
    note = (f"PPO {t['ppo_steps']} env steps per row and seed; representations {t['rep_steps']} steps. "
            "The rows with a 64-64 policy add <code>--policy-width 64</code>.")  # fmt: skip
    return (f"<h2>{name[t['table']]} ({html.escape(t['env'])})</h2>" + _table(head, rows)
            + f"<p class=note>{note} Command: <code>{html.escape(cmd)}</code></p>")  # fmt: skip


def fig5_section(t: dict[str, Any], png: bytes | None, superseded: bool = False) -> str:
    """Fig. 5's points, each run's success (one a demonstration; older records name them per seed);
    ``superseded``: a record kept from an earlier reward (``fig5-REWARD.json``)."""
    rows = []
    for p in t["points"]:
        runs = p.get("success_per_run", p.get("success_per_seed", []))
        rows.append([p["train_trajectories"], f"{p['success_mean']:.2f}", _seeds(runs, 2)])
    reward = html.escape(str(t.get("reward", "?")))
    what = f" (superseded: the {reward} reward of its time)" if superseded else ""
    return (f"<h2>Fig. 5: success against training trajectories{what}</h2>"
            + _table(["training trajectories", "success", "per run"], rows)
            + (_img(png, "Fig. 5") if png else ""))  # fmt: skip


def demo_section(headline: list[list[str]]) -> str:
    return "<h2>Demo: headline numbers</h2>" + _table(["", ""], headline)


def is_default_recipe(recipe: dict[str, Any] | None) -> bool:
    """Whether a demos table's recipe is today's default (``--preset default``, the ordered reward's rules
    filled in)."""
    default = {**ORDERED_RULES, **PRESETS["default"]}
    return recipe is not None and all(recipe.get(k) == v for k, v in default.items())


def demos_section(t: dict[str, Any]) -> str:
    """Imitation from many demonstrations: per row its spread over demonstrations, then each one."""
    rows = []
    for r in t["rows"]:
        paired = r.get("paired")
        vs = f"{paired['wins']} of {paired['n']}" if paired else "-"
        last = "-" if r.get("last_mean") is None else f"{r['last_mean']:.2f}"
        each = ", ".join(f"{d['data']}/{d['traj']} {d['success_rate']:.2f}" for d in r["demos"])
        rows.append([r["row"], r["n"], f"{r['success_mean']:.2f}", f"{r['success_median']:.2f}",
                     f"{r['at_least_half']} of {r['n']}", last, vs, each])  # fmt: skip
    head = ["row", "demonstrations", "mean", "median", "reach 0.5", "final policy", "beats TCN on", "each"]
    cmd = (f"tpil reproduce --table demos --data DATA --demo-data OTHER --demos {t['demos_per_dataset']} "
           f"--imitation-steps {t['rep_steps']} --ppo-steps {t['ppo_steps']} "
           f"--seeds {t['seed']}")  # fmt: skip
    recipe = t.get("recipe") or {}
    tag = ",".join(f"{k}={v}" for k, v in sorted(recipe.items()) if k not in ("policy_width",))
    extra = [f"{k}={v}" for k, v in sorted(recipe.items())]
    if extra:
        cmd += "".join(f" --imitate-set {x}" for x in extra)
    which = "today's default recipe" if is_default_recipe(recipe) else "not today's default"
    title = f"Imitation from many demonstrations (one PPO seed each; {html.escape(tag or '-')}: {which})"
    return (f"<h2>{title}</h2>"
            + _table(head, rows) + f"<p class=note>Command: <code>{html.escape(cmd)}</code></p>")  # fmt: skip


def reward_check_section(checks: dict[str, dict[str, Any]]) -> str:
    rows = [[name, *cells] for name, c in sorted(checks.items()) for cells in reward_check_rows(c)]
    return "<h2>Reward check (no PPO): learned return of each behaviour</h2>" + _table(
        ["run", *REWARD_CHECK_HEAD], rows
    )


def dataset_section(path: str) -> str:
    """The dataset's summary and one frame (the middle timestep) of every view of its first trajectory."""

    with open_dataset(path) as ds:
        s = ds.summary()
        traj = ds[ds.names[0]]
        t = traj.length // 2
        frames = [np.asarray(traj.fpv[t])] + [np.asarray(traj.tpv[v, t]) for v in range(traj.num_views)]
    plt = pyplot()
    fig, axes = plt.subplots(1, len(frames), figsize=(1.2 * len(frames), 1.5))
    for k, (ax, f) in enumerate(zip(axes, frames, strict=True)):
        ax.imshow(f)
        ax.set_title("FPV" if k == 0 else f"TPV {k - 1}", fontsize=7)
        ax.axis("off")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, bbox_inches="tight")
    plt.close(fig)
    rows = [[k, json.dumps(v) if isinstance(v, dict | list) else v] for k, v in s.items()]
    return (
        f"<h2>Dataset {html.escape(path)}</h2>"
        + _table(["field", "value"], rows)
        + _img(buf.getvalue(), "views")
    )


def machine_section() -> str:
    versions = []
    for pkg in (
        "tpil",
        "torch",
        "pybullet",
        "gymnasium",
        "stable-baselines3",
        "h5py",
        "scikit-learn",
        "matplotlib",
    ):
        try:
            versions.append([pkg, md.version(pkg)])
        except md.PackageNotFoundError:
            versions.append([pkg, "-"])
    machine = [["machine", f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores"],
               ["system", platform.platform()], ["python", platform.python_version()],
               ["written", time.strftime("%Y-%m-%d %H:%M:%S %Z")]]  # fmt: skip
    return "<h2>Machine and versions</h2>" + _table(["", ""], machine + versions)


def own_traces(res: Path) -> list[Path]:
    """The reward traces of each representation's own check (``reward-check/ENV-REP-DEMO``); a sweep's
    checks, one demonstration each, are rows of the reward check's table, not a page of plots."""
    sweeps = ("demos", "fig5", "ordered")
    return [p for p in sorted(res.glob("reward-check/*/reward_trace.png"))
            if "traj_" not in p.parent.name and not p.parent.name.startswith(sweeps)]  # fmt: skip


def build_report(cfg: ReportConfig) -> dict[str, Any]:
    """Write the report; returns what it holds (sections, images)."""
    res = Path(cfg.results)
    if not res.is_dir():
        raise TpilError(f"{res}: no such results folder; make one with `tpil reproduce --all --out {res}`")
    tables = {p.stem: json.loads(p.read_text()) for p in sorted(res.glob("table*.json"))}
    # fig5.json is what `tpil reproduce --table fig5` writes; fig5-REWARD.json are records kept from earlier
    fig5s = {p.stem: json.loads(p.read_text()) for p in sorted(res.glob("fig5*.json"))}
    checks = {
        p.parent.name: json.loads(p.read_text()) for p in sorted(res.glob("reward-check/*/reward_check.json"))
    }
    figures = sorted(res.glob("figures/**/*.png"))
    if not (tables or fig5s or figures or (res / "demo.json").exists() or list(res.glob("demos*.json"))):
        raise TpilError(
            f"{res}: holds no table*.json, fig5.json or figures/*.png; make them with `tpil reproduce --all "
            f"--out {res}` (or one table: `tpil reproduce --table 1 --out {res}`)"
        )
    intro = ("Shang &amp; Ryoo, IROS 2021, reproduced by tpil. Each table gives ours (mean ± std over "
             "seeds, every seed) beside the paper's number, and the command that made it.")  # fmt: skip
    parts = [f"<h1>tpil reproduction: {html.escape(str(res))}</h1>", f"<p class=note>{intro}</p>"]
    sections = []
    if (res / "demo.json").exists():
        parts.append(demo_section(json.loads((res / "demo.json").read_text())["headline"]))
        sections.append("demo")
    data = cfg.data or next(
        (str(t["data"]) for t in tables.values() if Path(str(t.get("data", ""))).exists()), None
    )
    if data:
        parts.append(dataset_section(data))
        sections.append("dataset")
    for name in ("table1", "table2"):
        if name in tables:
            parts.append(alignment_section(tables[name]))
            sections.append(name)
    for name in ("table3", "tableladder"):
        if name in tables:
            parts.append(imitation_section(tables[name]))
            sections.append(name)
    demos = {f: json.loads(f.read_text()) for f in sorted(res.glob("demos*.json"))}  # every recipe's table
    for f, t in sorted(demos.items(), key=lambda kv: not is_default_recipe(kv[1].get("recipe"))):
        parts.append(demos_section(t))  # today's default recipe first
        sections.append(f.stem)
    for stem, fig5 in sorted(fig5s.items(), key=lambda kv: kv[0] != "fig5"):  # today's first
        png = (res / f"{stem}.png").read_bytes() if (res / f"{stem}.png").exists() else None
        parts.append(fig5_section(fig5, png, superseded=stem != "fig5"))
        sections.append(stem)
    if checks:
        parts.append(reward_check_section(checks))
        sections.append("reward-check")
    for p in figures + own_traces(res):
        parts.append(f"<h3>{html.escape(str(p.relative_to(res)))}</h3>" + _img(p.read_bytes(), p.stem))
    parts.append(machine_section())
    page = (f"<!doctype html><html><head><meta charset=utf-8><title>tpil report</title><style>{CSS}</style>"
            f"<script>{LOADED_JS}</script></head><body>{''.join(parts)}</body></html>")  # fmt: skip
    out = _write(page, Path(cfg.out) if cfg.out else res / "report.html")
    return {"path": str(out), "sections": sections, "images": page.count("<img "), "bytes": len(page)}


def _write(page: str, out: Path) -> Path:
    """The page into ``out`` atomically (a temporary name, then a rename)."""
    tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        with Claim(out):
            tmp.write_text(page)
            os.replace(tmp, out)
    except OSError as e:
        raise disk_error(e, out) from None
    finally:
        tmp.unlink(missing_ok=True)
    return out


def run_report(cfg: ReportConfig) -> None:
    """``tpil report``: write the page, then say what it holds."""
    r = build_report(cfg)
    print(f"wrote {r['path']} ({r['bytes'] // 1024} KiB, {r['images']} images; {', '.join(r['sections'])})")
