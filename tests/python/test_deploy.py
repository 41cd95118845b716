"""The cluster files of deploy/ and the Dockerfile.

The Kubernetes manifests, as deploy/k8s/render.py writes them, against the
API's schemas (kubernetes-validate, strict: no unknown field), with the
shard count, the storage class and the sweep id each landing everywhere
they must; the Dockerfile's paths and binaries exist in the repository.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import kubernetes_validate  # type: ignore[import-untyped]
import pytest
import yaml  # type: ignore[import-untyped]

if sys.version_info >= (3, 11):
    import tomllib
else:
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[2]
RENDER = ROOT / "deploy" / "k8s" / "render.py"
# The oldest Kubernetes the manifests are meant for, and the validator's newest.
VERSIONS = ["1.29.0", kubernetes_validate.latest_version()]


def render(*args: str) -> list[dict[str, Any]]:
    out = subprocess.run(
        [sys.executable, str(RENDER), *args], check=True, capture_output=True, text=True
    ).stdout
    return [d for d in yaml.safe_load_all(out) if d is not None]


def by_kind(docs: list[dict[str, Any]], kind: str) -> list[dict[str, Any]]:
    return [d for d in docs if d["kind"] == kind]


def container(job: dict[str, Any]) -> dict[str, Any]:
    containers: list[dict[str, Any]] = job["spec"]["template"]["spec"]["containers"]
    assert len(containers) == 1
    return containers[0]


def option(args: list[str], name: str) -> str:
    assert args.count(name) == 1, args
    return args[args.index(name) + 1]


@pytest.mark.parametrize("version", VERSIONS)
def test_the_rendered_manifests_pass_the_schemas_of_kubernetes(version: str) -> None:
    docs = render("--shards", "5", "--storage-class", "fast-rwx", "--sweep-id", "ci-check")
    assert [d["kind"] for d in docs] == ["ConfigMap", "PersistentVolumeClaim", "Job", "Job"]
    for d in docs:
        kubernetes_validate.validate(d, version, strict=True)


def test_the_validator_rejects_a_misspelled_field() -> None:
    job = by_kind(render("--storage-class", "x"), "Job")[0]
    job["spec"]["completion"] = job["spec"].pop("completions")
    with pytest.raises(kubernetes_validate.ValidationError):
        kubernetes_validate.validate(job, VERSIONS[-1], strict=True)


def test_the_shard_count_storage_class_and_sweep_id_are_written_once_and_land_everywhere() -> None:
    docs = render(
        "--shards", "7", "--storage-class", "nfs-client", "--sweep-id", "s1", "--merge-wait-s", "600"
    )
    (cm,) = by_kind(docs, "ConfigMap")
    (pvc,) = by_kind(docs, "PersistentVolumeClaim")
    sweep, merge = by_kind(docs, "Job")
    assert pvc["spec"]["storageClassName"] == "nfs-client"
    assert pvc["spec"]["accessModes"] == ["ReadWriteMany"]
    assert cm["data"]["spec.toml"] == (ROOT / "sweeps" / "robustness.toml").read_text(encoding="utf-8")
    s = sweep["spec"]
    assert s["completionMode"] == "Indexed"
    assert s["completions"] == s["parallelism"] == 7
    args = container(sweep)["args"]
    assert args[:3] == ["orchestrator", "sweep", "/spec/spec.toml"]
    assert option(args, "--shards") == "7"
    assert option(args, "--sweep-id") == "s1"
    assert option(args, "--out") == "/data/s1"
    assert "--resume" in args
    margs = container(merge)["args"]
    assert margs[:3] == ["orchestrator", "merge", "/data/s1"]
    assert option(margs, "--sweep-id") == "s1"
    assert option(margs, "--spec") == "/spec/spec.toml"
    assert option(margs, "--wait") == "600"
    assert merge["spec"]["activeDeadlineSeconds"] > 600
    assert container(sweep)["image"] == container(merge)["image"]
    for job in (sweep, merge):
        assert job["metadata"]["name"].endswith("-s1")
        volumes = job["spec"]["template"]["spec"]["volumes"]
        assert {"name": "spec", "configMap": {"name": cm["metadata"]["name"]}} in volumes
        assert {"name": "data", "persistentVolumeClaim": {"claimName": pvc["metadata"]["name"]}} in volumes


def test_parallelism_may_be_below_the_shard_count() -> None:
    sweep = by_kind(render("--shards", "9", "--parallelism", "3", "--storage-class", "x"), "Job")[0]
    assert (sweep["spec"]["completions"], sweep["spec"]["parallelism"]) == (9, 3)


@pytest.mark.parametrize("bad", [["--sweep-id", "Not_A_Label"], ["--shards", "0"], []])
def test_bad_options_are_refused(bad: list[str]) -> None:
    storage = [] if bad == [] else ["--storage-class", "x"]
    r = subprocess.run([sys.executable, str(RENDER), *storage, *bad], capture_output=True, text=True)
    assert r.returncode == 2, r.stderr


def package_manifests() -> dict[str, str]:
    """The workspace's packages: name -> the text of its Cargo.toml."""
    members = tomllib.loads((ROOT / "Cargo.toml").read_text(encoding="utf-8"))["workspace"]["members"]
    out: dict[str, str] = {}
    for m in members:
        text = (ROOT / m / "Cargo.toml").read_text(encoding="utf-8")
        out[tomllib.loads(text)["package"]["name"]] = text
    return out


def test_every_path_and_binary_of_the_dockerfile_exists() -> None:
    text = (ROOT / "Dockerfile").read_text(encoding="utf-8")
    build = re.search(r"cargo build --release --locked((?: -p [\w-]+)+)", text)
    assert build is not None
    packages = build.group(1).split()[1::2]
    manifests = package_manifests()
    bins: set[str] = set()
    for p in packages:
        assert p in manifests, (p, sorted(manifests))
        bins |= set(re.findall(r'\[\[bin\]\]\s*name = "([\w-]+)"', manifests[p]))
    copies = re.findall(r"^COPY (.+?)\s*\n(?!\s)", text.replace("\\\n", " "), flags=re.M)
    assert copies
    for line in copies:
        parts = line.split()
        sources, dest = parts[:-1], parts[-1]
        assert dest.startswith("/") or sources == ["."], line
        if sources[0].startswith("--from=build"):
            for src in sources[1:]:
                assert src.startswith("/src/target/release/"), src
                assert src.rsplit("/", 1)[1] in bins, (src, bins)
        else:
            for src in sources:
                assert src == "." or (ROOT / src).exists(), src
    # The runtime finds the stage binaries beside the orchestrator, and the font at this path.
    assert {"orchestrator", "plant", "estimator", "controller"} <= bins
    assert "fonts-dejavu-core" in text
    assert "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf" in text
