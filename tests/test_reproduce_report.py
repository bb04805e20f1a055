from pathlib import Path

from psom.reproduce import Context, Result, registry
from psom.reproduce.report import Run, markdown, write_report


def test_report_has_summary_tables_ratios_and_failures(tmp_path):
    exps = registry()
    res = Result()
    res.add("row a", "RMS", 2.0, 1.0, "mm")
    res.add("row b", "NRMS", None, 0.5)
    res.notes.append("a note")
    res.figures.append(tmp_path / "figures" / "fig-9.9.png")
    runs = [Run(exps["fig-4.5"], res, 1.25), Run(exps["fig-4.6"], None, 0.1, "needs sklearn")]
    md, page = write_report(runs, tmp_path, command="psom reproduce --all")
    text = md.read_text()
    assert ("| fig-4.5 | 4.2 | 2 | 1 | 1.2 | ok |" in text
            or "| fig-4.5 | 4.2 | 2 | 1 | 1.3 | ok |" in text)
    assert "| row a | RMS | 2 | 1 | 0.5 | mm |" in text
    assert "failed: needs sklearn" in text and "- a note" in text
    assert "![fig-9.9](figures/fig-9.9.png)" in text
    assert "<img src='figures/fig-9.9.png'" in page.read_text()


def test_markdown_of_a_real_quick_run(tmp_path):
    exp = registry()["fig-5.3"]
    text = markdown([Run(exp, exp.run(Context(quick=True)), 0.0)], Path(tmp_path),
                    command="x", quick=True)
    assert "fig-5.3" in text and "quick configuration" in text
