"""``bench report`` and ``bench show --dot/--png`` on small record fixtures; the leaderboard's
columns are all documented."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest
from test_plots import FSM, fixture_records, record

from bench import leaderboard, records, report
from bench.cli import main
from methods.swmpo.render import to_dot

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("report") / "results"
    for r in fixture_records():
        records.append(r, folder)
    return folder


@pytest.fixture(scope="module")
def written(results) -> tuple[Path, Path]:
    """The report written twice, into two folders."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(shutil, "which", lambda name: None)  # the same FSM renderer on every machine
        return report.write(results, results.parent / "a"), report.write(results, results.parent / "b")


def test_report_is_written_with_its_figures_and_is_deterministic(written):
    first, second = written
    text = first.read_text()
    assert first.name == "report.md" and text == second.read_text()
    for heading in ("# ModeBench report", "## Mode identification", "## Control", "## Figures", "## Failed runs",
                    "## Provenance"):
        assert f"\n{heading}\n" in f"\n{text}", heading
    links = re.findall(r"!\[[^]]*\]\(([^)]+)\)", text)
    assert len(links) == 7 and all((first.parent / link).stat().st_size > 5_000 for link in links)
    # A configuration has its own row, with the id the figures label it by.
    assert re.search(r"\| pointmass \| hmm \| quick \| [0-9a-f]{8} \|  \| decode=filter \|  \| 1 \| 0 \|", text)
    assert "`random-pointmass-s7-defaul` | ValueError: boom |" in text
    assert "- `abc123`: 33" in text and "| numpy | 2.4.6 (33) |" in text
    assert "| pointmass | oracle | modes | quick | 0-2 | 3 | 0 | 33.0 s |" in text


def test_report_rows_are_the_leaderboards(results, written):
    text = written[0].read_text()
    for task in leaderboard.BOARDS:
        table = leaderboard.table(task, results)
        for _, row in table.iterrows():
            cells = (row["env"], row["method"], row["profile"], row["config"], row["preset"], row["settings"])
            assert "| " + " | ".join(cells) + " |" in text


def test_cli_report_and_its_errors(results, tmp_path, capsys):
    assert main(["report", "--results", str(results), "--out", str(tmp_path / "out")]) == 0
    assert (tmp_path / "out" / "report.md").exists()
    assert capsys.readouterr().out.strip() == f"wrote {tmp_path / 'out' / 'report.md'}"
    assert main(["report", "--results", str(tmp_path / "empty"), "--out", str(tmp_path / "none")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no records" in err[0]
    assert not (tmp_path / "none").exists()


def test_show_prints_the_fsm_as_dot_and_renders_it(results, tmp_path, capsys):
    run_id = "swmpo-pointmass-s0-defaul"
    assert main(["show", run_id, "--results", str(results), "--dot"]) == 0
    assert capsys.readouterr().out == to_dot(FSM) + "\n"
    png = tmp_path / "fsm.png"
    assert main(["show", run_id, "--results", str(results), "--png", str(png)]) == 0
    assert png.read_bytes()[:4] == b"\x89PNG" and capsys.readouterr().out.strip() == f"wrote {png}"
    assert main(["show", "oracle-pointmass-s0", "--results", str(results), "--dot"]) == 2
    assert "has no FSM" in capsys.readouterr().err


def test_every_leaderboard_column_is_documented(tmp_path):
    folder = tmp_path / "results"
    world_model = {f"model_error_h{h}": 0.1 for h in (1, 10, 30)}
    for r in fixture_records() + [record("mbrl", "pointmass", 0, task="control", metrics={
            "final_eval_return": 1.0, "auc_eval_return": 1.0, "learn_time_s": 1.0, **world_model})]:
        records.append(r, folder)
    documented = set(re.findall(r"`([a-z0-9_]+)`", (ROOT / "leaderboards" / "README.md").read_text()))
    for task in leaderboard.BOARDS:
        columns = set(leaderboard.table(task, folder).columns)
        assert columns and columns <= documented, sorted(columns - documented)


def test_observational_envs_get_their_caveat_under_the_modes_table():
    """bipedal-hardcore (observational modes, one of the paper's envs) gets the caveat and the note
    that the paper-envs rows include it; a dynamics env, or an unknown one, gets nothing."""
    [caveat, blank] = report.observational_caveat({"bipedal-hardcore", "pointmass", "no-such-env"})
    assert caveat.startswith("Caveat: `bipedal-hardcore`'s modes are observational") and blank == ""
    assert "`paper-envs` rows include it" in caveat
    assert report.observational_caveat({"pointmass", "lidar-racing"}) == []


def test_fresh_seeds_sit_beside_the_boards_rows(results, tmp_path, capsys):
    """A configuration run on seeds no choice used gets its row beside the board's (same config id,
    whatever the label); a row with no fresh runs, or a fresh run of another config, gets none."""
    from test_plots import record

    fresh = tmp_path / "untouched"
    for seed, score in ((100, 0.5), (101, 0.7)):
        records.append(record("hmm", "pointmass", seed, metrics={"levenshtein_accuracy": score}), fresh)
    records.append(record("hmm", "pointmass", 100, settings="other", metrics={"levenshtein_accuracy": 0.1}), fresh)
    table = leaderboard.table("modes", results)
    lines = report.fresh_seeds(table, fresh)
    rows = [line for line in lines if line.startswith("| pointmass")]
    assert len(rows) == 1 and rows[0].startswith("| pointmass | hmm |  | default | 3 |")
    board = table[(table["env"] == "pointmass") & (table["method"] == "hmm") & (table["settings"] == "default")]
    mean = float(board["levenshtein_accuracy_mean"].iloc[0])
    assert rows[0].endswith(f"| 2 | 0.600 | 0.600 | 0.500 | 0.700 | {0.6 - mean:.3f} |")
    assert report.fresh_seeds(table[table["method"] == "oracle"], fresh) == []
    out = tmp_path / "report"
    assert main(["report", "--results", str(results), "--out", str(out), "--fresh", str(fresh)]) == 0
    assert "### Seeds no choice used" in (out / "report.md").read_text()
    assert main(["report", "--results", str(results), "--out", str(out), "--fresh", str(tmp_path / "none")]) == 2
    assert "--fresh" in capsys.readouterr().err


def test_rows_whose_fits_stopped_at_their_time_budget_are_listed():
    from test_plots import record

    def fit(seed, stopped, iterations, probe=None, method="rslds", budget=300.0, status="ok"):
        machine = {} if probe is None else {"speed_probe_ms": probe}
        return record(method, "salamander", seed, status=status,
                      params={"n_modes": 2, "num_iters": 20, "n_restarts": 2, "max_fit_seconds": budget},
                      info={"stopped_early": stopped, "iterations": iterations, "machine": machine},
                      metrics={"levenshtein_accuracy": 0.8})

    recs = [fit(0, True, [5]), fit(1, False, [20, 20], probe=11.0), fit(1, True, [10], probe=42.5),  # last counts
            fit(2, True, [5], status="failed"),  # a failed run has no score to qualify
            fit(0, False, [20, 20], method="slds"),  # finished every iteration: not listed
            fit(0, True, [5], method="hmm", budget=None)]  # no time budget: not listed
    table = report.time_budget_table(recs)
    assert list(table["method"]) == ["rslds"]
    row = table.iloc[0]
    assert row["n_seeds"] == 2 and row["stopped_early"] == 2
    assert row["iterations_run"] == "5-10" and row["restarts_run"] == "1-1" and row["speed_probe_ms"] == "42.5-42.5"
    lines = report.time_budget(recs)
    assert lines[0] == "### Fits stopped by their time budget" and any("| salamander | rslds" in x for x in lines)
    assert report.time_budget([fit(0, False, [20, 20])]) == []
