import pytest

from upp.eval.metrics import markdown_table, summarize, wilson_interval


def test_wilson_interval_reference_values():
    # Reference values (Wilson 1927; e.g. statsmodels proportion_confint(method="wilson")).
    r = wilson_interval(17, 20)
    assert r.value == pytest.approx(0.85)
    assert r.low == pytest.approx(0.6396, abs=1e-4)
    assert r.high == pytest.approx(0.9476, abs=1e-4)
    r = wilson_interval(0, 10)
    assert r.low == 0.0 and r.high == pytest.approx(0.2775, abs=1e-4)
    r = wilson_interval(10, 10)
    assert r.high == 1.0 and r.low == pytest.approx(0.7225, abs=1e-4)


def test_wilson_interval_contains_estimate_and_shrinks_with_n():
    small, big = wilson_interval(5, 10), wilson_interval(50, 100)
    assert small.low < 0.5 < small.high and big.low < 0.5 < big.high
    assert big.high - big.low < small.high - small.low


def test_wilson_rejects_bad_counts():
    with pytest.raises(ValueError, match="n=0"):
        wilson_interval(0, 0)
    with pytest.raises(ValueError, match="got 11"):
        wilson_interval(11, 10)


def test_summarize_per_task():
    records = [
        {"task": "grouping", "success": True, "errors": {"pair_distance_m": 0.02}, "length": 10},
        {"task": "grouping", "success": False, "errors": {"pair_distance_m": 0.08}, "length": 30},
        {"task": "displacement", "success": True, "errors": {"goal_distance_m": 0.01}, "length": 20},
    ]
    s = summarize(records)
    assert list(s) == ["displacement", "grouping"]
    assert s["grouping"]["success_rate"] == 0.5 and s["grouping"]["episodes"] == 2
    assert s["grouping"]["mean_errors"]["pair_distance_m"] == pytest.approx(0.05)
    assert s["grouping"]["mean_length"] == 20
    table = markdown_table(s, "Table I")
    assert "| grouping | 50 |" in table and table.startswith("### Table I")
