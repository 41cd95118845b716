#!/usr/bin/env python3
"""Render deploy/k8s/sweep.yaml.in: a sweep on Kubernetes, each setting written once.

The shard count goes to the Indexed Job's ``completions``, ``parallelism``
and ``--shards``; the storage class to the claim; the sweep id to every
name, the output folder and both ``--sweep-id`` options; the spec file into
a ConfigMap. Prints the manifests on stdout (``| kubectl apply -f -``).

    python3 deploy/k8s/render.py --shards 16 --storage-class nfs-client \\
        --image registry.example/quadpipe/orchestrator:0.1.0 > sweep.yaml
"""

from __future__ import annotations

import argparse
import datetime
import re
import string
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
TEMPLATE = HERE / "sweep.yaml.in"
DEFAULT_SPEC = HERE.parent.parent / "sweeps" / "robustness.toml"
# A DNS label (RFC 1123), short enough for `quadpipe-merge-` before it.
SWEEP_ID = re.compile(r"^[a-z0-9]([-a-z0-9]{0,40}[a-z0-9])?$")
STORAGE_CLASS = re.compile(r"^[a-z0-9]([-a-z0-9.]{0,251}[a-z0-9])?$")


def positive(text: str) -> int:
    """An integer above zero (argparse type)."""
    n = int(text)
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, not {n}")
    return n


def parse(argv: list[str]) -> argparse.Namespace:
    """The command line."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--shards", type=positive, default=16, help="number of shards (pods of the Indexed Job)")
    p.add_argument("--parallelism", type=positive, help="pods at once (default: --shards)")
    p.add_argument("--storage-class", required=True, help="storage class of the ReadWriteMany claim")
    p.add_argument("--storage", default="1Gi", help="size of the claim")
    p.add_argument("--image", default="quadpipe/orchestrator:0.1.0", help="the image the Dockerfile builds")
    p.add_argument("--spec", type=Path, default=DEFAULT_SPEC, help="the sweep spec (TOML)")
    p.add_argument("--sweep-id", help="a DNS label (default: sweep-<UTC time>)")
    p.add_argument("--cpus", type=positive, default=2, help="CPUs (and --jobs) of each sweep pod")
    p.add_argument("--backoff-limit", type=positive, default=4, help="pod retries of the sweep Job")
    p.add_argument(
        "--merge-wait-s", type=positive, default=3 * 3600, help="how long the merge waits for the shards"
    )
    a = p.parse_args(argv)
    if a.sweep_id is None:
        a.sweep_id = datetime.datetime.now(datetime.timezone.utc).strftime("sweep-%Y%m%d-%H%M%S")
    if not SWEEP_ID.match(a.sweep_id):
        p.error(f"--sweep-id {a.sweep_id!r}: lower-case letters, digits and '-', at most 42")
    if not STORAGE_CLASS.match(a.storage_class):
        p.error(f"--storage-class {a.storage_class!r}: not a Kubernetes object name")
    return a


def render(a: argparse.Namespace) -> str:
    """The manifests for the options `a`."""
    spec = a.spec.read_text(encoding="utf-8")
    indented = "\n".join(("    " + line).rstrip() for line in spec.splitlines())
    values = {
        "shards": a.shards,
        "parallelism": a.parallelism or a.shards,
        "storage_class": a.storage_class,
        "storage": a.storage,
        "image": a.image,
        "sweep_id": a.sweep_id,
        "cpus": a.cpus,
        "backoff_limit": a.backoff_limit,
        "merge_wait_s": a.merge_wait_s,
        # The Job's own deadline: the wait, then time to merge.
        "merge_deadline_s": a.merge_wait_s + 1800,
        "spec_toml": indented,
    }
    return string.Template(TEMPLATE.read_text(encoding="utf-8")).substitute(values)


def main(argv: list[str]) -> int:
    """Print the manifests."""
    sys.stdout.write(render(parse(argv)))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
