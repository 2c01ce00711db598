from collections import Counter
from itertools import pairwise

import pytest
from hypothesis import given
from hypothesis import strategies as st

from study_app.design import trial_order, williams_rows

CONDS = [(p, m) for p in ("secret", "fine", "believe") for m in ("baseline", "constraint")]


@given(st.integers(0, 2**32 - 1))
def test_random_is_a_reproducible_permutation(seed):
    a = trial_order(CONDS, "random", seed)
    assert sorted(a) == sorted(CONDS) and a == trial_order(CONDS, "random", seed)


@given(st.integers(0, 2**32 - 1))
def test_no_repeat_never_repeats_a_phrase(seed):
    order = trial_order(CONDS, "random_no_repeat", seed)
    assert sorted(order) == sorted(CONDS)
    assert all(a[0] != b[0] for a, b in pairwise(order))


def test_no_repeat_orders_vary_and_cover_all_valid_starts():
    starts = Counter(trial_order(CONDS, "random_no_repeat", s)[0] for s in range(600))
    assert set(starts) == set(CONDS) and min(starts.values()) > 50


@pytest.mark.parametrize("n", [2, 3, 4, 5, 6, 7])
def test_williams_square_is_balanced(n):
    rows = williams_rows(n)
    assert len(rows) == (n if n % 2 == 0 else 2 * n)
    for pos in range(n):
        assert Counter(r[pos] for r in rows) == Counter({c: len(rows) // n for c in range(n)})
    adj = Counter((a, b) for r in rows for a, b in pairwise(r))
    assert len(set(adj.values())) == 1 and len(adj) == n * (n - 1)


def test_latin_square_by_enrolment():
    orders = [trial_order(CONDS, "latin_square", enrolment_index=i) for i in range(6)]
    for pos in range(6):
        assert len({o[pos] for o in orders}) == 6
    assert trial_order(CONDS, "latin_square", enrolment_index=6) == orders[0]


def test_errors():
    with pytest.raises(ValueError, match="unknown ordering scheme"):
        trial_order(CONDS, "shuffle", 1)
    with pytest.raises(ValueError, match="seed"):
        trial_order(CONDS, "random")
    with pytest.raises(ValueError, match="too many"):
        trial_order([("a", "x"), ("a", "y"), ("b", "x")] + [("a", "z")], "random_no_repeat", 1)
