"""Smoke tests of the learning reproductions (quick configurations)."""

import math

import pytest

from psom.reproduce import Context, registry


def _rows(name, **kw):
    result = registry()[name].run(Context(quick=True, **kw))
    return {(r.label, r.quantity): r.measured for r in result.rows}, result


def test_fig_4_8_learns_the_parabola():
    rows, _ = _rows("fig-4.8")
    before = rows[("before learning", "RMS deviation of M from x1^2")]
    after = rows[("after 300 steps (eps 0.8 -> 0.1)", "RMS deviation of M from x1^2")]
    assert before > 0.3 and after < 0.1


def test_fig_4_9_rule_4_15_is_unstable():
    rows, _ = _rows("fig-4.9")
    quantity = "max |x2(x1) - x1^2| over x1 in [-1, 1]"
    assert rows[("Eq. 4.15, epoch 4", quantity)] > 0.05
    assert rows[("Eq. 4.14, epoch 4", quantity)] < 1e-3  # search tolerance only


def test_fig_5_5_fit_beats_direct_assignment():
    rows, _ = _rows("fig-5.5")
    q = "mean |dx456|"
    direct = rows[("jittered (0.25 spacing), direct assignment", q)]
    fitted = rows[("jittered (0.25 spacing), psom.fit on 27 samples", q)]
    assert 0.0 < fitted < direct < 0.2


def test_fig_8_8_adaptation_reduces_the_error(tmp_path):
    pytest.importorskip("matplotlib")
    rows, result = _rows("fig-8.8", plots_dir=tmp_path)
    start = rows[("noisy construction (0 steps)", "mean |dr|")]
    trained = rows[("after 150 steps, l_z = 200 mm", "mean |dr|")]
    jumped = rows[("tool +150 mm, right after the change (150 steps)", "mean |dr|")]
    final = rows[("after 300 steps, l_z = 350 mm", "mean |dr|")]
    assert 30.0 < start < 150.0
    assert trained < 0.6 * start
    assert jumped > 2.0 * trained
    assert final < 0.6 * jumped and not math.isnan(final)
    assert [p.name for p in result.figures] == ["fig-8.8.png"]
