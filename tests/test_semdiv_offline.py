"""``python -m llm.semdiv env=lbf`` end to end with the offline stand-in backend and small budgets.

Teammates are generated, verified and learnt, the agent gets one head per valid
teammate, heads are selected for the held-out test teammates and R1/R2 are
reported. (Its own file so that it runs on another test worker than the
scripted-LLM tests of test_semdiv.py.)
"""

import json

import pytest

from llm.semdiv import main


@pytest.mark.slow
def test_offline_pipeline_generates_teammates_heads_and_reports(tmp_path):
    """``python -m llm.semdiv env=lbf`` with small budgets: 2 valid teammates, 2 heads, R1/R2 vs 5 test teammates."""
    overrides = [f"run_dir={tmp_path}", "semdiv.teammate_env_steps=100000", "semdiv.agent_env_steps=60000", "semdiv.candidates=2",
                 "semdiv.test_teammate_env_steps=100000", "semdiv.eval_episodes=128"]
    results = main(overrides)

    report = (tmp_path / "report.md").read_text()
    assert "offline catalogue (deterministic stand-in, NOT an LLM)" in report
    saved = json.loads((tmp_path / "results.json").read_text())
    assert saved["summary"] == results["summary"]
    rows = results["tests"]
    assert len(rows) == 5
    heads = {row["llm"]["head"] for row in rows}
    assert heads <= {0, 1} and len(heads) == 2  # both heads are picked for some test teammate
    for row in rows:
        for label in ("llm", "similarity"):
            assert 0.0 <= row[label]["r1"] <= 1.0 and 0.0 <= row[label]["r2"] <= 1.0
    # Test teammates whose behaviour a head was trained for: the LLM picks that head and the pair succeeds.
    heads_by_text = {r["behaviour"]: r["head"] for r in saved["records"] if r["valid"]}
    matched = [row for row in rows if row["teammate"] in heads_by_text]
    assert matched, (heads_by_text, [row["teammate"] for row in rows])
    for row in matched:
        assert row["llm"]["head"] == heads_by_text[row["teammate"]]
        assert row["llm"]["r1"] > 0.7, row
    assert (tmp_path / "curves.png").exists() and "## Held-out test teammates" in report
