"""A record's commit says "-dirty" for changed code, not for the run records the suite writes itself."""

import subprocess

import pytest

from bench import provenance


def _git(root, *args):
    subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@t", *args], cwd=root, check=True,
                   capture_output=True)


@pytest.fixture
def repo(tmp_path):
    (tmp_path / "records").mkdir()
    (tmp_path / "records" / "records.jsonl").write_text("{}\n")
    (tmp_path / "code.py").write_text("x = 1\n")
    _git(tmp_path, "init", "-q")
    _git(tmp_path, "add", ".")
    _git(tmp_path, "commit", "-q", "-m", "init")
    return tmp_path


def test_a_clean_checkout_names_its_commit(repo):
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=repo, capture_output=True, text=True).stdout.strip()
    assert provenance.describe_commit(repo) == head


def test_changed_records_do_not_make_the_commit_dirty(repo):
    (repo / "records" / "records.jsonl").write_text("{}\n{}\n")
    assert not provenance.describe_commit(repo).endswith("-dirty")


def test_changed_code_makes_the_commit_dirty(repo):
    (repo / "code.py").write_text("x = 2\n")
    assert provenance.describe_commit(repo).endswith("-dirty")


def test_outside_a_repository_the_commit_is_unknown(tmp_path):
    assert provenance.describe_commit(tmp_path) == "unknown"


def test_a_record_names_the_machine_whose_kernels_made_its_floats():
    from bench.harness import make_specs, run_one

    record = run_one(make_specs(["random"], ["toy-switching"], [0], "smoke")[0])
    machine = record.info["machine"]
    assert machine == provenance.machine() and machine["arch"] and "cpu" in machine
    assert machine.get("torch_cpu_capability") in (None, "DEFAULT", "AVX2", "AVX512", "ZVECTOR", "VSX", "NO AVX")
    # and its speed, which decides how many iterations a wall-clock fit budget buys
    assert isinstance(machine["speed_probe_ms"], float) and 0 < machine["speed_probe_ms"] < 10_000
