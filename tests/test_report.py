import json

import numpy as np
import pytest

from vodrnn.datasets.kitti import read_poses
from vodrnn.errors import InputError
from vodrnn.evaluation.report import (PAPER_TABLE_I, PartResult, corrector_label, format_table,
                                      increment_errors_deg, write_report)
from vodrnn.evaluation.spread import aggregate_results, format_aggregate, write_aggregate_report
from vodrnn.geometry import integrate, matrix_to_rotvec, relative_poses
from vodrnn.splits import PAPER_SPLIT, Part, Split, split_table


def drifting(gt, gain, noise=0.0, seed=0):
    """A VO-like trajectory: true directions and lengths, rotation increments times ``gain``
    plus Gaussian noise [rad] (which cancels when integrated)."""
    rel = relative_poses(gt)
    d = np.einsum("kji,kj->ki", rel[:, :3, :3], rel[:, :3, 3])
    xi = gain * matrix_to_rotvec(rel[:, :3, :3]) + np.random.default_rng(seed).normal(0, noise, (len(rel), 3))
    return integrate(xi, d, np.linalg.norm(rel[:, :3, 3], axis=1), gt[0])


@pytest.fixture(scope="module")
def parts(shipped_poses_dir):
    """Parts 07 and 10: the last 200 frames (dataset frame numbers), VO and three correctors."""
    out = []
    for seq in ("07", "10"):
        all_gt = read_poses(shipped_poses_dir / f"{seq}.txt")
        gt = all_gt[-200:]
        out.append(PartResult(seq, np.arange(len(all_gt) - 200, len(all_gt)), gt,
                              {"vo": drifting(gt, 1.03), "good": drifting(gt, 1.005), "bad": drifting(gt, 1.06),
                               "affine": drifting(gt, 1.0, noise=2e-3)},
                              source=f"rendered along KITTI {seq}" if seq == "07" else ""))
    return out


CONFIG = {"name": "t", "split": split_table(PAPER_SPLIT), "vo": {"detector": "klt"},
          "scale_source": "camera height above the road", "training": {"epochs": 300},
          "code": "vodrnn 0.1.0 (source 0123456789ab, commit abc1234)"}


@pytest.fixture(scope="module")
def report(tmp_path_factory, parts):
    tmp_path = tmp_path_factory.mktemp("report")
    notes = [f"Dataset {tmp_path / 'data'}.", f"warning: {tmp_path / 'est' / '03.txt'}: its path is 2.00 times"]
    results = write_report(tmp_path, parts, training={"good": {"epochs": 3}}, config=CONFIG, title="t",
                           notes=notes, skipped={"drnn_moments": "needs feature moments",
                                                 "drnn_other": "needs feature moments"})
    return tmp_path, results


def test_increment_errors_measure_the_gain(parts):
    p = parts[0]
    err = increment_errors_deg(p.gt, p.trajectories["vo"])
    true = np.degrees(np.linalg.norm(matrix_to_rotvec(relative_poses(p.gt)[:, :3, :3]), axis=1))
    assert np.allclose(err, 0.03 * true, atol=1e-6)


def test_orientation_errors_are_those_of_the_rotation_rmse(parts):
    from vodrnn.evaluation.metrics import evaluate, orientation_errors

    p = parts[0]
    err = np.degrees(orientation_errors(p.gt, p.trajectories["bad"]))
    assert err[0] == pytest.approx(0.0, abs=1e-9) and err[-1] > 1.0  # starts at the ground truth, drifts
    rmse = evaluate(p.gt, p.trajectories["bad"]).metrics["rmse_rot_deg"]
    assert np.sqrt(np.mean(err ** 2)) == pytest.approx(rmse, rel=1e-12)


def test_report_files_and_verdicts(report):
    folder, results = report
    data = json.loads((folder / "results.json").read_text())
    assert set(data["test_parts"]) == {"07", "10"}
    p07 = data["test_parts"]["07"]
    assert set(p07) == {"vo", "good", "bad", "affine", "distance_m", "frames", "first_frame", "last_frame",
                        "source", "uncorrected"}
    assert p07["frames"] == 200 and p07["last_frame"] == 1100 and p07["first_frame"] == 901
    assert p07["good"]["rmse_rot_deg"] < p07["vo"]["rmse_rot_deg"] < p07["bad"]["rmse_rot_deg"]
    assert data["summary"]["good"]["parts_rot_improved"] == 2
    assert data["summary"]["bad"]["mean_rot_reduction_percent"] < 0
    for name, s in data["summary"].items():  # the worst and best part beside the mean
        reductions = [100 * (1 - p[name]["rmse_rot_deg"] / p["vo"]["rmse_rot_deg"]) for p in data["test_parts"].values()]
        assert s["min_rot_reduction_percent"] == pytest.approx(min(reductions))
        assert s["max_rot_reduction_percent"] == pytest.approx(max(reductions))
    assert data["skipped"] == {"drnn_moments": "needs feature moments", "drnn_other": "needs feature moments"}
    md, html = (folder / "report.md").read_text(), (folder / "index.html").read_text()
    devkit = md[md.index("## KITTI devkit errors"):md.index("## Figures")]  # the devkit table, per part
    row = next(line for line in devkit.splitlines() if line.startswith("| 07 |"))
    t, r = p07["vo"]["t_rel_percent"], p07["vo"]["r_rel_deg_per_100m"]  # None (JSON null): no segment fits
    assert row.split(" | ")[2:4] == ["-" if t is None else f"{t:.2f}", "-" if r is None else f"{r:.3f}"]
    for name in ("07_trajectory.png", "10_errors.png", "07_trajectory_all.png"):
        assert (folder / "figures" / name).stat().st_size > 1000
        assert f"figures/{name}" in md and f"figures/{name}" in html
    assert str(folder) not in md + html + (folder / "results.json").read_text()  # relative paths only
    assert "Dataset data." in md
    assert "**Note:** est/03.txt: its path is 2.00 times" in md  # a warning stands out, path relative
    assert "<p class='warning'>est/03.txt: its path is 2.00 times" in html
    assert "<a href='results.json'>" in html and "<a href='report.md'>" in html and "(index.html)" in md
    assert "class='better'" in html and "class='worse'" in html
    assert " % (worse) |" in md  # Markdown has no colours
    # narrow windows and phones: laid out at their width, a wide table scrolls in its own box
    assert "<meta name='viewport' content='width=device-width, initial-scale=1'>" in html
    assert html.count("<div class='scroll'><table>") == html.count("<table>") > 0
    assert "max-width:min(100%,700px)" in html
    assert "<th class='text'>what it is</th>" in html and "<th>rotation RMSE reduction</th>" in html  # text left


def test_report_of_affine_maps_alone_mentions_no_network_epochs(tmp_path, parts):
    import dataclasses

    only_affine = [dataclasses.replace(p, trajectories={k: p.trajectories[k] for k in ("vo", "affine")})
                   for p in parts]
    write_report(tmp_path, only_affine, training={"affine": {"epochs": 1}}, config=CONFIG, title="t")
    md = (tmp_path / "report.md").read_text()
    assert "split 'paper'" in md and "epochs" not in md


def test_report_says_what_each_part_and_corrector_is(report):
    folder, _ = report
    md = (folder / "report.md").read_text()
    assert "| 07 | rendered along KITTI 07 | frames 901-1100 | 200 |" in md
    assert "| 10 | the dataset's own frames | frames 1001-1200 | 200 |" in md
    assert "Distance: the length of the test part [m]" in md
    assert "affine map of the rotation increment" in md and " NN " not in md.replace("paper NN", "")
    assert corrector_label("good") in md  # unknown names get the fallback label
    assert "VO scale: camera height above the road" in md
    assert "networks trained for at most 300 epochs" in md and "vodrnn 0.1.0 (source 0123456789ab" in md
    assert "| **** |" not in md  # an empty cell of a mean row is not made bold
    assert "Not run: drnn_moments, drnn_other (needs feature moments)." in md  # one reason said once
    table_good = md.split("## Table I: good")[1].split("## ")[0]
    assert table_good.count("| **mean** |") == 1
    assert "| 1.83 | 3.77 |" in table_good and "| 7.02 | 29.06 |" in table_good  # the paper's, 07 and 10
    assert "| 4.42 | 16.41 |" in table_good  # and their mean
    assert "| 1.83 | 3.77 | +51.5 % |" in table_good and "| 7.02 | 29.06 | +75.8 % |" in table_good
    assert "| 4.42 | 16.41 | +63.7 % |" in table_good  # the mean of the paper's reductions, as ours


def test_the_paper_columns_need_the_paper_parts_not_its_name(tmp_path, parts):
    mine = Split("paper", (Part("00", 0.0, 0.5),), (Part("07", 0.5), Part("10", 0.5)))
    write_report(tmp_path, parts, training={}, config={**CONFIG, "split": split_table(mine)}, title="t")
    md = (tmp_path / "report.md").read_text()
    assert "split 'paper'" in md
    assert "paper NN" not in md and "paper reduction" not in md


def test_gain_from_cancelling_errors_is_stated(report):
    folder, results = report
    part = results["test_parts"]["07"]
    assert part["affine"]["rmse_rot_deg"] < part["vo"]["rmse_rot_deg"]
    assert part["affine"]["mean_increment_error_deg"] > part["vo"]["mean_increment_error_deg"]
    md = (folder / "report.md").read_text()
    sections = {s.split("\n")[0]: s for s in md.split("## Table I: ")[1:]}
    assert "errors cancelling" in sections["affine against the plain VO"]
    assert "errors cancelling" not in sections["good against the plain VO"]
    p10 = results["test_parts"]["10"]
    assert p10["affine"]["rmse_rot_deg"] > p10["vo"]["rmse_rot_deg"]  # noise beats the short drift here
    assert p10["affine"]["rmse_trans_m"] > p10["vo"]["rmse_trans_m"]
    assert results["summary"]["affine"]["parts_gain_from_cancelling"] == 1
    assert "part 07: lower rotation RMSE" in sections["affine against the plain VO"]
    assert "part 07 (rotation and translation): lower RMSE but a worse per-frame" in format_table(results)


def test_trajectories_show_the_vo_and_the_best_corrector(report, tmp_path, parts):
    folder, _ = report
    md = (folder / "report.md").read_text()
    assert "the VO and good (the largest mean rotation RMSE reduction)" in md
    write_report(tmp_path / "b", parts[:1], {}, {"split": {"name": "demo"}},
                 trajectory_correctors=["bad", "good"])
    md_b = (tmp_path / "b" / "report.md").read_text()
    assert "the VO and bad, good. Linked" in md_b and "5.03" not in md_b and "paper" not in md_b
    with pytest.raises(InputError, match="nope"):
        write_report(tmp_path / "c", parts[:1], {}, {}, trajectory_correctors=["nope"])


def test_terminal_table_has_units_and_a_mean_row(report):
    _, results = report
    text = format_table(results)
    lines = text.splitlines()
    assert lines[0] == "good: " + corrector_label("good")
    header = next(line for line in lines if "rot corr [deg]" in line)
    assert "trans VO [m]" in header and "dist [m]" in header
    assert any(line.split()[0] == "mean" for line in lines)
    # one mean reduction: the summary line's is the mean row's (the mean of the parts' reductions)
    s = results["summary"]["good"]
    assert f"reduction of the rotation RMSE, mean over the parts {s['mean_rot_reduction_percent']:+.1f} %" in lines[1]
    mean_row = next(line.split() for line in lines if line.split()[0] == "mean")
    assert mean_row[3:5] == [f"{s['mean_rot_reduction_percent']:+.1f}", "%"]
    assert mean_row[7:9] == [f"{s['mean_trans_reduction_percent']:+.1f}", "%"]
    assert "the mean row: the mean of each column" in text
    assert "drnn_moments: not run (needs feature moments)" in text


def test_aggregate_gives_mean_and_spread(report):
    _, results = report
    other = json.loads(json.dumps(results))
    other["test_parts"]["07"]["good"]["rmse_rot_deg"] += 2.0
    agg = aggregate_results({"seed 0": results, "seed 1": other})
    cell = agg["test_parts"]["07"]["good"]["rmse_rot_deg"]
    assert cell["mean"] == pytest.approx(results["test_parts"]["07"]["good"]["rmse_rot_deg"] + 1.0)
    assert cell["sd"] == pytest.approx(np.sqrt(2.0)) and cell["n"] == 2
    assert agg["test_parts"]["10"]["vo"]["rmse_rot_deg"]["sd"] == 0.0
    text = format_aggregate(agg)
    assert "seed 0, seed 1" in text and "rot corr [deg]" in text and f"({np.sqrt(2.0):4.2f})" in text
    del other["test_parts"]["10"]
    with pytest.raises(InputError, match="seed 1"):
        aggregate_results({"seed 0": results, "seed 1": other})


def test_paper_table_is_the_papers():
    assert PAPER_TABLE_I["00"] == (5.03, 15.22, 23.35, 94.19, 1648)
    assert PAPER_TABLE_I["10"] == (7.02, 29.06, 23.85, 160.56, 919)
    assert sorted(PAPER_TABLE_I) == ["00", "02", "05", "06", "07", "08", "09", "10"]


def test_aggregate_report_links_the_runs(report, tmp_path):
    _, results = report
    agg = write_aggregate_report(tmp_path, {"seed 0": results, "seed 1": results},
                                 links={"seed 0": "seed_0/index.html"})
    md, html = (tmp_path / "report.md").read_text(), (tmp_path / "index.html").read_text()
    assert json.loads((tmp_path / "summary.json").read_text())["runs"] == ["seed 0", "seed 1"] == agg["runs"]
    assert "[seed 0](seed_0/index.html)" in md and "<a href='summary.json'>" in html
    cell = results["test_parts"]["07"]["good"]["rmse_rot_deg"]
    assert f"| {cell:.2f} (sd 0.00) |" in md.split("## Table I: good")[1]


def test_a_corrector_that_changes_nothing_is_shown_as_no_change(tmp_path, parts):
    part = parts[0]
    same = PartResult(part.name, part.frames, part.gt, {"vo": part.trajectories["vo"],
                                                         "identity": part.trajectories["vo"].copy()})
    results = write_report(tmp_path, [same], {}, {"split": {"name": "demo"}})
    assert results["summary"]["identity"]["mean_rot_reduction_percent"] == 0.0
    html = (tmp_path / "index.html").read_text()
    assert "class='better'" not in html and "class='worse'" not in html  # neither green nor red


def test_a_new_report_leaves_no_figure_of_parts_it_does_not_have(tmp_path, parts):
    write_report(tmp_path, parts, training={}, config=CONFIG, title="t")
    assert (tmp_path / "figures" / "10_errors.png").exists()
    write_report(tmp_path, parts[:1], training={}, config=CONFIG, title="t")  # part 07 alone
    assert sorted(p.name for p in (tmp_path / "figures").iterdir()) == [
        "07_errors.png", "07_trajectory.png", "07_trajectory_all.png"]


def test_table_i_mean_row_is_the_mean_of_each_column_reductions_included():
    from vodrnn.evaluation.report import _table_i

    def part(vo_rot, corr_rot, vo_t, corr_t):
        return {"vo": {"rmse_rot_deg": vo_rot, "rmse_trans_m": vo_t},
                "c": {"rmse_rot_deg": corr_rot, "rmse_trans_m": corr_t},
                "distance_m": 100.0, "first_frame": 0, "last_frame": 9}

    parts = {"00": part(1.0, 0.5, 2.0, 1.0), "01": part(10.0, 9.0, 20.0, 22.0)}  # +50 and +10 %; +50 and -10 %
    mean = [cell.text for cell in _table_i(parts, "c", paper=False).rows[-1]]
    # the means of the parts' reductions; the reductions of the mean RMSEs would be +13.6 % and -4.5 %
    assert mean[0] == "mean" and mean[4] == "+30.0 %" and mean[7] == "+20.0 %"
    parts["02"] = part(0.0, 0.1, 0.0, 0.1)  # a VO figure of 0: no reduction, neither better nor worse
    cells = _table_i(parts, "c", paper=False).rows
    assert cells[2][4].text == cells[-1][4].text == "-" and cells[2][4].kind == "" and cells[-1][4].kind == ""


def test_a_part_of_100_m_or_more_links_its_devkit_error_plots(tmp_path, shipped_poses_dir, report):
    folder, _ = report  # parts of 88 and 95 m: no devkit segment, no figure of them
    assert not list((folder / "figures").glob("*_segments.png"))
    assert "_segments.png" not in (folder / "report.md").read_text()
    all_gt = read_poses(shipped_poses_dir / "10.txt")
    gt = all_gt[-400:]  # 196 m
    part = PartResult("10", np.arange(len(all_gt) - 400, len(all_gt)), gt,
                      {"vo": drifting(gt, 1.03), "good": drifting(gt, 1.005)})
    write_report(tmp_path, [part], {}, CONFIG)
    assert (tmp_path / "figures" / "10_segments.png").stat().st_size > 1000
    assert "figures/10_segments.png" in (tmp_path / "report.md").read_text()


def test_a_near_tie_for_the_drawn_corrector_is_shown_to_two_decimals():
    from vodrnn.evaluation.report import _why_best

    summ = {"affine": {"mean_rot_reduction_percent": 50.511}, "affine_robust": {"mean_rot_reduction_percent": 50.472},
            "drnn": {"mean_rot_reduction_percent": 6.1}}  # the demo's: both +50.5 % in the tables
    assert _why_best(summ, "affine") == ("the largest mean rotation RMSE reduction, +50.51 % against "
                                         "affine_robust's +50.47 %")
    assert _why_best({k: summ[k] for k in ("affine", "drnn")}, "affine") == "the largest mean rotation RMSE reduction"


def test_aggregate_of_one_run_has_no_standard_deviation(report, tmp_path):
    _, results = report
    agg = write_aggregate_report(tmp_path, {"seed 0": results})
    cell = agg["summary"]["good"]["mean_rot_reduction_percent"]
    assert cell["n"] == 1 and np.isnan(cell["sd"])
    saved = json.loads((tmp_path / "summary.json").read_text())["summary"]["good"]["mean_rot_reduction_percent"]
    assert saved["sd"] is None
    text, md = format_aggregate(agg), (tmp_path / "report.md").read_text()
    assert "(n=1)" in text and "sd 0.0" not in text and "(0.00)" not in text
    assert "(n=1)" in md and "sd 0.0" not in md and "sd nan" not in md


@pytest.mark.parametrize("training", [None, {"good": {"epochs_asked": 300}}, {"good": {"validation": {}}},
                                      {"good": {"seconds": None}}, {"good": "reused"}])
def test_training_records_of_any_shape_are_reported(tmp_path, parts, training):
    """write_report took any training dict before it had a Training section: a figure missing is "-"."""
    write_report(tmp_path, parts, training=training,
                 config={**CONFIG, "split": {"name": "s", "train": [["00", 0.0, 0.6]], "test": []}}, title="t")
    assert "(0 s)" not in (tmp_path / "report.md").read_text()  # no time that was not measured


def test_fit_times_and_the_paper_split_given_by_name(tmp_path, parts):
    record = {"samples": 1000, "epochs": 40, "epochs_asked": 300, "stop": "converged"}
    write_report(tmp_path, parts, training={"good": {**record, "seconds": 125.4}, "bad": {**record, "seconds": 2.34}},
                 config={**CONFIG, "split": "paper"}, title="t")  # the name alone, as older callers give it
    md = (tmp_path / "report.md").read_text()
    assert "| good | 1000 | trained (125 s) | 40 of 300 | converged |" in md  # was 1.2e+02 s
    assert "| bad | 1000 | trained (2.3 s) |" in md
    assert "paper NN" in md


def test_a_vo_that_is_the_ground_truth_is_said_to_measure_rounding(tmp_path, parts):
    """experiment --trajectories GT --gt GT (trying the tools) reported reductions of rounding noise."""
    part = parts[0]
    rounded = np.round(part.gt, 9)  # the ground truth through a 9-digit pose file
    wobbly = rounded.copy()
    wobbly[:, :3, 3] += 1e-9
    write_report(tmp_path, [PartResult(part.name, part.frames, part.gt, {"vo": rounded, "c": wobbly})], {},
                 {"split": {"name": "demo"}})
    md = (tmp_path / "report.md").read_text()
    assert "**Note:** The VO's rotation RMSE is at the level of the files' rounding on 07 (" in md
    write_report(tmp_path, parts, training={}, config=CONFIG, title="t")
    assert "files' rounding" not in (tmp_path / "report.md").read_text()  # a VO's real error: no note


def test_each_trajectory_is_evaluated_once(tmp_path, parts, monkeypatch):
    """The drawn ones were evaluated a second time for their devkit figures (0.3 s each on 00's test part)."""
    import vodrnn.evaluation.report as report

    calls = []
    evaluate = report.evaluate
    monkeypatch.setattr(report, "evaluate", lambda gt, est: calls.append(1) or evaluate(gt, est))
    write_report(tmp_path, parts, training={}, config=CONFIG, title="t")
    assert len(calls) == sum(len(p.trajectories) for p in parts)
