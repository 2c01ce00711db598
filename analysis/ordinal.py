"""The ordinal model of the raw 7-point responses: a cumulative logit (proportional odds) model.

Per aspect, the responses 0 .. scale_points - 1 are modelled as ordered categories,
P(response <= j) = logistic(threshold_j - x b), with x the method dummies centred within
participant (the within-person contrast: a participant's own standard cannot pass for a method
effect) and the participant's mean response on that aspect (their standard, centred), and
standard errors clustered by participant (each rates every method several times). The method's
odds ratio exp(b) > 1 means higher ratings on that statement under the method. No mixed ordinal
model is kept in a maintained Python package that runs here, so the repeated measures enter
through the centring and the clustered errors.

`cumulative_logit` fits it by maximum likelihood with the exact gradient on the distinct rows of
the data with their counts (a study has few: two centred method values, a few dozen personal
standards, seven responses), so 10,000 participants cost what 30 do; it is statsmodels'
OrderedModel (same parametrisation: the first threshold, then log increments) with its
cluster-robust covariance, which a test checks to 1e-5, without its numerical derivatives.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import optimize, stats
from scipy.special import expit

from analysis.lmm import MIN_PARTICIPANTS, Z95


def _bounds(params: np.ndarray, x: np.ndarray, y: np.ndarray):
    k = x.shape[1]
    raw = params[k:]
    thresh = np.concatenate(([-np.inf], np.cumsum(np.concatenate((raw[:1], np.exp(raw[1:])))), [np.inf]))
    xb = x @ params[:k]
    return thresh[y] - xb, thresh[y + 1] - xb, raw


def _loglike_score(params, x, y, levels):
    """Per-row log-likelihood and score (rows x parameters)."""
    low, upp, raw = _bounds(params, x, y)
    prob = expit(upp) - expit(low) + 1e-20
    f_low, f_upp = expit(low) * expit(-low), expit(upp) * expit(-upp)
    score = np.empty((len(y), x.shape[1] + levels - 1))
    score[:, : x.shape[1]] = ((f_low - f_upp) / prob)[:, None] * x
    d_thresh = np.zeros((len(y), levels - 1))
    rows = np.arange(len(y))
    up, lo = y < levels - 1, y > 0
    d_thresh[rows[up], y[up]] += f_upp[up] / prob[up]
    d_thresh[rows[lo], y[lo] - 1] -= f_low[lo] / prob[lo]
    # thresholds are a_1, a_1 + exp(a_2), ...: a_i moves every threshold from the i-th on
    tail = np.cumsum(d_thresh[:, ::-1], axis=1)[:, ::-1]
    score[:, x.shape[1]:] = tail * np.concatenate(([1.0], np.exp(raw[1:])))[None, :]
    return np.log(prob), score


def cumulative_logit(y: np.ndarray, x: np.ndarray, groups: np.ndarray) -> dict:
    """Fit the cumulative logit model of integer categories ``y`` (0 .. J-1, each present) on
    ``x`` (observations x predictors, no constant), with covariance clustered by ``groups``.
    Returns params (predictors, then thresholds as first + log increments), their cluster-robust
    covariance, the log-likelihood and whether the optimizer converged."""
    y = np.asarray(y, dtype=int)
    x = np.asarray(x, dtype=float)
    levels = int(y.max()) + 1
    k = x.shape[1]
    table = np.column_stack([x, y])
    unique, row_of, counts = np.unique(table, axis=0, return_inverse=True, return_counts=True)
    row_of = row_of.ravel()
    ux, uy, w = unique[:, :k], unique[:, k].astype(int), counts.astype(float)
    cum = np.cumsum(np.bincount(y, minlength=levels))[:-1] / len(y)
    start_thresh = np.log(cum / (1 - cum))
    start = np.concatenate((np.zeros(k), start_thresh[:1], np.log(np.maximum(np.diff(start_thresh), 1e-3))))

    def objective(params):
        ll, score = _loglike_score(params, ux, uy, levels)
        return -(w @ ll), -(w @ score)

    res = optimize.minimize(objective, start, jac=True, method="BFGS",
                            options={"gtol": 1e-8, "maxiter": 1000})
    params = res.x

    def total_score(p):
        return w @ _loglike_score(p, ux, uy, levels)[1]

    hess = optimize.approx_fprime(params, total_score, 1e-6)
    hess = (hess + hess.T) / 2
    ll, score = _loglike_score(params, ux, uy, levels)
    obs_score = score[row_of]
    g_codes = pd.factorize(pd.Series(groups))[0]
    n_groups = int(g_codes.max()) + 1
    meat_rows = np.zeros((n_groups, score.shape[1]))
    np.add.at(meat_rows, g_codes, obs_score)  # each cluster's summed score
    n, n_params = len(y), len(params)
    correction = n_groups / (n_groups - 1) * (n - 1) / (n - n_params)  # statsmodels' default
    bread = np.linalg.inv(-hess)
    cov = bread @ (meat_rows.T @ meat_rows) @ bread * correction
    # BFGS reports "precision loss" at a tight tolerance even at the optimum: judge the gradient
    gradient = np.abs(w @ score).max()
    return {"params": params, "cov": cov, "loglike": float(w @ ll),
            "converged": bool(res.success or gradient < 1e-6 * n)}


def ordinal(ratings: pd.DataFrame, aspect: str, methods: list[str]) -> dict:
    """The cumulative logit model of one aspect's raw responses (see the module docstring), or
    the reason it could not be fitted."""
    d = ratings[ratings["aspect"] == aspect]
    n_p = d["participant_id"].nunique()
    out: dict = {"n_obs": len(d), "n_participants": n_p, "reference": methods[0]}
    if len(methods) < 2:
        return {**out, "reason": "one method: there is no method effect to estimate"}
    if n_p < MIN_PARTICIPANTS:
        return {**out, "reason": f"needs at least {MIN_PARTICIPANTS} participants (has {n_p})"}
    levels = np.sort(d["response"].unique())
    if len(levels) < 2:
        return {**out, "reason": "every response is the same scale point: no thresholds to fit"}
    x = pd.DataFrame(index=d.index)
    for m in methods[1:]:
        dummy = (d["method"] == m).astype(float)
        x[m] = dummy - dummy.groupby(d["participant_id"]).transform("mean")
    standard = d.groupby("participant_id")["response"].transform("mean")
    x["participant_standard"] = standard - standard.mean()
    x = x.loc[:, x.std(ddof=0) > 0]
    if not any(m in x for m in methods[1:]):
        return {**out, "reason": "no participant rated more than one method"}
    codes = np.searchsorted(levels, d["response"].to_numpy())
    try:
        fit = cumulative_logit(codes, x.to_numpy(), d["participant_id"].to_numpy())
    except (np.linalg.LinAlgError, ValueError, FloatingPointError) as e:
        return {**out, "reason": f"the model could not be fitted ({e})"}
    effects = {}
    for i, m in enumerate(x.columns):
        if m not in methods:
            continue
        b, se = float(fit["params"][i]), float(np.sqrt(max(fit["cov"][i, i], 0.0)))
        if not (np.isfinite(b) and np.isfinite(se) and se > 0 and abs(b) < 20):
            return {**out, "reason": "the fit did not give a finite method effect (the responses separate "
                                     "the methods perfectly, or too few of them)"}
        effects[m] = {"log_odds": b, "se": se, "z": b / se, "p": float(2 * stats.norm.sf(abs(b / se))),
                      "odds_ratio": float(np.exp(b)),
                      "ci95": [float(np.exp(b - Z95 * se)), float(np.exp(b + Z95 * se))]}
    return {**out, "categories": [int(v) for v in levels], "effects": effects,
            "converged": fit["converged"],
            "predictors": "method dummies centred within participant; the participant's mean response",
            "se_type": "cluster-robust by participant"}
