"""``rrmon simulate`` never leaves a half-written or mismatched pair, never eats an input."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from rrmon import cli
from rrmon.errors import UsageError
from rrmon.simulate import Scenario, simulate
from rrmon.simulate import encode as encode_mod

pytestmark = pytest.mark.slow
KW = dict(duration_s=2.0, resolution=(160, 96), fps=10.0)


def _run(monkeypatch, *args: str) -> int:
    monkeypatch.setattr(sys, "argv", ["rrmon", "simulate", *args])
    try:
        cli.main()
    except SystemExit as exc:
        return int(exc.code or 0)
    return 0


def test_an_interrupted_run_keeps_the_previous_pair(tmp_path, monkeypatch) -> None:
    out = tmp_path / "v.mp4"
    simulate(Scenario(seed=1, **KW), out)
    before = out.read_bytes(), out.with_suffix(".json").read_bytes()
    written = []
    original = encode_mod.H264Writer.write

    def interrupt_after_five(self, i420: np.ndarray) -> None:
        written.append(1)
        if len(written) > 5:
            raise KeyboardInterrupt
        original(self, i420)

    monkeypatch.setattr(encode_mod.H264Writer, "write", interrupt_after_five)
    with pytest.raises(KeyboardInterrupt):
        simulate(Scenario(seed=2, **KW), out)
    assert len(written) == 6
    assert (out.read_bytes(), out.with_suffix(".json").read_bytes()) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.json", "v.mp4"]


def test_a_finished_run_replaces_the_pair_and_leaves_no_temporary(tmp_path) -> None:
    out = tmp_path / "v.mp4"
    first = simulate(Scenario(seed=1, **KW), out)
    second = simulate(Scenario(seed=2, **KW), out)
    assert first["scenario"]["seed"] == 1 and second["scenario"]["seed"] == 2
    assert '"seed": 2' in out.with_suffix(".json").read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.json", "v.mp4"]


def test_the_output_may_not_be_an_input(tmp_path, monkeypatch) -> None:
    from rrmon.simulate.person import _asset

    photo = tmp_path / "me.jpg"
    photo.write_bytes(_asset("bus.jpg").read_bytes())
    video = tmp_path / "me.mp4"
    with pytest.raises(UsageError, match="would overwrite an input"):
        simulate(Scenario(person=str(photo), **KW), photo)  # OUT is the photo itself
    assert photo.read_bytes() == _asset("bus.jpg").read_bytes()
    belt = tmp_path / "me.json"  # the sidecar of me.mp4 would be the breathing file
    t = np.arange(0, 5, 0.04)
    np.savetxt(belt, np.c_[t, np.sin(t)], delimiter=",", header="time,resp", comments="")
    with pytest.raises(UsageError, match="would overwrite an input"):
        simulate(Scenario(breathing=f"file:{belt}", **KW), video)
    assert not video.exists()
    code = _run(
        monkeypatch, str(photo.with_suffix(".mp4")), "--person", str(photo), "--duration", "1"
    )
    assert code == 0  # a different name is fine
    link = tmp_path / "link.mp4"
    link.symlink_to(photo)
    assert _run(monkeypatch, str(link), "--person", str(photo), "--duration", "1") == 2
    assert photo.read_bytes() == _asset("bus.jpg").read_bytes()


def test_a_bad_option_says_so_before_any_word_of_replacing(tmp_path, monkeypatch, capsys) -> None:
    out = tmp_path / "v.mp4"
    simulate(Scenario(seed=1, **KW), out)
    before = out.read_bytes(), out.with_suffix(".json").read_bytes()
    code = _run(monkeypatch, str(out), "--robot-motion", "trot", "--gait", "gallop")
    err = capsys.readouterr().err
    assert code == 2 and "--gait" in err and "replacing" not in err
    assert (out.read_bytes(), out.with_suffix(".json").read_bytes()) == before
