"""analysis.models and analysis.power: the crossed mixed model recovers what it was given, is the
REML optimum, agrees with the paired t-test where the design makes them one; the ordinal model
keeps its error rate; degenerate inputs give reasons; power is reproducible and honest."""

import json
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pingouin as pg
import pytest

from analysis.lmm import _lmm_statsmodels, lmm, trial_points
from analysis.models import models
from analysis.ordinal import cumulative_logit, ordinal
from analysis.simulate import METHODS, Model, responses, simulate

LIPSYNC = Path(sys.executable).with_name("lipsync")


def crossed(rng, n, k, effect=0.5, sd_p=0.8, sd_slope=0.4, sd_phrase=0.4, sd_e=0.5):
    """A complete crossed design from the model itself (Gaussian, no rounding)."""
    p = np.repeat(np.arange(n), 2 * k)
    ph = np.tile(np.repeat(np.arange(k), 2), n)
    m = np.tile([0, 1], n * k)
    y = (3 + rng.normal(0, sd_p, n)[p] + rng.normal(0, sd_phrase, k)[ph]
         + (effect + rng.normal(0, sd_slope, n)[p]) * (m - 0.5) + 0.5 * effect
         + rng.normal(0, sd_e, len(p)))
    return pd.DataFrame({"participant_id": [f"P{i:03d}" for i in p], "phrase_id": [f"f{j}" for j in ph],
                         "method": np.where(m == 1, "constraint", "baseline"), "y": y})


def reml_loglike(d, variance):
    """statsmodels' REML log-likelihood of the crossed model at the given variances."""
    from statsmodels.regression.mixed_linear_model import MixedLM, MixedLMParams

    n = d["participant_id"].nunique()
    part = pd.Categorical(d["participant_id"]).codes
    phr = pd.Categorical(d["phrase_id"]).codes
    m = (d["method"] == "constraint").to_numpy(float)
    onehot = np.eye(n)[part]
    vc = {"participant": {0: onehot}, "phrase": {0: np.eye(phr.max() + 1)[phr]},
          "participant_method": {0: onehot * (m - m.mean())[:, None]}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # statsmodels calls this layout of components deprecated
        model = MixedLM(d["y"].to_numpy(), np.column_stack([np.ones(len(m)), m]), groups=np.zeros(len(m)),
                        exog_vc=vc)
        model.reml, model.cov_pen, model.fe_pen = True, None, None  # as fit() leaves them
        rel = np.maximum([variance[k] / variance["residual"] for k in model.exog_vc.names], 1e-9)
        params = MixedLMParams.from_components(fe_params=np.zeros(2), cov_re=np.zeros((0, 0)), vcomp=rel)
        return model.loglike(params, profile_fe=True)


def test_the_closed_form_is_the_reml_optimum():
    """On complete designs, boundary cases included, the closed form's likelihood is at least
    statsmodels' optimum, and equals its estimates where statsmodels converged inside."""
    rng = np.random.default_rng(5)
    agreed = 0
    for i in range(16):
        n, k = int(rng.integers(5, 40)), int(rng.integers(2, 6))
        sds = (dict(sd_p=0.8, sd_slope=0.5, sd_phrase=0.5) if i % 2 else
               dict(sd_p=rng.choice([0, 0.8]), sd_slope=rng.choice([0, 0.4]), sd_phrase=rng.choice([0, 0.4])))
        d = crossed(rng, n, k, **sds)
        ours = lmm(d, "y", ["baseline", "constraint"], 6)
        assert ours["fit"].startswith("REML, closed form")
        sm = _lmm_statsmodels(d, "y", ["baseline", "constraint"], True)
        ll_ours, ll_sm = reml_loglike(d, ours["variance"]), reml_loglike(d, sm["variance"])
        assert ll_ours >= ll_sm - 1e-6
        est, se = sm["effects"]["constraint"]
        assert ours["effects"]["constraint"]["estimate"] == pytest.approx(est, abs=1e-9)
        if sm["converged"] and not ours["boundary"] and abs(ll_ours - ll_sm) < 1e-6:  # one optimum
            agreed += 1
            assert ours["effects"]["constraint"]["se"] == pytest.approx(se, rel=1e-3)
            for key, v in sm["variance"].items():
                assert ours["variance"][key] == pytest.approx(v, rel=1e-3, abs=1e-5)
    assert agreed >= 2


def test_the_mixed_model_recovers_its_effect_and_variances():
    """200 designs of 30 participants x 6 phrases from known variances: the 95% CI covers the
    effect at its promised rate, and the variance estimates are unbiased on average."""
    rng = np.random.default_rng(11)
    truth = {"participant": 0.64, "participant_method": 0.16, "phrase": 0.16, "residual": 0.25}
    cover, est = 0, {k: [] for k in truth}
    vc_cover = dict.fromkeys(truth, 0)
    for _ in range(200):
        d = crossed(rng, 30, 6, effect=0.5, sd_p=0.8, sd_slope=0.4, sd_phrase=0.4, sd_e=0.5)
        r = lmm(d, "y", ["baseline", "constraint"], 6)
        lo, hi = r["effects"]["constraint"]["ci95"]
        cover += lo <= 0.5 <= hi
        for k in truth:
            est[k].append(r["variance"][k])
            ci = r["variance_ci95"][k]
            vc_cover[k] += bool(ci) and ci[0] <= truth[k] <= ci[1]
    assert 0.92 <= cover / 200 <= 0.98
    assert 0.91 <= vc_cover["residual"] / 200 <= 0.99  # exact chi-square (0.94 over 600 designs)
    for k in ("participant", "participant_method"):  # Satterthwaite: approximate
        assert 0.88 <= vc_cover[k] / 200 <= 0.99, (k, vc_cover[k])
    for k in ("participant", "participant_method", "residual"):
        assert np.mean(est[k]) == pytest.approx(truth[k], rel=0.1), k
    assert np.mean(est["phrase"]) == pytest.approx(truth["phrase"], rel=0.3)  # 6 phrases only


def test_an_unbalanced_design_is_fitted_by_statsmodels():
    rng = np.random.default_rng(2)
    estimates = []
    for _ in range(12):
        d = crossed(rng, 24, 4, effect=0.5)
        d = d.drop(index=rng.choice(len(d), 10, replace=False))
        r = lmm(d, "y", ["baseline", "constraint"], 6)
        assert r["fit"] == "REML, statsmodels MixedLM" and isinstance(r["converged"], bool)
        e = r["effects"]["constraint"]
        assert "z" in e and e["df"] is None and e["se"] > 0
        estimates.append(e["estimate"])
    assert np.mean(estimates) == pytest.approx(0.5, abs=0.1)


def test_with_one_phrase_the_mixed_model_is_the_paired_t_test():
    rng = np.random.default_rng(1)
    d = crossed(rng, 14, 1, effect=0.4)
    r = lmm(d, "y", ["baseline", "constraint"], 6)
    assert "one phrase" in r["note"] and r["formula"] == "rating ~ method + (1 | participant)"
    e = r["effects"]["constraint"]
    x, y = (d[d["method"] == m].sort_values("participant_id")["y"].to_numpy() for m in ("constraint", "baseline"))
    t = pg.ttest(x, y, paired=True).iloc[0]
    assert e["t"] == pytest.approx(t["T"]) and e["p"] == pytest.approx(t["p_val"])
    assert e["df"] == t["dof"] and e["ci95"] == pytest.approx(list(t["CI95"]), abs=0.006)
    assert r["variance"]["phrase"] is None and r["variance"]["participant_method"] is None


def test_through_the_whole_analysis_one_phrase_agrees_with_the_t_test(tmp_path):
    from analysis.load import StudyData
    from analysis.run import analyze

    t = simulate(20, 3, phrases=("secret",))
    ratings = t["ratings"][~t["ratings"]["practice"]]
    st, _ = analyze(StudyData(t["participants"], ratings, t["questionnaire"], t["tlx"], t["tlx_pairs"]))
    for a in ("natural", "overall"):
        m, test = st["models"][a]["lmm"]["effects"]["constraint"], st["tests"][a]
        assert m["t"] == pytest.approx(test["t"]) and m["p"] == pytest.approx(test["p"])
        assert m["estimate_percent"] == pytest.approx(sum(test["ci95"]) / 2, abs=0.01)
    assert any("one phrase" in n for n in st["notes"])


def test_the_model_recovers_the_simulators_effect_from_exports():
    """Simulated exports (rounded, clipped 7-point responses): the overall rating's CI covers
    the effect on the response scale (from 40,000 simulated participants) at about 95%."""
    model = Model(presence_gain=0.0)
    rng = np.random.default_rng(0)
    big = responses(rng, rng.normal(0, model.participant_sd, 40000), np.zeros(40000), 3, METHODS, model)
    from study_app.contract import aspects, reversed_aspects

    rev = np.array([a in reversed_aspects() for a in aspects()])
    overall = np.where(rev, 6 - big, big).mean(axis=-1)
    truth = float((overall[:, :, 1] - overall[:, :, 0]).mean())
    assert 0.6 < truth < 0.85  # rounding and clipping shrink the latent 0.8 a little
    cover, runs = 0, 120
    for seed in range(runs):
        t = simulate(30, 100 + seed, model=model)
        trials, top = trial_points(t["ratings"][~t["ratings"]["practice"]])
        lo, hi = lmm(trials, "overall", list(METHODS), top)["effects"]["constraint"]["ci95"]
        cover += lo <= truth <= hi
    assert 0.88 <= cover / runs <= 0.99


def test_the_cumulative_logit_is_statsmodels_ordered_model():
    """Our fit on distinct rows with counts against OrderedModel on every row: the same
    estimates, log-likelihood and cluster-robust standard errors."""
    from statsmodels.miscmodels.ordinal_model import OrderedModel

    for seed in (1, 2, 3):
        t = simulate(25, seed)
        a = t["ratings"][~t["ratings"]["practice"] & (t["ratings"]["aspect"] == "quality")]
        x = pd.DataFrame({"m": (a["method"] == "constraint").astype(float) - 0.5,
                          "s": a.groupby("participant_id")["response"].transform("mean")})
        x["s"] -= x["s"].mean()
        groups = pd.factorize(a["participant_id"])[0]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ref = OrderedModel(pd.Series(pd.Categorical(a["response"], ordered=True), index=a.index), x,
                               distr="logit").fit(method="bfgs", disp=False, maxiter=1000, gtol=1e-8,
                                                  cov_type="cluster", cov_kwds={"groups": groups})
        ours = cumulative_logit(np.searchsorted(np.sort(a["response"].unique()), a["response"]),
                                x.to_numpy(), groups)
        assert ours["params"] == pytest.approx(ref.params.to_numpy(), abs=1e-5)
        assert ours["loglike"] == pytest.approx(ref.llf, abs=1e-8)
        assert np.sqrt(np.diag(ours["cov"])) == pytest.approx(ref.bse.to_numpy(), rel=1e-3)


def test_the_ordinal_model_sees_the_direction_and_keeps_its_error_rate():
    better = simulate(30, 4)
    r = ordinal(better["ratings"][~better["ratings"]["practice"]], "natural", list(METHODS))
    e = r["effects"]["constraint"]
    assert e["odds_ratio"] > 1 and e["ci95"][0] > 1 and e["p"] < 0.01
    assert r["se_type"] == "cluster-robust by participant" and r["converged"]
    worse = ordinal(better["ratings"][~better["ratings"]["practice"]], "robotic", list(METHODS))
    assert worse["effects"]["constraint"]["odds_ratio"] < 1  # less robotic
    rejected, runs = 0, 60
    for seed in range(runs):
        t = simulate(30, 500 + seed, effect=0.0, model=Model(presence_gain=0.0))
        p = ordinal(t["ratings"][~t["ratings"]["practice"]], "natural", list(METHODS))["effects"]["constraint"]["p"]
        rejected += p < 0.05
    assert rejected / runs <= 0.13  # 0.05 promised; 60 runs and clustered errors with 30 clusters


def test_degenerate_inputs_give_reasons_not_numbers():
    t = simulate(12, 1)
    r = t["ratings"][~t["ratings"]["practice"]]
    one_method = r[r["method"] == "baseline"]
    out = models(one_method, ["baseline"])
    assert "one method" in out["natural"]["lmm"]["reason"] and "one method" in out["natural"]["ordinal"]["reason"]
    two = r[r["participant_id"].isin(["P001", "P002"])]
    out = models(two, list(METHODS))
    assert "at least 3 participants" in out["overall"]["lmm"]["reason"]
    same = r.assign(response=3, percent=50.0)
    out = models(same, list(METHODS))
    assert "every rating is the same" in out["natural"]["lmm"]["reason"]
    assert "same scale point" in out["natural"]["ordinal"]["reason"]
    # every baseline 0 and every constraint 6: the ordinal model cannot give a finite effect
    split = r.assign(response=np.where(r["method"] == "constraint", 6, 0))
    o = ordinal(split, "natural", list(METHODS))
    assert "reason" in o or np.isfinite(o["effects"]["constraint"]["log_odds"])
    for block in (models(one_method, ["baseline"]), models(two, list(METHODS)), models(same, list(METHODS))):
        json.dumps(block, allow_nan=False)  # no NaN or infinity reaches stats.json


def test_power_is_reproducible_monotone_and_keeps_alpha():
    from analysis.power import power_curve

    a = power_curve([10, 30], 0.3, sims=60, seed=4, jobs=1)
    b = power_curve([10, 30], 0.3, sims=60, seed=4, jobs=2)
    assert a == b  # the same studies whatever the number of workers
    assert all(a["rows"][1][t] >= a["rows"][0][t] for t in ("t_test", "wilcoxon", "lmm"))
    assert a["rows"][1]["t_test"] > 0.9
    null = power_curve([20], 0.0, sims=400, seed=1, jobs=2)["rows"][0]
    for t in ("t_test", "wilcoxon", "lmm"):
        assert 0.02 <= null[t] <= 0.085, (t, null[t])
        lo, hi = null[f"{t}_ci95"]
        assert lo < null[t] < hi


def test_power_command(tmp_path):
    out = tmp_path / "power"
    r = subprocess.run([LIPSYNC, "analyze", "power", "--effect", "0.25", "--phrases", "3",
                        "--participants", "6..30:8", "--sims", "40", "--icc", "0.5", "-o", out],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    result = json.loads((out / "power.json").read_text())
    assert [row["participants"] for row in result["rows"]] == [6, 14, 22, 30]
    assert result["model"]["icc"] == pytest.approx(0.5)
    table = pd.read_csv(out / "power.csv")
    assert list(table["participants"]) == [6, 14, 22, 30] and (out / "power.png").stat().st_size > 5000
    assert "80% at n =" in r.stdout
    for bad, flag in ((["--participants", "2..10"], "--participants"), (["--participants", "ten"], "--participants"),
                      (["--icc", "1.5"], "--icc"), (["--sims", "3"], "--sims")):
        r = subprocess.run([LIPSYNC, "analyze", "power", "--effect", "0.3", *bad, "-o", tmp_path / "x"],
                           capture_output=True, text=True)
        assert r.returncode == 2 and flag in r.stderr, r.stderr
    assert not (tmp_path / "x").exists()


def test_the_report_shows_the_models(tmp_path):
    from analysis.load import load_export
    from analysis.report import write_outputs
    from analysis.run import analyze
    from analysis.simulate import simulate_export

    simulate_export(tmp_path / "e", 20, 2)
    st, tables = analyze(load_export(tmp_path / "e"))
    write_outputs(st, tables, tmp_path / "o")
    html = (tmp_path / "o" / "report.html").read_text()
    assert "Mixed and ordinal models" in html and "odds ratio" in html
    saved = json.loads((tmp_path / "o" / "stats.json").read_text())
    assert set(saved["models"]) == {*st["ratings"]["baseline"]}
    assert saved["models"]["overall"]["lmm"]["effects"]["constraint"]["estimate_percent"] > 0
    csv = pd.read_csv(tmp_path / "o" / "models.csv")
    assert len(csv) == 8 and csv["odds_ratio"].notna().sum() == 7
