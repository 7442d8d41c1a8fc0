"""Object storage: INPUTs and OUTDIR as s3:// URLs, through s3fs, against a real S3 API on 127.0.0.1 (moto's server
mode, started here as a process; IAM enforced, so that a bucket can deny access)."""

from __future__ import annotations

import json
import os
import re
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from fleet_data import DATASET, same_tree, scanbatch

s3fs = pytest.importorskip("s3fs", reason="the s3 extra (make test installs it)")
boto3 = pytest.importorskip("boto3", reason="moto[server] brings it (make test installs it)")

MOTO = Path(sys.executable).with_name("moto_server")
DENY_SECRET = {
    "Version": "2012-10-17",
    "Statement": [
        {"Effect": "Allow", "Action": "s3:*", "Resource": "*"},
        {"Effect": "Deny", "Action": "s3:*", "Resource": ["arn:aws:s3:::secret", "arn:aws:s3:::secret/*"]},
    ],
}


@pytest.fixture(scope="module")
def s3(tmp_path_factory, dataset):
    """A moto S3 server; a user whose policy denies the bucket `secret`; the dataset in s3://fleet-in/data/. Yields
    the environment that points s3fs (and scanbatch) at it, and the server's request log."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    log = tmp_path_factory.mktemp("moto") / "requests.log"
    server = subprocess.Popen(
        [MOTO, "-H", "127.0.0.1", "-p", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=log.open("w"),
        env={**os.environ, "INITIAL_NO_AUTH_ACTION_COUNT": "3"},  # the three IAM calls below; then IAM is enforced
    )
    saved = dict(os.environ)
    try:
        endpoint = f"http://127.0.0.1:{port}"
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                time.sleep(0.05)
        admin = {"AWS_ACCESS_KEY_ID": "setup", "AWS_SECRET_ACCESS_KEY": "setup"}
        iam = boto3.client("iam", endpoint_url=endpoint, region_name="us-east-1", **_keys(admin))
        iam.create_user(UserName="fleet")
        key = iam.create_access_key(UserName="fleet")["AccessKey"]
        iam.put_user_policy(UserName="fleet", PolicyName="p", PolicyDocument=json.dumps(DENY_SECRET))
        env = {
            "AWS_ENDPOINT_URL": endpoint,
            "AWS_ACCESS_KEY_ID": key["AccessKeyId"],
            "AWS_SECRET_ACCESS_KEY": key["SecretAccessKey"],
            "AWS_DEFAULT_REGION": "us-east-1",
        }
        os.environ.update(env)
        s3fs.S3FileSystem.clear_instance_cache()
        fs = s3fs.S3FileSystem()
        for bucket in ("fleet-in", "fleet-out"):
            fs.mkdir(bucket)
        fs.put(f"{dataset}/", "fleet-in/data/", recursive=True)
        yield env, fs, log
    finally:
        os.environ.clear()
        os.environ.update(saved)
        s3fs.S3FileSystem.clear_instance_cache()
        server.terminate()
        server.wait(timeout=30)


def _keys(env: dict[str, str]) -> dict[str, str]:
    return {"aws_access_key_id": env["AWS_ACCESS_KEY_ID"], "aws_secret_access_key": env["AWS_SECRET_ACCESS_KEY"]}


def _puts(log: Path, prefix: str) -> list[str]:
    """The keys the server was sent PUTs for below ``prefix``, in the order it got them."""
    found = re.findall(r'"PUT /(\S+) HTTP', log.read_text())
    return [key.split("?")[0] for key in found if key.startswith(prefix)]


def test_from_object_storage_into_object_storage_as_a_local_run_writes_it(s3, reference, chain_file, tmp_path):
    env, fs, log = s3
    urls = ("s3://fleet-in/data/", "s3://fleet-out/clean/")
    done = scanbatch("filter", *urls, "-c", chain_file, "-j", "2", "--json", env=env)
    assert done.returncode == 0, done.stderr
    document = json.loads(done.stdout)
    assert sorted(r["input"] for r in document["recordings"]) == sorted(f"s3://fleet-in/data/{r}" for r in DATASET)
    assert sorted(r["output"] for r in document["recordings"]) == sorted(f"s3://fleet-out/clean/{r}" for r in DATASET)
    fs.invalidate_cache()
    fs.get("fleet-out/clean/", f"{tmp_path}/back/", recursive=True)
    for relative in DATASET:
        assert same_tree(reference, tmp_path / "back", relative), relative
    for bag in ("site_b/bag_sqlite", "site_b/deep/bag_mcap"):  # an object appears whole; a bag's metadata last
        puts = _puts(log, f"fleet-out/clean/{bag}/")
        assert puts[-1].endswith("/metadata.yaml") and len(puts) == 2, puts
    uploaded = _puts(log, "fleet-out/clean/site")
    rerun = scanbatch("filter", *urls, "-c", chain_file, "--json", env=env)
    assert {r["status"] for r in json.loads(rerun.stdout)["recordings"]} == {"skipped"}  # the manifest is there too
    assert _puts(log, "fleet-out/clean/site") == uploaded  # nothing uploaded again


def test_mcap_objects_are_read_in_ranges_and_bags_downloaded_first(s3, tmp_path):
    from scanbatch.fleet.storage import RemoteStore
    from scanbatch.fleet.work import _source

    store = RemoteStore("s3://fleet-in")
    staging = [tmp_path / f"staging{k}" for k in range(3)]
    for folder in staging:
        folder.mkdir()
    with _source(store, "fleet-in/data/site_a/run1.mcap", False, staging[0]) as source:
        assert not isinstance(source, str) and source.seekable() and source.read(8) == b"\x89MCAP0\r\n"
        assert list(staging[0].iterdir()) == []  # nothing downloaded: the reader asks for ranges as it goes
    with _source(store, "fleet-in/data/site_a/run2.bag", False, staging[1]) as source:
        assert Path(source).read_bytes()[:13] == b"#ROSBAG V2.0\n"
    with _source(store, "fleet-in/data/site_b/bag_sqlite", True, staging[2]) as source:
        assert sorted(p.name for p in Path(source).iterdir()) == ["bag_sqlite.db3", "metadata.yaml"]


def test_globs_work_on_urls_and_local_outdirs_take_objects(s3, reference, chain_file, tmp_path):
    env, _, _ = s3
    out = tmp_path / "out"
    patterns = ("s3://fleet-in/data/site_*/*.mcap", "s3://fleet-in/data/*/run2.bag")
    done = scanbatch("filter", *patterns, out, "-c", chain_file, "-q", env=env)
    assert done.returncode == 0, done.stderr
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == ["run1.mcap", "run2.bag"]
    assert same_tree(reference / "site_a", out, "run1.mcap") and same_tree(reference / "site_a", out, "run2.bag")


@pytest.mark.parametrize(
    "inputs, outdir, words",
    [
        (["s3://nobucket/data/"], "s3://fleet-out/x/", "s3://nobucket: no such bucket"),
        (["s3://fleet-in/data/"], "s3://nobucket/x/", "s3://nobucket: no such bucket"),
        (["s3://secret/data/"], "s3://fleet-out/y/", "s3://secret/data: access denied"),
        (["s3://fleet-in/data/"], "s3://secret/y/", "access denied"),
        (["s3://fleet-in/data/nothing/*.mcap"], "s3://fleet-out/z/", "matches nothing"),
    ],
)
def test_a_bucket_that_does_not_exist_or_denies_access_is_one_line_exit_2_before_any_work(
    s3, run_cli, chain_file, inputs, outdir, words
):
    _, fs, _ = s3  # the fixture's environment is this process's: the command runs in it (s3fs imported once)
    done = run_cli("filter", *inputs, outdir, "-c", chain_file)
    assert done.exit_code == 2 and done.stderr.count("\n") == 1, done.stderr
    assert done.stderr.startswith("scanbatch: error: ") and words in done.stderr
    fs.invalidate_cache()
    assert outdir.startswith("s3://secret") or not fs.exists(outdir.removeprefix("s3://"))  # nothing was written
