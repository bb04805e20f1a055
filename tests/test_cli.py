import json
import sys

import pytest

from psom import _cli as cli


def test_list_names_every_experiment(capsys):
    assert cli.main(["reproduce", "--list"]) == 0
    out = capsys.readouterr().out
    for name in ("fig-4.5", "table-7.1", "sect-7.3", "table-8.1"):
        assert name in out


def test_unknown_name_lists_known_ones(capsys):
    assert cli.main(["reproduce", "fig-99.9"]) == 2
    err = capsys.readouterr().err
    assert "unknown experiment(s) fig-99.9" in err and "fig-4.5" in err
    assert len(err.strip().splitlines()) == 1


def test_nothing_named(capsys):
    assert cli.main(["reproduce"]) == 2
    assert "--all" in capsys.readouterr().err


def test_unwritable_plots_dir(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert cli.main(["reproduce", "fig-4.5", "--plots", str(blocker / "sub")]) == 2
    err = capsys.readouterr().err
    assert "cannot write plots" in err and len(err.strip().splitlines()) == 1


def test_missing_matplotlib_says_what_to_install(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    assert cli.main(["reproduce", "fig-4.5", "--plots", str(tmp_path)]) == 2
    assert "pip install 'psom[plots]'" in capsys.readouterr().err


def test_missing_sklearn_in_an_experiment_is_one_line(capsys, monkeypatch):
    from psom.reproduce import registry

    exp = registry()["fig-4.5"]

    def needs_sklearn(ctx):
        raise ModuleNotFoundError("No module named 'sklearn'", name="sklearn")

    monkeypatch.setattr(exp, "run", needs_sklearn)
    assert cli.main(["reproduce", "fig-4.5", "fig-4.6", "--quick", "--no-progress"]) == 1
    captured = capsys.readouterr()
    assert "fig-4.5: needs sklearn: pip install 'psom[sklearn]'" in captured.err
    assert "fig-4.6" in captured.out and "1 failed" in captured.out


def test_single_json_rows(capsys):
    assert cli.main(["reproduce", "fig-5.3", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["rows"]
    assert rows[0]["label"].startswith("2x2") and rows[0]["book"] is None


def test_several_json_with_report_and_plots(tmp_path, capsys):
    args = ["reproduce", "fig-5.3", "fig-5.8", "--quick", "--json", "--no-progress",
            "--report", str(tmp_path)]
    assert cli.main(args) == 0
    doc = json.loads(capsys.readouterr().out)
    names = [e["name"] for e in doc["experiments"]]
    assert names == ["fig-5.3", "fig-5.8"]
    assert all(e["seconds"] >= 0 and e["rows"] for e in doc["experiments"])
    assert (tmp_path / "figures" / "fig-5.8.png").exists()
    text = (tmp_path / "reproduction.md").read_text()
    assert "![fig-5.8](figures/fig-5.8.png)" in text
    assert (tmp_path / "reproduction.html").exists()


def test_summary_table_after_several(capsys):
    assert cli.main(["reproduce", "fig-5.3", "fig-5.4", "--quick", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "experiment" in out and "total" in out and "0 failed" in out


@pytest.mark.parametrize("flag", ["--no-progress", None])
def test_progress_fallback_without_tqdm(capsys, monkeypatch, flag):
    monkeypatch.setitem(sys.modules, "tqdm", None)
    args = ["reproduce", "fig-5.3", "fig-5.4", "--quick"] + ([flag] if flag else [])
    assert cli.main(args) == 0
    err = capsys.readouterr().err
    assert ("[2/2] fig-5.4" in err) == (flag is None)


def test_version_and_python_dash_m_run_the_same_command():
    import subprocess

    import psom

    with pytest.raises(SystemExit) as exit_info:
        cli.main(["--version"])
    assert exit_info.value.code == 0
    done = subprocess.run([sys.executable, "-m", "psom", "--version"], capture_output=True,
                          text=True, check=True)
    assert done.stdout.strip() == f"psom {psom.__version__}"
    done = subprocess.run([sys.executable, "-m", "psom", "reproduce", "--list"],
                          capture_output=True, text=True, check=True)
    assert "table-8.1" in done.stdout


def test_one_summary_line_first_and_notes_wrapped_with_verbose(capsys, monkeypatch):
    from psom.reproduce import Context, registry

    monkeypatch.setenv("COLUMNS", "60")
    assert cli.main(["reproduce", "table-8.1", "--quick"]) == 0
    out = capsys.readouterr().out
    first = out.splitlines()[0]
    result = registry()["table-8.1"].run(Context(quick=True))
    agree, differ = result.agreement()
    assert agree + differ == sum(r.book is not None for r in result.rows) > 0
    assert first.startswith(f"table-8.1 (Sect. 8.1): {len(result.rows)} rows, {agree} within "
                            f"1.2x of the book, {differ} differ, ")
    assert "note:" not in out and "-v shows them" in out
    assert cli.main(["reproduce", "table-8.1", "--quick", "-v"]) == 0
    notes = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith(("note:", "   "))]
    assert len(notes) > len(result.notes) and max(map(len, notes)) <= 59


def test_agreement_counts_rows_within_the_factor_either_way():
    from psom.reproduce import Result

    res = Result()
    for book, measured in ((1.0, 1.1), (1.0, 0.85), (2.0, 2.5), (1.0, -1.0), (None, 3.0)):
        res.add("r", "q", book, measured)
    assert res.agreement() == (2, 2)
    assert res.agreement(1.3) == (3, 1)
