"""experiments.studies.validation_scores: a sweep's runs scored on the held-out family draws."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from agents.selection import geometric_mean
from experiments.studies.validation_scores import differing, main, run_dirs

GROUP = Path(__file__).resolve().parents[1] / "results/generalization/runs/SAC-residual-ref-on-loop"


@pytest.mark.parametrize("model", ["final", "agent"])
def test_scores_reproduce_the_committed_selection_records(model, tmp_path):
    """The committed selection records hold every candidate's Az on the validation draws: the
    scores of the final model (and of the selected one) on the first three draws are theirs."""
    pytest.importorskip("sbx", reason="an SBX run: pip install -e '.[jax]'")
    out = tmp_path / "scores.json"
    result = main(["--groups", str(GROUP), "--draws", "3", "--model", model, "--out", str(out)])
    assert json.loads(out.read_text()) == json.loads(json.dumps(result))
    (group,) = result["groups"]
    assert [r["run"] for r in group["per_seed"]] == [p.name for p in run_dirs(GROUP)]
    for row in group["per_seed"]:
        record = json.loads((GROUP / row["run"] / "selection.json").read_text())
        step = max(int(s) for s in record["candidates"]) if model == "final" else record["chosen_step"]
        want = record["candidates"][str(step)]["Az"][:3]
        assert row["Az"] == pytest.approx(want, rel=1e-9)
        assert row["geo_mean_Az"] == pytest.approx(geometric_mean(want), rel=1e-9)
    assert group["zero_action"]["Az"] == pytest.approx(record["zero_action"]["Az"][:3], rel=1e-9)
    assert group["worst_geo_mean_Az"] == max(r["geo_mean_Az"] for r in group["per_seed"])
    # draws 40000-40002: the zero action's median splits them into one easier draw and two harder
    zero = group["zero_action"]["Az"]
    easier = [j for j in range(3) if zero[j] < sorted(zero)[1]]
    assert len(easier) == 1
    ratios = [[r["Az"][j] / zero[j] for j in range(3)] for r in group["per_seed"]]
    assert group["ratio_to_zero_easier_half"] == pytest.approx(
        geometric_mean([row[j] for row in ratios for j in easier]), rel=1e-9)
    assert group["ratio_to_zero_harder_half"] == pytest.approx(
        geometric_mean([row[j] for row in ratios for j in range(3) if j not in easier]), rel=1e-9)


def test_differing_names_only_the_settings_that_change():
    groups = [{"hyperparameters": {"gamma": 0.98, "action_penalty": 0.0}},
              {"hyperparameters": {"gamma": 0.98, "action_penalty": 0.3}},
              {"hyperparameters": {"gamma": 0.98}}]
    assert differing(groups) == ["action_penalty"]
    assert differing(groups[:1]) == []


def test_a_folder_without_runs_is_refused(tmp_path):
    with pytest.raises(ValueError, match="holds no run folder"):
        run_dirs(tmp_path)
    with pytest.raises(ValueError, match="is not a folder"):
        run_dirs(tmp_path / "missing")


def test_the_command_refuses_bad_input_with_a_message(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["--groups", str(tmp_path)])
    assert "holds no run folder" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--groups", str(GROUP), "--draws", "0"])
    assert "draws = 0" in capsys.readouterr().err
