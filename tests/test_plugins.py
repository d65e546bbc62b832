"""Plugins (entry points), one-off method classes by path, and the Python API (issue 31).

The example plugin ``examples/modebench-kmeans`` is installed into a temporary folder put on
``PYTHONPATH`` of subprocesses, so this process's registries stay as the rest of the test suite
sees them. The fast tier lays it out as pip would (its package and a dist-info whose entry points
are read from its pyproject: no build backend, no index); a slow test checks that a real
``pip install`` gives the same entry points.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from bench import api, paths, plugins
from bench.hparams import split_overrides
from bench.registry import BUILTIN, Registry, UnknownIdError
from bench.specs import MethodSpec
from methods import METHODS
from methods.reference import RandomModes

ROOT = Path(__file__).resolve().parent.parent
PLUGIN = ROOT / "examples" / "modebench-kmeans"
CLASS_PATH = "modebench_kmeans.kmeans:KMeansModes"


# -- entry points, in process, on a registry of their own ----------------------------------------

@dataclass
class FakeDist:
    name: str


@dataclass
class FakeEntryPoint:
    name: str
    target: Any
    dist: FakeDist | None = None

    def load(self) -> Any:
        if isinstance(self.target, Exception):
            raise self.target
        return self.target


def test_plugins_register_under_their_distribution_and_a_broken_one_is_one_warning(caplog):
    registry: Registry[MethodSpec] = Registry("method")
    registry.register(MethodSpec("builtin", "x:Y"))

    def good():
        registry.register(MethodSpec("good", "good_pkg:Good"))

    def half():  # registers one spec, then fails: nothing of it may stay
        registry.register(MethodSpec("half-done", "half_pkg:Half"))
        registry.register(MethodSpec("builtin", "half_pkg:Clash"))

    found = [FakeEntryPoint("good", good, FakeDist("good-dist")),
             FakeEntryPoint("missing", ModuleNotFoundError("No module named 'gone'\nsecond line"), FakeDist("gone")),
             FakeEntryPoint("half", half, FakeDist("half-dist"))]
    with caplog.at_level("WARNING", logger="bench.plugins"):
        failed = plugins.load(registry, plugins.METHOD_GROUP, found)
    assert failed == ["missing", "half"]
    assert registry.ids() == ["builtin", "good"]
    assert registry.origin_of("builtin") == BUILTIN and registry.origin_of("good") == "good-dist"
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 2 and all("\n" not in line for line in lines)
    assert "'missing'" in lines[0] and "gone" in lines[0] and "ModuleNotFoundError" in lines[0]
    assert "'half'" in lines[1] and "DuplicateIdError" in lines[1]


def test_a_class_path_resolves_without_being_listed():
    spec = METHODS.spec("methods.reference:RandomModes")
    assert spec.entry_point == "methods.reference:RandomModes" and spec.capabilities == ("modes",)
    assert "methods.reference:RandomModes" not in METHODS and "methods.reference:RandomModes" not in METHODS.ids()
    with pytest.raises(UnknownIdError, match="cannot load it"):
        METHODS.spec("no_such_module:Thing")
    with pytest.raises(UnknownIdError, match="is not a method class"):
        METHODS.spec("bench.api:run")
    with pytest.raises(UnknownIdError, match="did you mean 'hmm'"):
        METHODS.spec("hmmm")  # a plain id is not resolved as a path


def test_set_targets_a_method_given_by_its_class_path():
    per = split_overrides({"k": 1, "pkg.mod:Cls.k": 2, "hmm.n_iter": 3}, ["pkg.mod:Cls", "hmm"])
    assert per == {"pkg.mod:Cls": {"k": 2}, "hmm": {"k": 1, "n_iter": 3}}


def test_method_objects_become_their_id_and_params():
    assert api.method_entry(RandomModes(stickiness=0.5, seed=7)) == ("random", {"n_modes": None, "stickiness": 0.5})
    assert api.method_entry(RandomModes) == ("random", {})
    assert api.method_entry("methods.reference:RandomModes") == ("methods.reference:RandomModes", {})

    class Local(RandomModes):
        pass

    with pytest.raises(ValueError, match="top level of a module"):
        api.method_entry(Local())


def test_an_object_s_params_are_what_the_run_records():
    specs = api.plan([RandomModes(stickiness=0.5)], ["pointmass"], seeds=[0, 1], profile="smoke")
    assert [s.seed for s in specs] == [0, 1]
    assert all(s.method == "random" and s.params["stickiness"] == 0.5 for s in specs)
    # --set (overrides) still wins over the object
    specs = api.plan([RandomModes(stickiness=0.5)], ["pointmass"], 1, "smoke", overrides={"random.stickiness": 0.25})
    assert specs[0].params["stickiness"] == 0.25


def test_an_installed_package_writes_to_the_working_directory(monkeypatch, tmp_path):
    assert paths.in_checkout() and paths.leaderboard_dir() == ROOT / "leaderboards"
    monkeypatch.setattr(paths, "SOURCE_ROOT", tmp_path / "site-packages")
    assert paths.leaderboard_dir() == Path("leaderboards") and paths.perf_history_dir() == Path("records/perf")
    monkeypatch.setenv("MODEBENCH_LEADERBOARDS", str(tmp_path / "boards"))
    monkeypatch.setenv("MODEBENCH_RESULTS", str(tmp_path / "res"))
    assert paths.leaderboard_dir() == tmp_path / "boards" and paths.results_dir() == tmp_path / "res"


def test_bench_leaderboard_is_callable(tmp_path):
    import bench

    assert bench.leaderboard(tmp_path).empty and bench.run is api.run
    with pytest.raises(ValueError, match="unknown task"):
        bench.leaderboard(tmp_path, task="nope")


# -- the example plugin, installed, through the CLI and the API ----------------------------------

def install_plugin(site: Path) -> Path:
    """The example plugin as ``pip install --target site`` lays it out: its package, and a
    dist-info whose ``entry_points.txt`` holds its pyproject's entry points. Returns the dist-info."""
    project = tomllib.loads((PLUGIN / "pyproject.toml").read_text())["project"]
    shutil.copytree(PLUGIN / "modebench_kmeans", site / "modebench_kmeans")
    dist = site / f"modebench_kmeans-{project['version']}.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {project['name']}\nVersion: {project['version']}\n")
    (dist / "entry_points.txt").write_text("".join(
        f"[{group}]\n" + "".join(f"{name} = {value}\n" for name, value in points.items()) + "\n"
        for group, points in project["entry-points"].items()))
    return dist


@pytest.fixture(scope="module")
def plugin_site(tmp_path_factory) -> Path:
    site = tmp_path_factory.mktemp("plugin") / "site"
    install_plugin(site)
    return site


@pytest.mark.slow
def test_pip_installs_the_example_plugin_with_those_entry_points(tmp_path):
    pytest.importorskip("setuptools", minversion="70.1")  # builds a wheel without the wheel package
    from importlib.metadata import Distribution

    source = shutil.copytree(PLUGIN, tmp_path / "src")  # pip builds in the source tree: not the checkout's
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation", "--no-index",
                    "--target", str(tmp_path / "pip"), str(source)], check=True, capture_output=True, timeout=300)
    (installed,) = (tmp_path / "pip").glob("*.dist-info")
    ours = install_plugin(tmp_path / "ours")

    def points(path: Path) -> set:
        return {(p.group, p.name, p.value) for p in Distribution.at(path).entry_points}

    assert points(installed) == points(ours) and len(points(ours)) == 2
    assert (tmp_path / "pip" / "modebench_kmeans" / "kmeans.py").is_file()


def python(*args: str, site: Path, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=600)


def test_a_broken_plugin_is_one_warning_line(tmp_path):
    dist = tmp_path / "site" / "broken_plugin-1.0.dist-info"
    dist.mkdir(parents=True)
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: broken-plugin\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[modebench.methods]\nbroken = no_such_module_xyz:register\n")
    proc = python("-m", "bench.cli", "list", "methods", site=tmp_path / "site", cwd=tmp_path)
    assert proc.returncode == 0 and "hmm" in proc.stdout
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "'broken'" in lines[0] and "broken-plugin" in lines[0], proc.stderr


def test_the_example_plugin_runs_through_the_cli_and_the_api(plugin_site, tmp_path):
    results = tmp_path / "results"
    listed = python("-m", "bench.cli", "list", "methods", "--json", site=plugin_site, cwd=tmp_path)
    assert {"id": "kmeans", "origin": "modebench-kmeans"}.items() <= \
        next(m for m in json.loads(listed.stdout) if m["id"] == "kmeans").items(), listed.stderr
    envs = python("-m", "bench.cli", "list", "envs", site=plugin_site, cwd=tmp_path).stdout
    assert any(line.split()[0] == "corridor" and "modebench-kmeans" in line for line in envs.splitlines())

    # A one-off class by its path, on a suite env.
    cli = python("-m", "bench.cli", "run", "--method", CLASS_PATH, "--env", "pointmass", "--profile", "smoke",
                 "--seed", "0", "--results", str(results), site=plugin_site, cwd=tmp_path)
    assert cli.returncode == 0, cli.stderr
    assert f"ok     {CLASS_PATH}-pointmass-s0-" in cli.stdout

    # A method object on the plugin's env, two seeds on two worker processes, then the board.
    script = textwrap.dedent(f"""
        import json, bench
        from modebench_kmeans.kmeans import KMeansModes
        records = bench.run(methods=[KMeansModes(n_init=2)], envs=["corridor"], seeds=2, profile="smoke",
                            results={str(results)!r}, workers=2)
        board = bench.leaderboard({str(results)!r})
        print(json.dumps({{"records": [[r.method, r.status, r.params] for r in records],
                          "board": board[["env", "method", "n_seeds"]].to_dict("records")}}))
    """)
    out = python("-c", script, site=plugin_site, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["records"] == [["kmeans", "ok", {"n_modes": 2, "n_init": 2}]] * 2
    assert {"env": "corridor", "method": "kmeans", "n_seeds": 2} in result["board"]
    assert {"env": "pointmass", "method": CLASS_PATH, "n_seeds": 1} in result["board"]

    # The CLI's board from the same records.
    board = python("-m", "bench.cli", "leaderboard", "--results", str(results), "--out", str(tmp_path / "boards"),
                   site=plugin_site, cwd=tmp_path)
    assert board.returncode == 0, board.stderr
    assert CLASS_PATH in (tmp_path / "boards" / "mode_id.csv").read_text()


@pytest.mark.slow
def test_the_suite_s_wheel_works_outside_the_checkout(tmp_path):
    """The wheel (not the editable install) holds the package data, runs `bench list` and a smoke run
    from a folder outside the checkout, and writes nothing inside its install folder."""
    pytest.importorskip("setuptools", minversion="70.1")
    source = shutil.copytree(ROOT, tmp_path / "src", ignore=shutil.ignore_patterns(
        ".venv", ".git", ".cache", "results", "records", "leaderboards", "*.egg-info", "__pycache__", "build"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "--no-index",
                    "-w", str(tmp_path / "dist"), str(source)], check=True, capture_output=True, timeout=300)
    (wheel,) = (tmp_path / "dist").glob("modebench-*.whl")
    site = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-index", "--target", str(site),
                    str(wheel)], check=True, capture_output=True, timeout=300)
    installed = sorted(p for p in site.rglob("*") if p.is_file() and "__pycache__" not in p.parts)
    assert site / "methods" / "hparams" / "swmpo.yaml" in installed
    work = tmp_path / "work"
    work.mkdir()
    where = python("-c", "import bench; print(bench.__file__)", site=site, cwd=work)
    assert where.stdout.strip() == str(site / "bench" / "__init__.py"), where.stderr
    listed = python("-m", "bench.cli", "list", "methods", site=site, cwd=work)
    assert listed.returncode == 0 and "swmpo" in listed.stdout, listed.stderr
    run = python("-m", "bench.cli", "run", "--method", "hmm", "--env", "toy-switching", "--profile", "smoke",
                 "--seed", "0", site=site, cwd=work)
    assert run.returncode == 0 and (work / "results" / "records.jsonl").is_file(), run.stderr
    board = python("-m", "bench.cli", "leaderboard", site=site, cwd=work)
    assert board.returncode == 0 and (work / "leaderboards" / "mode_id.csv").is_file(), board.stderr
    after = sorted(p for p in site.rglob("*") if p.is_file() and "__pycache__" not in p.parts)
    assert after == installed
