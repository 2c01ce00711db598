"""analysis/: the chain on a simulated export against independent computations (scipy, numpy)."""

import csv
import json
import math
from itertools import combinations

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from analysis.load import load_export
from analysis.paper import PAPER_ASPECT_MEANS, PAPER_OVERALL, p_from_r, paper_checks
from analysis.ratings import overall_rating
from analysis.report import write_outputs
from analysis.run import analyze
from analysis.simulate import simulate, simulate_export
from lipsync_core.errors import InputError
from study_app.contract import aspects, reversed_aspects, tlx_dimensions
from study_app.contract import write_tables as write_export

ASPECTS = aspects()


def test_overall_from_the_papers_aspect_means():
    for method, means in PAPER_ASPECT_MEANS.items():
        # The printed means are rounded to 0.01, so the recomputed overall may differ by 0.005.
        assert overall_rating(means) == pytest.approx(PAPER_OVERALL[method], abs=0.01)
    assert round(overall_rating(PAPER_ASPECT_MEANS["baseline"]), 2) == 60.00


def test_p_from_r_reproduces_the_paper():
    assert p_from_r(0.571, 30) == pytest.approx(0.001, abs=0.0005)
    assert p_from_r(0.246, 30) == pytest.approx(0.191, abs=0.001)
    assert p_from_r(0.768, 30) == pytest.approx(0.000001, abs=5e-7)
    checks = {c["r"]: c for c in paper_checks()}
    assert not checks[0.541]["agrees"] and checks[0.541]["p_recomputed"] == pytest.approx(0.002, abs=0.0005)
    assert all(c["agrees"] for r, c in checks.items() if r != 0.541)
    # Against scipy's own Pearson test on data with that r.
    x = np.random.default_rng(0).normal(size=30)
    y = x + np.random.default_rng(1).normal(size=30)
    r, p = sps.pearsonr(x, y)
    assert p_from_r(r, 30) == pytest.approx(p, rel=1e-9)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    folder = tmp_path_factory.mktemp("export")
    simulate_export(folder, n=30, seed=11)
    data = load_export(folder)
    st, tables = analyze(data)
    return folder, data, st, tables


def raw(folder, name):
    with open(folder / name, newline="") as f:
        return list(csv.DictReader(f))


def per_participant(folder):
    """Independent: aspect means per participant and method from the raw CSV."""
    acc = {}
    for r in raw(folder, "ratings.csv"):
        if r["practice"] == "true" or r["touched"] != "true":
            continue
        acc.setdefault((r["participant_id"], r["method"], r["aspect"]), []).append(float(r["percent"]))
    means = {k: sum(v) / len(v) for k, v in acc.items()}
    out = {}
    for (pid, m, a), v in means.items():
        out.setdefault((pid, m), {})[a] = v
    for d in out.values():
        d["overall"] = sum(100 - d[a] if a in reversed_aspects() else d[a] for a in ASPECTS) / 7
    return out


def test_ratings_against_independent_means(study):
    folder, _, st, _ = study
    pp = per_participant(folder)
    for m in ("baseline", "constraint"):
        for a in [*ASPECTS, "overall"]:
            vals = np.array([d[a] for (pid, mm), d in pp.items() if mm == m])
            assert st["ratings"][m][a]["mean"] == pytest.approx(vals.mean())
            assert st["ratings"][m][a]["sd"] == pytest.approx(vals.std(ddof=1))
            assert st["ratings"][m][a]["n"] == 30


def test_tests_against_scipy(study):
    folder, _, st, _ = study
    pp = per_participant(folder)
    pids = sorted({pid for pid, _ in pp})
    ps = []
    for a in [*ASPECTS, "overall"]:
        b = np.round([pp[(p, "baseline")][a] for p in pids], 9)
        c = np.round([pp[(p, "constraint")][a] for p in pids], 9)
        t, p = sps.ttest_rel(c, b)
        got = st["tests"][a]
        assert got["t"] == pytest.approx(t) and got["p"] == pytest.approx(p) and got["df"] == 29
        diff = c - b
        half = sps.t.ppf(0.975, 29) * diff.std(ddof=1) / math.sqrt(30)
        assert got["ci95"] == pytest.approx([diff.mean() - half, diff.mean() + half], abs=0.006)
        w = sps.wilcoxon(c, b, correction=True)  # pingouin applies the continuity correction
        assert got["w"] == pytest.approx(w.statistic) and got["p_wilcoxon"] == pytest.approx(w.pvalue, rel=1e-6)
        if a != "overall":
            ps.append(got["p"])
    # Holm by hand.
    order = np.argsort(ps)
    holm = np.empty(len(ps))
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (len(ps) - rank) * ps[i]))
        holm[i] = running
    assert [st["tests"][a]["p_holm"] for a in ASPECTS] == pytest.approx(list(holm))


def test_tlx_against_hand_count(study):
    folder, _, st, _ = study
    pairs = raw(folder, "tlx_pairs.csv")
    tlx = raw(folder, "tlx.csv")
    weights = {}
    for r in pairs:
        weights[(r["participant_id"], r["chosen"])] = weights.get((r["participant_id"], r["chosen"]), 0) + 1
    per = {}
    for r in tlx:
        per.setdefault(r["participant_id"], 0.0)
        per[r["participant_id"]] += float(r["rating"]) * weights.get((r["participant_id"], r["dimension"]), 0)
    scores = np.array([v / 15 for v in per.values()])
    assert st["tlx"]["overall"]["mean"] == pytest.approx(scores.mean())
    assert st["tlx"]["overall"]["sd"] == pytest.approx(scores.std(ddof=1))
    for d in tlx_dimensions():
        w = np.array([weights.get((p, d), 0) for p in per])
        assert st["tlx"][d]["weight_mean"] == pytest.approx(w.mean())
    assert sum(st["tlx"][d]["weight_mean"] for d in tlx_dimensions()) == pytest.approx(15)


def test_vrux_against_hand_scoring(study):
    folder, _, st, _ = study
    comp = {}
    for r in raw(folder, "questionnaire.csv"):
        x, lo, hi = float(r["response"]), float(r["scale_min"]), float(r["scale_max"])
        if r["reverse_keyed"] == "true":
            x = lo + hi - x
        comp.setdefault((r["participant_id"], r["component"]), []).append((x - lo) / (hi - lo) * 100)
    pres = np.array([np.mean(v) for (p, c), v in comp.items() if c == "presence"])
    assert st["vrux"]["presence"]["mean"] == pytest.approx(pres.mean())
    assert st["vrux"]["presence"]["sd"] == pytest.approx(pres.std(ddof=1))


def test_correlations_against_scipy(study):
    folder, _, st, tables = study
    pp = per_participant(folder)
    pids = sorted({pid for pid, _ in pp})
    b = np.array([pp[(p, "baseline")]["overall"] for p in pids])
    c = np.array([pp[(p, "constraint")]["overall"] for p in pids])
    r, p = sps.pearsonr(b, c)
    row = next(x for x in st["correlations"] if {x["x"], x["y"]} == {"overall.baseline", "overall.constraint"})
    assert row["r"] == pytest.approx(r) and row["p"] == pytest.approx(p) and row["n"] == 30
    z, se = np.arctanh(r), 1 / math.sqrt(27)
    assert row["ci95"] == pytest.approx(np.tanh([z - 1.96 * se, z + 1.96 * se]), abs=0.006)
    names = {x["x"] for x in st["correlations"]} | {x["y"] for x in st["correlations"]}
    assert {"vrux.presence", "tlx.overall", "demographics.daily_computer_use", "natural.constraint"} <= names
    # The simulator makes presence drive the constraint method's ratings (its size: below).
    pres = next(x for x in st["correlations"] if {x["x"], x["y"]} == {"vrux.presence", "overall.constraint"})
    assert pres["r"] > 0


def test_presence_lifts_the_constraint_method_in_the_simulator():
    """On 1,500 simulated participants (r's sampling SD about 0.025): presence correlates with
    the constraint method's overall rating, not the baseline's."""
    from analysis.load import StudyData
    from analysis.ratings import participant_scores
    from analysis.vrux import component_scores

    t = simulate(1500, 4)
    data = StudyData(t["participants"], t["ratings"][~t["ratings"]["practice"]], t["questionnaire"],
                     t["tlx"], t["tlx_pairs"])
    scores = participant_scores(data.ratings).pivot(index="participant_id", columns="method",
                                                    values="overall")
    pres = component_scores(data.questionnaire).set_index("participant_id")["presence"]
    r_c = np.corrcoef(scores["constraint"], pres.loc[scores.index])[0, 1]
    r_b = np.corrcoef(scores["baseline"], pres.loc[scores.index])[0, 1]
    assert r_c > 0.15 and r_c - r_b > 0.1


def test_outputs(study, tmp_path):
    _, _, st, tables = study
    write_outputs(st, tables, tmp_path)
    s = json.loads((tmp_path / "stats.json").read_text())
    for key in ("mean", "sd", "n"):
        assert key in s["ratings"]["constraint"]["overall"]
    for key in ("t", "df", "p", "cohen_d", "ci95", "w", "p_wilcoxon", "p_holm"):
        assert key in s["tests"]["natural"]
    assert set(s["tlx"]["mental"]) == {"rating_mean", "rating_sd", "weight_mean", "weight_sd"}
    assert {"mean", "sd"} <= set(s["tlx"]["overall"]) and {"mean", "sd"} <= set(s["vrux"]["presence"])
    assert {"x", "y", "r", "p", "n", "ci95"} <= set(s["correlations"][0])
    fig8 = pd.read_csv(tmp_path / "fig8_ratings.csv")
    assert list(fig8["aspect"]) == [*ASPECTS, "overall"]
    html = (tmp_path / "report.html").read_text()
    # ratings, the models' forest plot, TLX, VR UX, correlations
    assert html.count("data:image/png;base64,") == 5 and "Exclusions" in html and "forest plot" in html


def modified(tmp_path, edit, n=12, seed=5):
    tables = simulate(n, seed)
    edit(tables)
    write_export(tables, tmp_path, {"methods": ["baseline", "constraint"]})
    return tmp_path


def test_exclusions_are_reported(tmp_path):
    def edit(t):
        t["participants"].loc[1, "completed"] = False
        r = t["ratings"]
        drop = r[(r["participant_id"] == "P003") & (r["method"] == "constraint") & (r["aspect"] == "sync")].index
        t["ratings"] = r.drop(drop)
        t["ratings"].loc[(t["ratings"]["participant_id"] == "P004") & (t["ratings"]["trial_index"] == 2), "touched"] = False
        pairs = t["tlx_pairs"]
        pairs.loc[(pairs["participant_id"] == "P005") & (pairs["pair_index"] == 0), "right"] = pairs.loc[
            (pairs["participant_id"] == "P005") & (pairs["pair_index"] == 0), "left"]
    data = load_export(modified(tmp_path, edit))
    out = {e["participant_id"]: e["reason"] for e in data.exclusions}
    assert out["P002"] == "session not completed"
    assert "constraint/sync" in out["P003"]
    assert "P004" not in out  # one untouched trial; the phrase mean uses the other trials
    assert any("practice" in n for n in data.notes) and any("never set" in n for n in data.notes)
    st, _ = analyze(data)
    assert st["participants"]["analysed"] == 10
    assert [f["participant_id"] for f in st["flags"]] == ["P005"]
    assert st["tlx"]["overall"]["n"] == 9


@pytest.mark.parametrize("edit,needle", [
    (lambda t: t.__setitem__("ratings", t["ratings"].drop(columns="percent")),
     "ratings.csv: row 1: missing column(s) percent"),
    (lambda t: t["ratings"].__setitem__("method", t["ratings"]["method"].replace("constraint", "magic")),
     "column method: unknown method"),
    (lambda t: t["ratings"].__setitem__("aspect", t["ratings"]["aspect"].replace("sync", "syncing")),
     "column aspect: expected one of"),
    (lambda t: t["ratings"].loc.__setitem__((3, "response"), 9), "row 5 column response"),
    (lambda t: t["tlx"].loc.__setitem__((0, "rating"), 25), "tlx.csv: row 2 column rating"),
    (lambda t: t.__setitem__("ratings", pd.concat([t["ratings"], t["ratings"].iloc[[7]]])), "duplicated row"),
    (lambda t: t["participants"].loc.__setitem__((0, "daily_computer_use"), 9), "daily_computer_use"),
    (lambda t: t["questionnaire"].loc.__setitem__((2, "response"), 12), "questionnaire.csv: row 4 column response"),
])
def test_bad_exports_name_file_row_column(tmp_path, edit, needle):
    folder = modified(tmp_path, edit)
    with pytest.raises(InputError) as e:
        load_export(folder)
    assert needle in str(e.value)


def test_three_methods(tmp_path):
    tables = simulate(15, 2, methods=("baseline", "constraint", "dominance"))
    write_export(tables, tmp_path, {"methods": ["baseline", "constraint", "dominance"]})
    st, _ = analyze(load_export(tmp_path))
    assert st["methods"] == ["baseline", "constraint", "dominance"]
    t = st["tests"]["overall"]
    assert {"anova", "friedman", "post_hoc"} <= set(t) and len(t["post_hoc"]) == 3
    assert all(set(pair) == {"a", "b", "t", "p", "p_holm"} for pair in t["post_hoc"])


def test_cli_analyze(tmp_path):
    import subprocess
    import sys
    from pathlib import Path
    exe = Path(sys.executable).with_name("lipsync")
    r = subprocess.run([exe, "analyze", "simulate", "-n", "20", "--seed", "1", "-o", tmp_path / "e"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    r = subprocess.run([exe, "analyze", tmp_path / "e", "-o", tmp_path / "o", "--adjust", "holm"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "20 participants analysed" in r.stdout
    assert all("p_adjusted" in c for c in json.loads((tmp_path / "o/stats.json").read_text())["correlations"]
               if c["p"] is not None)
    (tmp_path / "e/tlx.csv").write_text("participant_id,dimension\nP001,mental\n")
    r = subprocess.run([exe, "analyze", tmp_path / "e", "-o", tmp_path / "o2"], capture_output=True, text=True)
    assert r.returncode == 2 and "tlx.csv" in r.stderr and "missing column" in r.stderr
    assert not (tmp_path / "o2").exists()


def test_simulated_pairs_are_the_15_distinct_pairs():
    t = simulate(3, 0)["tlx_pairs"]
    for _, g in t.groupby("participant_id"):
        assert {frozenset(p) for p in zip(g["left"], g["right"], strict=True)} == {
            frozenset(p) for p in combinations(tlx_dimensions(), 2)}


def test_wilcoxon_matches_pingouin():
    import pingouin as pg

    from analysis.compare import wilcoxon
    rng = np.random.default_rng(4)
    x, y = np.round(rng.normal(5, 2, 25)), np.round(rng.normal(4, 2, 25))
    w, p, rbc = wilcoxon(x, y)
    ref = pg.wilcoxon(x, y).iloc[0]
    assert (w, p, rbc) == pytest.approx((ref["W_val"], ref["p_val"], ref["RBC"]))


def run_cli(*args):
    import subprocess
    import sys
    from pathlib import Path
    exe = Path(sys.executable).with_name("lipsync")
    return subprocess.run([exe, *map(str, args)], capture_output=True, text=True, timeout=300)


def test_two_participants_say_what_cannot_be_computed(tmp_path):
    """Too few participants for the tests and the correlations: the results say so and why;
    no infinite t, no p of 0, no blank figure, no raw warnings."""
    assert run_cli("analyze", "simulate", "-n", "2", "-o", tmp_path / "e").returncode == 0
    r = run_cli("analyze", tmp_path / "e", "-o", tmp_path / "o")
    assert r.returncode == 0, r.stderr
    assert "Warning" not in r.stderr and "warn" not in r.stderr.lower()
    assert "tests between methods not computed" in r.stderr and "needs at least 3 participants" in r.stderr
    stats = json.loads((tmp_path / "o/stats.json").read_text())
    for t in stats["tests"].values():
        assert t["t"] is None and t["p"] is None and "at least 3" in t["reason"]
    assert all(c["r"] is None for c in stats["correlations"])
    report = (tmp_path / "o/report.html").read_text()
    assert "Not computed: correlations need at least 4 participants" in report
    assert "inf" not in report.replace("info", "")


def test_identical_differences_are_not_a_test():
    from analysis.compare import two_methods
    scores = pd.DataFrame([{"participant_id": f"P{i}", "method": m, **{a: v for a in [*ASPECTS, "overall"]}}
                           for i in range(5) for m, v in (("baseline", 40.0 + i), ("constraint", 56.67 + i))])
    t = two_methods(scores, "baseline", "constraint")
    assert t["natural"]["t"] is None and "SD 0" in t["natural"]["reason"]


def test_report_reads_like_a_paper(study, tmp_path):
    from analysis.report import write_outputs
    _, _, st, tables = study
    write_outputs(st, tables, tmp_path)
    report = (tmp_path / "report.html").read_text()
    tests_part = report.split("<h2>Tests between methods</h2>")[1].split("<h2>")[0]
    assert "&lt; .001" in tests_part and "0.000" not in tests_part
    assert "overall (weighted)" in report and "overall (raw, unweighted)" in report
    assert "alt='vrux'" in report and "alt='heatmap'" in report
    assert "simulated by <code>lipsync analyze simulate</code>" in report and "None" not in report
    tests = report.split("<h2>Tests between methods</h2>")[1].split("<h2>")[0]
    assert tests.count("<th>") <= 12  # fits the page


def test_modes_split_and_the_dashboard_zip_is_read(tmp_path):
    import zipfile

    def desktop_half(t):
        desk = t["participants"]["participant_id"].isin(["P001", "P002", "P003", "P004"])
        t["participants"].loc[desk, "mode"] = "desktop"
        t["ratings"].loc[t["ratings"]["participant_id"].isin(["P001", "P002", "P003", "P004"]), "mode"] = "desktop"

    (tmp_path / "e").mkdir()
    folder = modified(tmp_path / "e", desktop_half)
    z = tmp_path / "study-export.zip"
    with zipfile.ZipFile(z, "w") as out:
        for p in folder.iterdir():
            out.write(p, p.name)
    r = run_cli("analyze", z, "-o", tmp_path / "all")
    assert r.returncode == 0, r.stderr
    assert "pooled (8 vr, 4 desktop)" in r.stderr
    r = run_cli("analyze", z, "-o", tmp_path / "vr", "--mode", "vr")
    assert r.returncode == 0 and "8 participants analysed" in r.stdout, r.stderr
    r = run_cli("analyze", z, "-o", tmp_path / "desk", "--mode", "desktop")
    assert "4 participants analysed" in r.stdout
    stats = json.loads((tmp_path / "desk/stats.json").read_text())
    assert stats["participants"]["modes"] == {"desktop": 4}
    assert all("rated in vr mode" in e["reason"] for e in stats["participants"]["excluded"])
    (tmp_path / "bad.zip").write_bytes(b"PK\x03\x04 not really")
    r = run_cli("analyze", tmp_path / "bad.zip", "-o", tmp_path / "x")
    assert r.returncode == 2 and "bad.zip" in r.stderr
    help_text = run_cli("analyze", "--help").stdout
    assert "lipsync analyze simulate" in help_text and "zip" in help_text


def test_an_export_before_version_2_reads_with_empty_modes(tmp_path):
    folder = modified(tmp_path, lambda t: None)
    for name in ("participants.csv", "ratings.csv"):
        df = pd.read_csv(folder / name)
        df.drop(columns="mode").to_csv(folder / name, index=False)
    data = load_export(folder)
    assert data.participants["mode"].isna().all() and data.ratings["mode"].isna().all()


def test_the_report_reads_straight_at_four_participants(tmp_path):
    """n = 4: d carries the sign t and the CI carry; a mixed model whose variance sits at its
    boundary says so (and why its p differs from the paired t's) in the flags column; the
    overall row says why it has no ordinal model; every p is printed one way; a forest plot."""
    import re

    from analysis.report import models_html

    simulate_export(tmp_path / "x", n=4, seed=3)
    st, tables = analyze(load_export(tmp_path / "x"))
    for a, t in st["tests"].items():
        if t["t"] is not None:
            assert np.sign(t["cohen_d"]) == np.sign(t["t"]) == np.sign(sum(t["ci95"])), (a, t)
    write_outputs(st, tables, tmp_path / "out")
    html = (tmp_path / "out" / "report.html").read_text()
    assert not re.search(r"<td>0\.000\d*</td>", html)  # p < .001 reads "< .001" everywhere
    from analysis.report import figure_tables
    shown = models_html(figure_tables(st)["models"]).set_index("aspect")
    bounded = [a for a, b in st["models"].items() if "participant_method" in (b["lmm"].get("boundary") or [])]
    assert bounded, "seed 3 at n = 4 puts a slope variance at its boundary"
    for a in bounded:
        flags = shown.loc[a.replace("_", " "), "not fitted / flags"]
        assert "boundary" in flags and "paired t" in flags, flags
    assert "not one ordinal response" in shown.loc["overall", "not fitted / flags"]
    assert "forest plot" in html


def test_one_participant_has_no_sd_nan(tmp_path):
    """n = 1: the summary line says the SD is undefined, never "nan"."""
    assert run_cli("analyze", "simulate", "-n", "2", "-o", tmp_path / "e").returncode == 0
    gone = pd.read_csv(tmp_path / "e" / "participants.csv", dtype=str)["participant_id"].iloc[-1]
    for f in (tmp_path / "e").glob("*.csv"):  # the second participant taken out of every table
        df = pd.read_csv(f, dtype=str, keep_default_na=False)
        if "participant_id" in df.columns:
            df[df["participant_id"] != gone].to_csv(f, index=False)
    r = run_cli("analyze", tmp_path / "e", "-o", tmp_path / "o")
    assert r.returncode == 0, r.stderr
    assert "nan" not in r.stdout.lower() and "SD undefined with n = 1" in r.stdout, r.stdout
