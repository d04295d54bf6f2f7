"""Configuration mistakes (issue 8): the field's name and what is allowed, before any work."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from test_faults_input import assert_one_line_error, run_main
from test_live_data import ROI, breathing_frames, write_mp4

from rrmon.config import load_profile
from rrmon.errors import EXIT_USAGE, ConfigError


def _load(tmp_path: Path, text: str):
    path = tmp_path / "my.yaml"
    path.write_text(text)
    return load_profile("spot", path)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        # unknown keys: the path of the key and the settings that exist there
        ("selecton: {dim: nir}\n", ["selecton: unknown setting", "selection", "thresholds"]),
        (
            "thresholds:\n  rgb: {sqi_mn: 0.3}\n",
            ["thresholds.rgb.sqi_mn: unknown setting", "sqi_min, flatness_max, prominence_min"],
        ),
        ("pose: {redetect: 5}\n", ["pose.redetect: unknown setting", "redetect_s"]),
        # wrong types
        ("pose: {redetect_s: soon}\n", ["pose.redetect_s", "valid number"]),
        ("signal: {grid_size: 8.5}\n", ["signal.grid_size", "integer"]),
        ("window: [1, 2]\n", ["window", "WindowConfig"]),
        # out of range: the bound broken and the whole allowed range
        (
            "thresholds:\n  rgb: {flatness_max: 7.5}\n",
            ["thresholds.rgb.flatness_max", "less than or equal to 1", "allowed: > 0 and <= 1"],
        ),
        ("pose: {min_keypoint_conf: -0.1}\n", ["pose.min_keypoint_conf", "allowed: >= 0 and <= 1"]),
        ("signal: {top_k: 0}\n", ["signal.top_k", "allowed: >= 1 and <= 1024"]),
        # nan and inf are no numbers, not out of range (--horizon nan said "<= 86400")
        ("rate: {horizon_s: .nan}\n", ["rate.horizon_s", "finite number", "allowed: > 0"]),
        ("pose: {redetect_s: .inf}\n", ["pose.redetect_s", "finite number", "allowed: >= 0"]),
        ("selection: {dark_max_brightness: 90}\n", ["dark_max_brightness must not exceed"]),
        ("signal: {band_bpm: [35, 8]}\n", ["band_bpm must be (low, high)"]),
        # fixed sets: every allowed value is named
        (
            "selection: {dim: infrared}\n",
            ["selection.dim", "'rgb', 'nir', 'thermal' or 'lowlight'"],
        ),
        ("sqi: {spectrum: top3}\n", ["sqi.spectrum", "'topk' or 'top1'"]),
        ("thresholds:\n  uv: {sqi_min: 0.3}\n", ["thresholds.uv", "'rgb', 'nir'"]),
        # not settings at all
        ("thresholds: [unclosed\n", ["not valid YAML"]),
        ("- just\n- a list\n", ["expected a mapping"]),
    ],
)
def test_config_error_names_the_field_and_what_is_allowed(
    tmp_path: Path, text: str, expected: list[str]
) -> None:
    with pytest.raises(ConfigError) as info:
        _load(tmp_path, text)
    message = str(info.value)
    assert message.startswith(str(tmp_path / "my.yaml"))
    for part in expected:
        assert part in message, message


def test_valid_override_is_applied(tmp_path: Path) -> None:
    profile = _load(tmp_path, "thresholds:\n  rgb: {sqi_min: 0.3}\npose: {redetect_s: 5}\n")
    assert profile.thresholds_for("rgb").sqi_min == 0.3
    assert profile.pose.redetect_s == 5
    assert (
        profile.thresholds_for("rgb").flatness_max
        == load_profile("spot").thresholds["rgb"].flatness_max
    )


def test_unknown_platform_and_missing_file_list_what_exists(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="generic, spot, vision60, husky"):
        load_profile("atlas")
    with pytest.raises(ConfigError, match="configuration file not found"):
        load_profile("generic", tmp_path / "nope.yaml")


@pytest.fixture(scope="module")
def video(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_mp4(tmp_path_factory.mktemp("cfg") / "v.mp4", breathing_frames(25.0))


def test_cli_reports_config_error_before_any_work(video, tmp_path, monkeypatch, capsys) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("thresholds:\n  rgb: {flatness_max: 7.5}\n")
    out = tmp_path / "out"
    import rrmon.session.analysis as analysis

    def no_decoding(*_a, **_k):
        raise AssertionError("the input was opened before the configuration was checked")

    monkeypatch.setattr(analysis, "open_source", no_decoding)
    code, _stdout, err = run_main(
        monkeypatch, capsys, "analyze", str(video), "--config", str(bad), "--out", str(out)
    )
    assert code == EXIT_USAGE
    assert_one_line_error(err, bad, "thresholds.rgb.flatness_max")
    assert not out.exists()


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--platform", "atlas"], ["generic, spot, vision60, husky"]),
        (["--modality", "uv"], ["auto, rgb, nir, thermal, lowlight"]),
        (["--roi", "1,2,3"], ["four numbers"]),
    ],
)
def test_cli_bad_option_values_name_the_allowed_ones(
    video, monkeypatch, capsys, args, words
) -> None:
    code, _stdout, err = run_main(monkeypatch, capsys, "analyze", str(video), *args, "-q")
    assert code == EXIT_USAGE
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    for word in words:
        assert word in err


@pytest.mark.slow
def test_real_command_line_config_error_is_exit_2(video, tmp_path) -> None:
    bad = tmp_path / "typo.yaml"
    bad.write_text("pose: {redetect: 5}\n")
    proc = subprocess.run(
        [sys.executable, "-m", "rrmon", "analyze", str(video), "--roi", ROI, "--config", str(bad)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == EXIT_USAGE
    assert_one_line_error(proc.stderr, bad, "pose.redetect: unknown setting", "redetect_s")


# --- hostile YAML: aliases, nesting, size, booleans (issue 24, item 15 and low) -------


def _bomb(levels: int, width: int = 9) -> str:
    """A "billion laughs" document: ``width ** levels`` values from a few lines."""
    lines = [f"l0: &l0 [{', '.join(['x'] * width)}]"]
    for i in range(1, levels):
        lines.append(f"l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * width)}]")
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (_bomb(7), "expands to more than"),  # 4.8 million values from 7 lines
        ("a: &a [1, *a]\n", "refers to the value that contains it"),
        ("x: " + "[" * 5000 + "]" * 5000 + "\n", "nested more than"),  # was a RecursionError
        ("x: " + "{a: " * 80 + "1" + "}" * 80 + "\n", "nested more than"),
        ("pose: {redetect_s: true}\n", "redetect_s must be a number, not true"),  # was 1 s
        ("signal: {grid_size: false}\n", "grid_size must be a number, not false"),
        ("rate: {horizon_s: yes}\n", "horizon_s must be a number, not true"),
    ],
)
def test_hostile_yaml_is_a_config_error(tmp_path: Path, text: str, expected: str) -> None:
    with pytest.raises(ConfigError, match=expected):
        _load(tmp_path, text)


def test_a_10_mb_config_is_refused_by_its_size(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="is not a configuration file"):
        _load(tmp_path, 'description: "' + "x" * 10_000_000 + '"\n')


def test_a_manifest_with_an_alias_bomb_is_refused(tmp_path: Path) -> None:
    """Item 15: an alias bomb in an extra column made ``evaluate`` hang at 3.2 GB."""
    from rrmon.errors import InputError
    from rrmon.evaluate.manifest import load_manifest

    manifest = tmp_path / "m.yaml"
    bomb = _bomb(7).replace("\n", "\n  ")
    manifest.write_text(f"defs:\n  {bomb}\nsessions:\n  - path: v.mp4\n    note: *l6\n")
    with pytest.raises(InputError, match="expands to more than"):
        load_manifest(manifest)


def test_yaml_aliases_of_reasonable_size_still_work(tmp_path: Path) -> None:
    base = "rgb: &t {sqi_min: 0.3, flatness_max: 0.6, prominence_min: 3.0}\n"
    profile = _load(tmp_path, f"thresholds:\n  {base}  nir: *t\n")
    assert profile.thresholds["nir"].sqi_min == 0.3
