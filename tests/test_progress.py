"""progress=True shows a tqdm bar where tqdm is installed and is silent without it."""

import sys

import numpy as np
import pytest

import psom
from psom import _progress


def samples():
    return np.random.default_rng(0).uniform(size=(60, 2))


def test_library_calls_are_silent_by_default(capsys):
    psom.self_organize(samples(), (3, 3), steps=5, random_state=0)
    assert capsys.readouterr().err == ""


def test_self_organize_and_adapt_show_a_tqdm_bar(capsys):
    pytest.importorskip("tqdm")
    psom.self_organize(samples(), (3, 3), steps=5, random_state=0, progress=True)
    assert "self-organize" in capsys.readouterr().err
    model = psom.PSOM([[-1.0, 0.0], [0.0, 0.0], [1.0, 0.0]])
    x1 = np.linspace(-1, 1, 20)
    model.adapt(np.stack([x1, x1 ** 2], axis=1), [1.0, 0.0], rate=0.5, progress=True)
    assert "adapt" in capsys.readouterr().err


def test_without_tqdm_library_calls_stay_silent_and_the_cli_prints_lines(capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "tqdm.auto", None)
    psom.self_organize(samples(), (3, 3), steps=5, random_state=0, progress=True)
    assert capsys.readouterr().err == ""
    bar = _progress.progress_bar(2, enabled=True, fallback="lines")
    for name in ("first", "second"):
        bar.set_description(name)
        bar.update()
    assert capsys.readouterr().err.splitlines() == ["[1/2] first", "[2/2] second"]
