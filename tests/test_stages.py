"""The stage clock of ``calbench run`` and the README's per-stage figures (docs/speed/run.json)."""

from __future__ import annotations

import json
import re
import time
from pathlib import Path

import numpy as np
import pytest

import bench.vibration.shaker_test as shaker_test
from bench.stages import StageClock

ROOT = Path(__file__).resolve().parents[1]


def _spin(seconds: float) -> float:
    """Burn about ``seconds`` of CPU; return the process CPU time it took."""
    c0 = time.process_time()
    x = 0.0
    while time.process_time() - c0 < seconds:
        x += float(np.sum(np.arange(1000.0)))
    return time.process_time() - c0


def test_stage_clock_times_cpu_and_the_rollout_share(monkeypatch):
    said: list[str] = []
    clock = StageClock(said.append)
    monkeypatch.setattr(shaker_test, "_ROLLOUT_CPU_S", [10.0])
    with clock.stage("first"):
        spent = _spin(0.2)
        shaker_test._ROLLOUT_CPU_S[0] += 0.125  # what run_test adds around its rollout
    with pytest.raises(RuntimeError), clock.stage("second"):
        raise RuntimeError("a stage that fails is still timed")
    first, second = clock.stages
    assert first.name == "first" and second.name == "second"
    # the stage's CPU is the process CPU of the block: what the block measured, plus the
    # clock's own bookkeeping (far below a millisecond)
    assert spent <= first.cpu_s <= spent + 0.05
    assert first.rollout_cpu_s == 0.125 and second.rollout_cpu_s == 0.0
    assert first.wall_s >= 0 and second.cpu_s < 0.05
    assert said == [first.text(), second.text()]
    assert said[0] == (
        f"first: {first.cpu_s:.1f} s CPU (of which MuJoCo rollout 0.1 s), {first.wall_s:.1f} s wall"
    )
    assert said[1] == f"second: {second.cpu_s:.1f} s CPU, {second.wall_s:.1f} s wall"
    rec = clock.to_json()
    assert rec["format"] == "calbench-timing/1"
    assert rec["rollout_cpu_s"] == 0.125
    assert [s["name"] for s in rec["stages"]] == ["first", "second"]
    assert rec["cpu_s"] >= first.cpu_s + second.cpu_s
    assert rec["total_s"] >= first.wall_s + second.wall_s


def test_run_test_counts_its_rollout_cpu():
    """The counter grows by the rollout's CPU: more than zero, less than the whole test."""
    from bench.robot.a4 import a4_nominal, a4_posture_plan
    from bench.vibration.rig import build_rig
    from bench.vibration.shaker_test import Excitation, rollout_cpu_s, run_test

    rig = build_rig(a4_nominal(), a4_posture_plan()[4])
    exc = Excitation(period_s=0.5, n_periods=2, n_realizations=2, skip_tol=0.5)
    r0, c0 = rollout_cpu_s(), time.process_time()
    test = run_test(rig, exc, np.random.default_rng(0))
    spent, sim = time.process_time() - c0, rollout_cpu_s() - r0
    assert 0 < sim < spent
    steps = exc.n_realizations * (test.skip_periods + exc.n_periods + 1) * exc.period
    steps *= exc.decimation
    # MuJoCo steps this 21-dof rig in microseconds, not nanoseconds
    assert sim > steps * 1e-7


def _bench_record() -> dict:
    return json.loads((ROOT / "docs" / "speed" / "run.json").read_text())


def test_readme_states_the_measured_stage_costs():
    """The README's table and sentence of `calbench run`'s costs are bench_run.py's output."""
    rec = _bench_record()
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    for s in rec["stages"]:
        row = f"| {s['name']} | {s['cpu_s']:.1f} | {s['rollout_cpu_s']:.1f} | {s['wall_s']:.1f} |"
        assert row in text, row
    flat = " ".join(text.split())
    sentence = (
        f"{rec['process_cpu_s']:.0f} s of CPU ({rec['process_wall_s']:.0f} s wall), of which "
        f"MuJoCo's rollout {rec['rollout_cpu_s']:.0f} s"
    )
    assert sentence in flat, sentence
    ratio = f"{rec['process_cpu_s'] / rec['rollout_cpu_s']:.2f}x"
    assert f"{ratio} the simulation floor" in flat, ratio
    if "over_baseline" in rec:
        assert f"{rec['over_baseline']:.2f}x the CPU time of the code before" in flat
    # the quick-start sentence quotes the same measurement
    m = re.search(r"`calbench run`, about (\d+) minutes? on 2 cores: (\d+) s of CPU", flat)
    assert m and int(m.group(2)) == round(rec["process_cpu_s"])
    assert int(m.group(1)) == round(rec["process_wall_s"] / 60)
    # docs/speed.md states the same figures
    speed = " ".join((ROOT / "docs" / "speed.md").read_text(encoding="utf-8").split())
    assert sentence in speed, sentence
    assert f"{ratio} its simulation floor" in speed, ratio


def test_readme_states_the_measured_frf_estimation_speed():
    """The FRF sentence of the Benchmarks section is bench_vibration.py's --write-frf output."""
    rec = json.loads((ROOT / "docs" / "speed" / "frf.json").read_text())
    c = {x["case"]: x for x in rec["cases"]}
    flat = " ".join((ROOT / "README.md").read_text(encoding="utf-8").split())
    text = (
        f"{c['periodic blocks']['ratio']:.1f}x faster for periodic blocks, "
        f"{c['Welch segments']['ratio']:.1f}x for Welch segments (Hann, 50 % overlap; CPU, "
        f"median of {rec['repeat']}"
    )
    assert text in flat, text


def test_begin_ends_the_stage_before_and_end_closes_the_last():
    said: list[str] = []
    clock = StageClock(said.append)
    clock.end()  # nothing open: nothing recorded
    clock.begin("a")
    spent_a = _spin(0.05)
    clock.begin("b")
    spent_b = _spin(0.05)
    clock.end()
    clock.end()
    a, b = clock.stages
    assert [a.name, b.name] == ["a", "b"] and len(said) == 2
    assert spent_a <= a.cpu_s <= spent_a + 0.05 and spent_b <= b.cpu_s <= spent_b + 0.05


def test_bench_run_runs_each_tree_from_a_neutral_folder(tmp_path, monkeypatch):
    """`python -m bench` imports the working folder's bench before PYTHONPATH's.

    bench_run.py started in a source tree once ran that tree for --baseline too.
    """
    import importlib.util
    import subprocess

    spec = importlib.util.spec_from_file_location("bench_run", ROOT / "benchmarks" / "bench_run.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    seen = {}

    def fake_run(cmd, **kw):
        seen.update(kw, cmd=cmd)
        out = Path(cmd[cmd.index("--out") + 1])
        out.mkdir(parents=True)
        (out / "timing.json").write_text(json.dumps({"cpu_s": 1.0}))
        return subprocess.CompletedProcess(cmd, 0)

    monkeypatch.setattr(mod.subprocess, "run", fake_run)
    monkeypatch.chdir(ROOT)
    other = tmp_path / "other-tree"
    r = mod.run_once(other, tmp_path / "work", tmp_path / "work" / "kept")
    assert r["timing"] == {"cpu_s": 1.0} and (tmp_path / "work" / "kept" / "timing.json").exists()
    assert seen["env"]["PYTHONPATH"] == str(other)
    # not the source tree it was started from, and no `bench` package there to shadow the tree
    cwd = Path(seen["cwd"]).resolve()
    assert cwd != ROOT and not (cwd / "bench").exists()
