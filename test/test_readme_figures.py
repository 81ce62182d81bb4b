"""README's figures name their source JSON and still match it (grasp_eval.readme_figures)."""

import json

from grasp_eval import readme_figures as rf

DOCUMENTS = [rf.ROOT / "README.md", rf.ROOT / "docs" / "realtime.md"]


def test_the_readme_and_realtime_doc_figures_match_their_results_files():
    problems = [p for d in DOCUMENTS for p in rf.check(d)]
    assert not problems, "\n".join(problems)


def test_the_real_time_figures_are_tied_to_files():
    """The check is not vacuous: the real-time, CPU and scenario figures carry markers."""
    files = {f.file for d in DOCUMENTS for f in rf.figures(d)}
    for needed in (
        "results/realtime.json",
        "results/scenarios_realtime.json",
        "results/scenarios_realtime_squeezed.json",
        "results/scenarios_lockstep.json",
    ):
        assert needed in files
    assert sum(len(rf.figures(d)) for d in DOCUMENTS) >= 20


def test_a_stale_figure_and_a_file_without_its_machine_are_reported(tmp_path):
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "a.json").write_text(
        json.dumps({"machine": {"cores": 2}, "x": {"rtf": 0.914, "runs": [{"n": 20}]}})
    )
    (tmp_path / "results" / "b.json").write_text(json.dumps({"rtf": 0.5}))
    doc = tmp_path / "DOC.md"
    doc.write_text(
        "<!-- fig results/a.json x.rtf = 0.91 --> RTF 0.91\n"
        "<!-- fig results/a.json x.runs.0.n = 20 -->\n"
        "<!-- fig results/a.json x.rtf = 0.95 -->\n"
        "<!-- fig results/a.json x.missing = 1 -->\n"
        "<!-- fig results/b.json rtf = 0.5 -->\n"
        "<!-- fig results/c.json rtf = 0.5 -->\n"
    )
    problems = rf.check(doc, root=tmp_path)
    assert len(problems) == 4, problems
    assert "DOC.md:3" in problems[0] and "0.914" in problems[0]
    assert "DOC.md:4" in problems[1] and "missing" in problems[1]
    assert "DOC.md:5" in problems[2] and "machine" in problems[2]
    assert "DOC.md:6" in problems[3] and "does not exist" in problems[3]


def test_precision_follows_the_text():
    assert rf.matches(0.914, "0.91") and not rf.matches(0.914, "0.92")
    assert rf.matches(19, "19") and not rf.matches(19.6, "19")
    assert rf.matches(0.125, "0.13") and rf.matches("drive", "drive")
    assert not rf.matches(True, "1")
