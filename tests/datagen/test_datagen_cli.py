"""`datagen` end to end on the real embedded default (procedural renderer): the CLI, byte-identical
rebuilds, workers, SIGKILL + resume, two ranks, inspect/preview, and one-line exit-2 errors."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np
import pytest

from datagen.cli import main as datagen_main
from slotnet.shardio import iter_tar_samples
from slotnet.triplets import decode_triplet

PY = sys.executable
TASK = "egg in egg carton"
# explicit backends = what auto picks on the embedded default, without probing the generative ones
FAST = ["source.backend=procedural", "removal.backend=oracle", "prompts.backend=template", "outpaint.backend=procedural",
        "canvas.size=128", "source.size=128", "seed=0"]


def env(**extra: str) -> dict[str, str]:
    e = {k: v for k, v in os.environ.items() if k not in ("RANK", "WORLD_SIZE", "LOCAL_RANK", "SLURM_PROCID", "SLURM_NTASKS")}
    e.update(extra)
    return e


def datagen(*args: str, **extra: str) -> subprocess.CompletedProcess:
    return subprocess.run([PY, "-m", "datagen", *args], capture_output=True, text=True, env=env(**extra), timeout=300)


def shard_bytes(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(out.glob("*.tar"))}


def samples_by_key(out: Path) -> dict[str, dict]:
    """key -> sample of a build, without ``__url__`` (the shard path), so two folders compare equal."""
    manifest = json.loads((out / "manifest.json").read_text())
    return {s["__key__"]: {k: v for k, v in s.items() if k != "__url__"}
            for shard in manifest["shards"] for s in iter_tar_samples(out / shard["name"])}


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One uninterrupted build with the FAST config and many small shards."""
    out = tmp_path_factory.mktemp("ref") / "out"
    proc = datagen("build", "--task", TASK, "--out", str(out), "--no-progress", "num_sources=5", "per_slot=2",
                   "shards.max_samples=8", "splits.val=0.2", "splits.test=0.2", *FAST)
    assert proc.returncode == 0, proc.stderr
    return out


def test_the_documented_command_end_to_end(tmp_path: Path) -> None:
    """`datagen build --task "egg in egg carton"` with auto backends, then inspect and preview."""
    out = tmp_path / "D"
    proc = subprocess.run([str(Path(PY).parent / "datagen"), "build", "--task", TASK, "--out", str(out),
                           "num_sources=3", "per_slot=2", "seed=0", "canvas.size=128"],
                          capture_output=True, text=True, env=env(), timeout=300)
    assert proc.returncode == 0, proc.stderr
    summary = proc.stdout.strip().splitlines()
    assert len(summary) == 1 and "triplets" in summary[0] and "shards" in summary[0] and "triplets/s" in summary[0]
    assert str(out.resolve()) in summary[0]
    assert "removal: auto -> oracle" in proc.stderr and "outpaint: auto -> procedural" in proc.stderr
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["triplets"] > 0 and manifest["backends"]["removal"]["name"] == "oracle"
    assert manifest["triplets"] == sum(s["count"] for s in manifest["shards"])
    for raw in samples_by_key(out).values():
        assert set(raw) == {"__key__", "start.jpg", "end.jpg", "mask.png", "objmask.png", "json"}
        trip = decode_triplet(raw)
        assert trip.start.shape == trip.end.shape == (128, 128, 3)
        mask = cv2.imdecode(np.frombuffer(raw["mask.png"], np.uint8), cv2.IMREAD_UNCHANGED)
        assert mask.ndim == 2 and set(np.unique(mask)) <= {0, 255} and mask.any()
        # the defaults: a style per sample and camera effects on both frames (exact start == end
        # outside the change, in the plain style, is tests/datagen/test_pipeline.py's)
        assert trip.meta["style"] in ("removal", "video")
        assert all("photometric_jitter" in trip.meta["camera"][frame] for frame in ("start", "end"))
        assert trip.meta["task"] == TASK and "matrix" in trip.meta["transform"]
    proc = datagen("inspect", str(out), "--decode")
    assert proc.returncode == 0 and f"{manifest['triplets']} triplets" in proc.stdout, proc.stderr
    proc = datagen("preview", str(out), "--out", str(tmp_path / "sheet.png"), "--count", "3", "--tile", "64")
    assert proc.returncode == 0, proc.stderr
    assert cv2.imread(str(tmp_path / "sheet.png")).shape == (3 * 64, 3 * 64, 3)


def test_same_command_twice_and_with_two_workers_gives_identical_bytes(reference: Path, tmp_path: Path) -> None:
    again = tmp_path / "again"
    proc = datagen("build", "--task", TASK, "--out", str(again), "--no-progress", "num_sources=5", "per_slot=2",
                   "shards.max_samples=8", "splits.val=0.2", "splits.test=0.2", *FAST)
    assert proc.returncode == 0, proc.stderr
    assert (again / "manifest.json").read_bytes() == (reference / "manifest.json").read_bytes()
    ref = shard_bytes(reference)
    assert len(ref) >= 3 and shard_bytes(again) == ref
    manifest = json.loads((reference / "manifest.json").read_text())
    assert {s["split"] for s in manifest["shards"]} == {"train", "val", "test"}
    sources = [set(s["sources"]) for s in manifest["shards"]]
    assert sum(len(s) for s in sources) == len(set().union(*sources)) == 5  # no source in two shards/splits
    workers = tmp_path / "workers"
    proc = datagen("build", "--task", TASK, "--out", str(workers), "--no-progress", "num_sources=5", "per_slot=2",
                   "shards.max_samples=8", "splits.val=0.2", "splits.test=0.2", "workers=2", *FAST)
    assert proc.returncode == 0, proc.stderr
    assert shard_bytes(workers) == ref


def test_sigkill_mid_build_then_resume_gives_the_uninterrupted_result(reference: Path, tmp_path: Path) -> None:
    out = tmp_path / "killed"
    cmd = [PY, "-m", "datagen", "build", "--task", TASK, "--out", str(out), "--no-progress", "num_sources=5", "per_slot=2",
           "shards.max_samples=8", "splits.val=0.2", "splits.test=0.2", *FAST]
    proc = subprocess.Popen(cmd, env=env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and len(list(out.glob("*.tar"))) < 1 and proc.poll() is None:
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    done = set(shard_bytes(out))
    assert 1 <= len(done) < len(shard_bytes(reference)), "the kill must land mid-build"
    assert not (out / "manifest.json").exists()
    resumed = datagen("build", "--task", TASK, "--out", str(out), "--no-progress", "num_sources=5", "per_slot=2",
                      "shards.max_samples=8", "splits.val=0.2", "splits.test=0.2", *FAST)
    assert resumed.returncode == 0, resumed.stderr
    assert "kept" in resumed.stdout
    assert shard_bytes(out) == shard_bytes(reference)
    assert (out / "manifest.json").read_bytes() == (reference / "manifest.json").read_bytes()
    assert not list(out.glob("*.tmp"))


def test_two_ranks_from_env_write_disjoint_shards_whose_union_is_the_one_process_build(reference: Path, tmp_path: Path) -> None:
    out = tmp_path / "ranks"
    args = ["build", "--task", TASK, "--out", str(out), "--no-progress", "num_sources=5", "per_slot=2",
            "shards.max_samples=8", "splits.val=0.2", "splits.test=0.2", *FAST]
    procs = [subprocess.Popen([PY, "-m", "datagen", *args], env=env(RANK=str(r), WORLD_SIZE="2"),
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for r in (0, 1)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    names = sorted(p.name for p in out.glob("*.tar"))
    assert {n.split("-")[1] for n in names} == {"000", "001"}
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["world_size"] == 2 and sorted(s["name"] for s in manifest["shards"]) == names
    assert samples_by_key(out) == samples_by_key(reference)


def test_a_different_config_is_refused_and_nothing_is_lost(reference: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    before = shard_bytes(reference)
    code = datagen_main(["build", "--task", TASK, "--out", str(reference), "--no-progress", "num_sources=5", "per_slot=3",
                         "shards.max_samples=8", "splits.val=0.2", "splits.test=0.2", *FAST])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and err[-1].startswith("error: --out") and "different config" in err[-1] and "--overwrite" in err[-1]
    assert shard_bytes(reference) == before


@pytest.mark.parametrize("argv, needle", [
    (["build", "--task", "egg in egg cartn", "--out", "{tmp}/o"], "close matches: 'egg in egg carton'"),
    (["build", "--task", TASK, "--out", "{tmp}/o", "removal.backend=sdxxl"], "unknown removal.backend 'sdxxl'"),
    (["build", "--task", TASK, "--out", "{tmp}/o", "canvas.sise=64"], "unknown config key 'canvas.sise'"),
    (["build", "--task", TASK, "--out", "{tmp}/o", "num_sources=many"], "num_sources must be int"),
    (["build", "--task", TASK, "--out", "{tmp}/file.txt/o"], "file.txt is not a folder"),
    (["build", "--task", TASK, "--out", "{tmp}/o", "ranks.timeout_s=0"], "ranks.timeout_s must be in (0, inf]"),
    (["build", "--task", TASK, "--out", "{tmp}/o", "ranks.timeout_s=soon"], "ranks.timeout_s must be int"),
    (["build", "--task", TASK, "--out", "{tmp}/o", "per_slot=0"], "per_slot must be in [1, inf]"),
    (["build", "--task", TASK, "--out", "{tmp}/o", "--source", "flickr"], "use procedural or coco:FILE"),
    (["inspect", "{tmp}/nothing"], "not a datagen output folder"),
    (["build", "--out", "{tmp}/o"], "--task"),
])
def test_bad_input_is_one_line_and_exit_2(argv: list[str], needle: str, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    (tmp_path / "file.txt").write_text("a file, not a folder")
    try:
        code = datagen_main(argv)
    except SystemExit as exit_:  # argparse usage errors
        code = exit_.code
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("error:") and needle in err[0], err
    assert not (tmp_path / "o" / "manifest.json").exists()


def test_inspect_reports_a_truncated_shard_in_one_line_with_exit_2(reference: Path, tmp_path: Path) -> None:
    import shutil

    broken = tmp_path / "broken"
    shutil.copytree(reference, broken)
    shard = sorted(broken.glob("*.tar"))[0]
    shard.write_bytes(shard.read_bytes()[:3000])
    proc = datagen("inspect", str(broken))
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and shard.name in lines[0] and "truncated" in lines[0], proc.stderr
    ok = datagen("inspect", str(reference))
    assert ok.returncode == 0 and "OK" in ok.stdout


def test_backends_lists_every_stage_with_reasons(capsys: pytest.CaptureFixture) -> None:
    assert datagen_main(["backends"]) == 0
    out = capsys.readouterr().out
    assert "removal: auto -> oracle" in out and "outpaint: auto -> procedural" in out
    assert "no  sdxl" in out and "removal.model" in out  # a generative backend says why it cannot run


def test_webdataset_reads_the_shards(reference: Path) -> None:
    import webdataset as wds

    shard = sorted(reference.glob("train-*.tar"))[0]
    keys = [s["__key__"] for s in wds.WebDataset(str(shard), shardshuffle=False)]
    assert keys == [s["__key__"] for s in iter_tar_samples(shard)] and keys


def test_preview_and_inspect_of_a_corrupt_shard_are_one_line_errors_naming_it(reference: Path, tmp_path: Path) -> None:
    import hashlib
    import shutil

    broken = tmp_path / "broken"
    shutil.copytree(reference, broken)
    shard = sorted(broken.glob("*.tar"))[0]
    data = bytearray(shard.read_bytes())
    data[100:300] = b"x" * 200  # the first member's tar header: "invalid header"
    shard.write_bytes(bytes(data))
    proc = datagen("preview", str(broken), "--out", str(tmp_path / "sheet.png"), "--count", "50")
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and lines[0].startswith("error:"), proc.stderr
    assert shard.name in lines[0] and "corrupt" in lines[0]
    # a manifest that agrees with the damaged bytes: inspect gets past the sha256 check to the tar itself
    manifest = json.loads((broken / "manifest.json").read_text())
    entry = next(e for e in manifest["shards"] if e["name"] == shard.name)
    entry.update(bytes=len(data), sha256=hashlib.sha256(bytes(data)).hexdigest())
    (broken / "manifest.json").write_text(json.dumps(manifest))
    proc = datagen("inspect", str(broken))
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and shard.name in lines[0] and "corrupt" in lines[0], proc.stderr


def test_out_is_created_like_mkdir_p_and_the_manifest_has_versions_without_importing_torch(tmp_path: Path) -> None:
    """The README's `--out data/slots` on a fresh clone; versions come from package metadata."""
    import importlib.metadata

    code = ("import sys; from datagen.cli import main; rc = main(sys.argv[1:]); "
            "print('imported:', sorted(m for m in ('torch', 'webdataset') if m in sys.modules)); sys.exit(rc)")
    proc = subprocess.run([PY, "-c", code, "build", "--task", TASK, "--out", "new/nested/dir", "--no-progress",
                           "num_sources=2", "per_slot=1", *FAST], cwd=tmp_path, capture_output=True, text=True, env=env(), timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "imported: []" in proc.stdout  # webdataset (and torch with it) cost ~1.2 s per build
    manifest = json.loads((tmp_path / "new" / "nested" / "dir" / "manifest.json").read_text())
    assert manifest["triplets"] > 0
    versions = manifest["versions"]
    assert versions["numpy"] == np.__version__ and versions["cv2"] == cv2.__version__
    assert versions["webdataset"] == importlib.metadata.version("webdataset")
    assert versions["yaml"] == importlib.metadata.version("PyYAML") and versions["datagen"]


@pytest.fixture
def started() -> Iterator[list[subprocess.Popen]]:
    """Processes a test starts; any still running at the end are killed (a failed test leaves none behind)."""
    procs: list[subprocess.Popen] = []
    yield procs
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def test_a_rank_killed_with_sigkill_makes_rank_0_fail_in_one_line_and_a_rerun_resumes(
        tmp_path: Path, started: list[subprocess.Popen]) -> None:
    """Rank 1 dies without a word (SIGKILL): rank 0 stops when its heartbeat is ranks.timeout_s old."""
    timeout_s = 5
    args = ["build", "--task", TASK, "--no-progress", "num_sources=6", "per_slot=2", "shards.max_samples=4",
            "splits.val=0", "splits.test=0", f"ranks.timeout_s={timeout_s}", *FAST]

    def launch(out: Path, rank: int) -> subprocess.Popen:
        started.append(subprocess.Popen([PY, "-m", "datagen", *args, "--out", str(out)], env=env(RANK=str(rank), WORLD_SIZE="2"),
                                        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
        return started[-1]

    def both(out: Path) -> None:
        procs = [launch(out, r) for r in (0, 1)]
        outs = [p.communicate(timeout=300) for p in procs]
        assert [p.returncode for p in procs] == [0, 0], outs

    reference = tmp_path / "reference"
    both(reference)
    rank1_shards = sorted(p.name for p in reference.glob("*-001-*.tar"))
    assert len(rank1_shards) >= 2

    out = tmp_path / "killed"
    rank0, rank1 = launch(out, 0), launch(out, 1)
    heartbeat = out / ".datagen" / "ranks" / "1.heartbeat"
    deadline = time.time() + 120
    while time.time() < deadline and not heartbeat.is_file() and rank1.poll() is None:
        time.sleep(0.005)
    rank1.kill()  # SIGKILL: no failure marker, no last words
    rank1.communicate()
    killed_at = time.monotonic()
    assert rank1.returncode == -signal.SIGKILL
    assert sorted(p.name for p in out.glob("*-001-*.tar")) != rank1_shards, "the kill must land mid-build"
    _, stderr = rank0.communicate(timeout=120)
    waited = time.monotonic() - killed_at
    errors = [line for line in stderr.splitlines() if line.startswith("error:")]
    assert rank0.returncode == 2 and "Traceback" not in stderr, stderr
    assert errors == [f"error: rank 1 sent no heartbeat for {timeout_s} s ({heartbeat}, ranks.timeout_s); "
                      "rerun the same command to resume"], stderr
    assert waited < timeout_s + 30
    assert not (out / "manifest.json").exists()

    both(out)  # the same command again, both ranks: resumes
    assert shard_bytes(out) == shard_bytes(reference)
    assert (out / "manifest.json").read_bytes() == (reference / "manifest.json").read_bytes()
    assert not list(out.glob("*.tmp"))


def test_overrides_may_come_before_and_after_flags(tmp_path: Path) -> None:
    # argparse alone rejects a second run of key=value after a flag ("unrecognized arguments")
    out = tmp_path / "mixed"
    code = datagen_main(["build", "--task", TASK, "--out", str(out), "num_sources=1", "--no-progress", "per_slot=1",
                         "canvas.size=64"])
    assert code == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["config"]["num_sources"] == 1 and manifest["config"]["per_slot"] == 1
    assert manifest["config"]["canvas"]["size"] == 64
