"""The cases of ``benchmarks/bad_inputs.py``: each builds its inputs in its own folder and returns
the ``hybrid`` arguments and its ``--out``; ``expect`` says what a correct CLI does with it."""
from __future__ import annotations

import json
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import hostile

Build = Callable[["Ctx", Path, Path], tuple[list, Path | None]]


@dataclass
class Ctx:
    work: Path
    data: Path
    seq: Path  # a valid drive (the tiny dataset's val/ drive)
    ckpt: Path  # the tiny network
    config: Path  # its YAML config
    victim: Path  # a folder beside every --out that no run may touch
    clean_ate_m: float = 0.0
    held: list[int] = field(default_factory=list)  # lock fds held while a case runs

    def release(self) -> None:
        while self.held:
            os.close(self.held.pop())


@dataclass
class Case:
    name: str
    build: Build
    expect: str  # "error" | "warn" | "ok"
    words: tuple[str, ...] = ()  # in the error line, or in the expected warning
    check: Callable[[Ctx, Path, Path | None], str] | None = None  # "" or what went wrong
    quick: bool = True


def _run(*extra, gnss=False, seq_edit=None, ckpt_edit=None):
    """A ``run-sequence`` case on a copy of the valid drive, edited by ``seq_edit``."""
    def build(ctx: Ctx, d: Path, marker: Path):
        seq = ctx.seq
        if seq_edit is not None:
            seq = hostile.copy_sequence(ctx.seq, d / "in")
            seq_edit(seq)
        ckpt = ctx.ckpt if ckpt_edit is None else ckpt_edit(ctx, d, marker)
        out = d / "out"
        return ["run-sequence", seq, "--checkpoint", ckpt, "--out", out, *extra,
                *(["--gnss"] if gnss else [])], out
    return build


def _ate_within(ratio: float):
    def check(ctx: Ctx, d: Path, out: Path | None) -> str:
        metrics = out / "metrics.json"
        if not metrics.is_file():
            return "no metrics.json"
        ate = json.loads(metrics.read_text())["smoothed"]["ate_m"]
        return "" if ate <= ratio * ctx.clean_ate_m + 0.5 else \
            f"smoothed ATE {ate:.2f} m vs clean {ctx.clean_ate_m:.2f} m"
    return check


def _unchanged(rel: str, text: str):
    def check(ctx: Ctx, d: Path, out: Path | None) -> str:
        p = (out or d) / rel
        return "" if p.is_file() and p.read_text() == text else f"{p} lost or changed"
    return check


def _victim_intact(ctx: Ctx, d: Path, out: Path | None) -> str:
    ok = (ctx.victim / "precious.txt").is_file() and len(list(ctx.victim.iterdir())) == 1
    return "" if ok else f"{ctx.victim} changed"


def _evil(kind: str):
    def make(ctx: Ctx, d: Path, marker: Path) -> Path:
        return (hostile.evil_torch if kind == "zip" else hostile.evil_pickle)(d / "evil.pt", marker)
    return make


def _train(*extra, run_files: dict[str, str | bytes] | None = None, data=None):
    def build(ctx: Ctx, d: Path, marker: Path):
        out = d / "run"
        if run_files is not None:
            out.mkdir()
            for name, content in run_files.items():
                if content == "EVIL":
                    hostile.evil_pickle(out / name, marker)
                elif content == "CKPT":
                    shutil.copyfile(ctx.ckpt, out / name)
                else:
                    (out / name).write_text(content)
        args = [a(ctx, d, marker) if callable(a) else a for a in extra]
        return ["train", "--data", data or ctx.data, "--out", out, "--config", ctx.config, *args], out
    return build


def _bag_named(kind: str):
    def build(ctx: Ctx, d: Path, marker: Path):
        out = d / "out"
        src = hostile.copy_sequence(ctx.seq, d / "src")
        depth = len((out / "sequence").relative_to(ctx.work).parts)
        name = str(ctx.victim) if kind == "absolute" else "../" * depth + ctx.victim.name
        meta = src / "metadata.yaml"
        lines = [ln for ln in meta.read_text().splitlines() if not ln.startswith("name:")]
        meta.write_text("\n".join([f"name: '{name}'"] + lines) + "\n")
        from hybrid.ros.bag import export_bag

        bag = export_bag(src, d / "named.bag")
        return ["run-sequence", bag, "--checkpoint", ctx.ckpt, "--out", out], out
    return build


def _corrupt_bag(ctx: Ctx, d: Path, marker: Path):
    from hybrid.ros.bag import export_bag

    good = export_bag(ctx.seq, d / "good.bag")
    hostile.bag_with_corrupt_radar(good, d / "bad.bag")
    return ["run-sequence", d / "bad.bag", "--checkpoint", ctx.ckpt, "--out", d / "out"], d / "out"


def _user_file_in_out(rel: str, text: str, as_config: bool):
    def build(ctx: Ctx, d: Path, marker: Path):
        out = d / "out"
        (out / rel).parent.mkdir(parents=True, exist_ok=True)
        (out / rel).write_text(text)
        extra = ["--config", out / rel] if as_config else []
        return ["run-sequence", ctx.seq, "--checkpoint", ctx.ckpt, "--out", out, *extra], out
    return build


def _locked(ctx: Ctx, d: Path, marker: Path):
    from hybrid.outdir import acquire_lock

    out = d / "out"
    ctx.held.append(acquire_lock(out))  # as a run in progress holds it
    return ["run-sequence", ctx.seq, "--checkpoint", ctx.ckpt, "--out", out], out


def _evaluate_cache(ctx: Ctx, d: Path, marker: Path):
    cache = d / "cache"
    hostile.evil_npz(cache / ctx.ckpt.stem / f"{ctx.seq.name}.npz", marker)
    return ["evaluate", "--checkpoint", ctx.ckpt, "--data", ctx.seq, "--out", d / "out", "--cache",
            cache, "--no-plots", "--no-gnss"], d / "out"


def _heads_cache(ctx: Ctx, d: Path, marker: Path):
    cache = hostile.evil_torch(d / "enc.pt", marker, key="x", train={}, val=[])
    return _train("--set", "train.stage=heads", "--set", f"train.heads_cache={cache}",
                  "--set", f"train.init_from=[{ctx.ckpt}]")(ctx, d, marker)


def _recipe_dotdot(ctx: Ctx, d: Path, marker: Path):
    recipe = d / "recipe.yaml"
    recipe.write_text("splits:\n  train:\n    - {trajectory: 'boreas-demo:../../../etc:0:10', "
                      "weathers: [sunny], seed: 1}\n")
    return ["simulate", "--recipe", recipe, "--out", d / "out"], d / "out"


def _typo(ctx: Ctx, d: Path, marker: Path) -> Path:
    return hostile.config_with_typo(d / "typo.yaml")


def _issue_cases() -> list[Case]:
    ckpt = lambda make: _run(ckpt_edit=make)  # noqa: E731
    flipped = lambda c, d, m: hostile.checkpoint_bytes_flipped(c.ckpt, d / "flipped.pt")  # noqa: E731
    nan = lambda c, d, m: hostile.checkpoint_nan(c.ckpt, d / "nan.pt")  # noqa: E731
    return [
        Case("clean-drive", _run(), "ok", check=_ate_within(1.0)),
        # 1. nothing a file names is unpickled
        Case("pickle-checkpoint-zip", ckpt(_evil("zip")), "error", ("evil.pt",)),
        Case("pickle-checkpoint-plain", ckpt(_evil("plain")), "error", ("evil.pt",)),
        Case("pickle-resume-last-pt", _train("--resume", run_files={"last.pt": "EVIL"}), "error",
             ("last.pt",)),
        Case("pickle-init-from", _train("--set", lambda c, d, m: f"train.init_from=[{_evil('zip')(c, d, m)}]"),
             "error", ("evil.pt",)),
        Case("pickle-heads-cache", _heads_cache, "error", ("enc.pt", "heads cache")),
        Case("pickle-evaluate-cache", _evaluate_cache, "ok"),
        # 2. names from files never become paths outside --out
        Case("bag-name-absolute", _bag_named("absolute"), "warn", ("not a plain folder name",),
             _victim_intact),
        Case("bag-name-dotdot", _bag_named("dotdot"), "warn", ("not a plain folder name",), _victim_intact),
        Case("recipe-demo-name-dotdot", _recipe_dotdot, "error", ("etc",)),
        # 3. plausibility
        Case("imu-gyro-deg-per-s", _run(seq_edit=hostile.gyro_in_deg_per_s), "error", ("imu_raw.csv", "deg/s")),
        Case("imu-acc-in-g", _run(seq_edit=hostile.acc_in_g), "error", ("imu_raw.csv", "not m/s^2")),
        Case("imu-gravity-flipped", _run(seq_edit=hostile.gravity_flipped), "error", ("imu_raw.csv", "upside")),
        Case("imu-gyro-saturated-1s", _run(seq_edit=hostile.gyro_saturated), "error", ("imu_raw.csv", "saturated")),
        Case("radar-one-scan-blank", _run(seq_edit=hostile.blank_scans), "warn", ("blank radar scan",),
             _ate_within(1.5)),
        Case("radar-every-scan-blank", _run(seq_edit=lambda s: hostile.blank_scans(s, slice(None))), "error", ("radar scans unusable",)),
        Case("checkpoint-bytes-flipped", ckpt(flipped), "error", ("flipped.pt", "model_sha256")),
        Case("checkpoint-nan-weights", ckpt(nan), "error", ("nan.pt", "NaN")),
        Case("gnss-empty-with-gnss", _run(gnss=True, seq_edit=hostile.empty_gnss), "error", ("gnss.csv",)),
        Case("config-section-typo-run", lambda c, d, m: (["run-sequence", c.seq, "--checkpoint", c.ckpt,
                                                          "--out", d / "out", "--config", _typo(c, d, m)],
                                                         d / "out"), "error", ("grpah",)),
        Case("config-section-typo-train", lambda c, d, m: (["train", "--data", c.data, "--out", d / "run",
                                                            "--config", _typo(c, d, m)], d / "run"),
             "error", ("grpah",)),
        # 4. user files never lost
        Case("user-config-in-out", _user_file_in_out("config.yaml", "graph:\n  robust_k: 1.5\n", True),
             "error", ("config.yaml",), _unchanged("config.yaml", "graph:\n  robust_k: 1.5\n")),
        Case("user-file-at-output-path", _user_file_in_out("metrics.json", "{\"mine\": 1}\n", False),
             "error", ("metrics.json",), _unchanged("metrics.json", "{\"mine\": 1}\n")),
        Case("second-writer-locked", _locked, "error", ("another hybrid run",)),
        Case("train-refused-resume", _train("--resume", "--set", "model.temporal_hidden_dim=24",
                                            run_files={"last.pt": "CKPT", "config.yaml": "mine\n"}),
             "error", ("another model config",), _unchanged("config.yaml", "mine\n")),
        Case("train-overwrite-bad-data", _train("--overwrite", run_files={"last.pt": "CKPT", "notes.txt": "n\n"},
                                                data="/nonexistent/data"),
             "error", ("train/",), _unchanged("notes.txt", "n\n")),
        # 5. tracebacks and unclear errors
        Case("radar-duplicated-plus-1us", _run(seq_edit=hostile.duplicated_scan), "error", ("1 µs after",)),
        Case("imu-cut-short", _run(seq_edit=hostile.imu_cut_short), "error", ("imu_raw.csv", "IMU ends at")),
        Case("bag-corrupt-radar-message", _corrupt_bag, "warn", ("bad.bag", "unusable, skipped")),
    ]


def _fuzz_cases() -> list[Case]:
    """Fixed examples of tests/test_fuzz_readers.py's malformed files, through the CLI."""
    def radar_bytes(edit):
        def seq_edit(seq: Path) -> None:
            p = hostile.radar_scans(seq)[4]
            p.write_bytes(edit(p.read_bytes()))
        return seq_edit

    def imu_field(seq: Path) -> None:
        p = seq / "applanix" / "imu_raw.csv"
        lines = p.read_text().splitlines()
        lines[7] = lines[7].replace(",", ",abc,", 1)
        p.write_text("\n".join(lines) + "\n")

    def yaml_garbage(c: Ctx, d: Path, m: Path):
        (d / "g.yaml").write_text("graph: [1, {\n\x00")
        return ["run-sequence", c.seq, "--checkpoint", c.ckpt, "--out", d / "out", "--config", d / "g.yaml"], d / "out"

    return [
        Case("fuzz-radar-png-truncated", _run(seq_edit=radar_bytes(lambda b: b[: len(b) // 3])), "warn",
             ("unusable, skipped",), quick=False),
        Case("fuzz-radar-png-bitflip", _run(seq_edit=radar_bytes(lambda b: b[:40] + bytes(x ^ 0x5A for x in b[40:200])
                                                                + b[200:])), "warn", ("unusable, skipped",), quick=False),
        Case("fuzz-imu-text-field", _run(seq_edit=imu_field), "error", ("imu_raw.csv:8",), quick=False),
        Case("fuzz-config-garbage", yaml_garbage, "error", ("g.yaml",), quick=False),
    ]


def _cli_error_cases(ctx: Ctx) -> list[Case]:
    """Every row of tests/test_cli_errors.py, with its files built as its fixture builds them."""
    import numpy as np
    import torch

    import test_cli_errors as t
    from hybrid.checkpoint import FORMAT

    root = ctx.work / "cli-errors"
    root.mkdir()
    f = {"tmp": root, "ckpt": ctx.ckpt, "file": root / "a-file.txt", "seq": ctx.seq}
    f["file"].write_text("not a folder\n")
    (root / "bad.yaml").write_text("data:\n  window: [1, 2\n  camera_height: 3\n")
    (root / "dup.yaml").write_text("train:\n  epochs: 3\n  epochs: 5\n")
    f["bad_yaml"], f["dup_yaml"] = root / "bad.yaml", root / "dup.yaml"
    f["random_pt"] = root / "random.pt"
    f["random_pt"].write_bytes(np.random.default_rng(0).bytes(4096))
    f["evil_pt"] = hostile.evil_pickle(root / "evil.pt", root / "PAYLOAD-RAN")
    f["noconfig_pt"] = root / "noconfig.pt"
    torch.save({"format": FORMAT, "model": {}}, f["noconfig_pt"])
    payload = torch.load(ctx.ckpt, weights_only=True)
    del payload["epoch"]
    f["noepoch_pt"] = root / "noepoch.pt"
    torch.save(payload, f["noepoch_pt"])
    f["run"] = root / "earlier-run"
    f["run"].mkdir()
    (f["run"] / "last.pt").write_bytes(b"an earlier run's checkpoint")
    for name, edit in t._SEQ_EDITS.items():
        dst = root / f"seq-{name}" / ctx.seq.name
        shutil.copytree(ctx.seq, dst)
        edit(dst)
        f[f"seq_{name}"] = dst
    fill = {k: str(v) for k, v in f.items()}
    cases = []
    for name, argv, words in t.CASES:
        if "cuda" in argv and torch.cuda.is_available():
            continue  # valid on a machine with a GPU
        args = [a.format(**fill) for a in argv]
        out = Path(args[args.index("--out") + 1]) if "--out" in args else None
        cases.append(Case(f"cli-errors:{name}", lambda c, d, m, a=args, o=out: (a, o), "error",
                          tuple(w.format(**fill) for w in words), quick=False))
    return cases


def CASES(ctx: Ctx) -> list[Case]:  # noqa: N802 (the list of cases, built for one context)
    return _issue_cases() + _fuzz_cases() + _cli_error_cases(ctx)
