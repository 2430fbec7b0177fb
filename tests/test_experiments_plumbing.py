"""The experiments' timing helpers and verdict logic (fast; no timing assertions)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # the experiments package, as `python -m experiments...` sees it

from experiments import run_all  # noqa: E402
from experiments.lib import claims, common  # noqa: E402
from experiments.tables import table04_build, table10_comparison  # noqa: E402


def test_01_spread_median_range_and_json_summary():
    s = common.Spread([3.0, 1.0, 2.0, 5.0, 4.0], compile_ms=7.0)
    assert float(s) == 3.0 and (s.lo, s.hi) == (1.0, 5.0)
    summary = json.loads(json.dumps(common.plain({"t": s, "rows": [[s]]})))
    assert summary["t"] == {"median": 3.0, "min": 1.0, "max": 5.0, "n": 5,
                            "samples": [3.0, 1.0, 2.0, 5.0, 4.0], "compile_ms": 7.0}  # fmt: skip
    assert common.markdown_table(["x"], [[s]]).splitlines()[-1] == "| 3.00 (1.00-5.00) |"


def test_02_map_and_paired_ratio_keep_the_spread():
    a = common.Spread([10.0, 20.0, 40.0])
    fps = a.map(lambda ms: 1e3 / ms)
    assert (fps.lo, float(fps), fps.hi) == (25.0, 50.0, 100.0)
    b = common.Spread([5.0, 10.0, 10.0])
    r = common.ratio(a, b)  # paired per round: 2, 2, 4
    assert isinstance(r, common.Spread) and (r.lo, float(r), r.hi) == (2.0, 2.0, 4.0)
    assert common.ratio(6.0, 3.0) == 2.0


def test_03_within_noise_is_range_overlap():
    assert common.within_noise(common.Spread([1.0, 3.0]), common.Spread([2.5, 4.0]))
    assert not common.within_noise(common.Spread([1.0, 2.0]), common.Spread([2.5, 4.0]))
    assert common.within_noise(common.Spread([0.9, 1.2]), 1.0)


def test_04_interleave_runs_round_robin_after_warmup():
    calls: list[str] = []

    def run(name: str):
        def once() -> float:
            calls.append(name)
            return float(len(calls))

        return once

    out = common.interleave({"a": run("a"), "b": run("b"), "c": run("c")}, repeats=3, warmup=1)
    assert calls[:3] == ["a", "b", "c"]  # warm-up, untimed
    assert calls[3:] == ["a", "b", "c", "b", "c", "a", "c", "a", "b"]  # rotating start
    assert all(len(s.samples) == 3 and s.compile_ms is not None for s in out.values())


def test_05_time_ms_evaluates_a_drjit_result():
    import drjit as dr
    from drjit.llvm import Float

    t = common.time_ms(lambda: dr.arange(Float, 1000) * 2.0, repeats=7, warmup=2)
    assert len(t.samples) == 7 and t.lo <= float(t) <= t.hi


@pytest.fixture
def tables_dir(tmp_path, monkeypatch):
    monkeypatch.setattr(claims, "TABLES", tmp_path)
    return tmp_path


def write(dir_: Path, name: str, payload: dict) -> None:
    (dir_ / f"{name}.json").write_text(json.dumps(payload))


def test_06_verdict_says_within_noise_when_every_range_spans_one(tables_dir):
    write(tables_dir, "table04", {"header": ["dataset", "source", "speed-up"],
                                  "rows": [["A", "ours", 1.6], ["A", "paper", 1.75]],
                                  "ranges": [[None, None, [0.9, 2.0]], None]})  # fmt: skip
    verdict, evidence = table04_build.claim_build()
    assert verdict == "within noise" and "A" in evidence
    write(tables_dir, "table04", {"header": ["dataset", "source", "speed-up"],
                                  "rows": [["A", "ours", 1.6]],
                                  "ranges": [[None, None, [1.5, 1.7]]]})  # fmt: skip
    assert table04_build.claim_build()[0] == "holds"


def test_07_single_ray_verdict_counts_datasets_and_names_simd(tables_dir):
    write(tables_dir, "table10", {"header": ["dataset", "CGT / best single-ray"],
                                  "rows": [["A", 2.0], ["B", 0.8]],
                                  "ranges": [[None, [1.8, 2.2]], [None, [0.7, 0.9]]],
                                  "machine": {"simd": "AVX2 (8 float lanes)"}})  # fmt: skip
    verdict, evidence = table10_comparison.claim_single_ray()
    assert verdict == "partly holds"
    assert "1 of 2 datasets" in evidence and "SIMD" in evidence and "scalar" in evidence


def test_08_no_verdict_is_a_fixed_string(tables_dir):
    """claim_gpu's verdict follows the numbers: more wins, another verdict."""
    header = ["dataset", "CGT / Mitsuba traversal"]
    write(tables_dir, "table10", {"header": header, "rows": [["A", 0.5]],
                                  "ranges": [[None, [0.4, 0.6]]]})  # fmt: skip
    low = table10_comparison.claim_gpu()[0]
    write(tables_dir, "table10", {"header": header, "rows": [["A", 2.0]],
                                  "ranges": [[None, [1.9, 2.1]]]})  # fmt: skip
    assert table10_comparison.claim_gpu()[0] != low


def test_09_only_picks_scripts_by_number_or_stem():
    names = [p.stem for p in run_all.scripts(["4", "05", "table10", "ablations"])]
    assert names == ["table04_build", "table05_grids", "table10_comparison", "ablations"]


def test_10_every_table_script_is_found_and_runs_as_a_module():
    """run_all finds the ten tables in experiments/tables/ and the ablations in bench/, and
    names each as the module ``python -m`` runs from the repository root."""
    found = run_all.scripts()
    assert [p.stem[:7] for p in found[:10]] == [f"table{n:02d}" for n in range(1, 11)]
    assert found[-1].parent.name == "bench" and found[-1].stem == "ablations"
    modules = {".".join(p.relative_to(ROOT).with_suffix("").parts) for p in found}
    assert {"experiments.tables.table10_comparison", "experiments.bench.ablations"} <= modules


def test_11_claims_quote_the_paper_columns_and_captions_come_from_docstrings():
    from experiments.lib import describe, paper_values
    from experiments.tables import table01_datasets

    lo, hi = paper_values.paper_range("IV", "speed-up")
    assert (lo, hi) == (1.58, 4.28)  # Table IV's own column: min and max
    assert f"{lo:.2f}-{hi:.2f}x" in table04_build.CLAIMS[0].text
    assert table04_build.CLAIMS[0].verdict is table04_build.claim_build
    texts = [c.text for c in run_all.CLAIMS]
    assert len(texts) == len(set(texts)) == 16 and run_all.CHECKS
    assert table01_datasets.CAPTION == describe.caption(table01_datasets.__doc__)
    assert not table01_datasets.CAPTION.startswith("Table") and table01_datasets.CAPTION
    from cgt_drjit.render import Settings

    line = describe.describe(Settings(packet=8, unroll=1, culling=False), lambda_note="x")
    assert line["packets"].startswith("8x8, unroll 1") and line["culling"] == "off"
    assert line["lambda_note"] == "x"


def test_12_table10_keeps_the_loops_a_killed_dataset_process_finished(tmp_path, monkeypatch):
    """A dataset's child process that dies (here SIGKILL, as the out-of-memory killer sends)
    after saving loop A: its row keeps loop A, says where it stopped and why, and the table
    is still written."""
    import argparse
    import subprocess

    from experiments.lib.tables import Mode

    real_popen = subprocess.Popen

    def dies_after_loop_a(command, *args, **kwargs):
        result = Path(command[command.index("--result") + 1])
        saved = {"dataset": "JP8", "particles": 5, "loop_a": {"cgt": common.Spread([10.0, 20.0])}}
        result.write_text(json.dumps(common.plain(saved)))
        kill = "import os, signal; os.kill(os.getpid(), signal.SIGKILL)"
        return real_popen([sys.executable, "-c", kill])

    monkeypatch.setattr(table10_comparison.subprocess, "Popen", dies_after_loop_a)
    mode = Mode(quick=True, repeats=2, args=argparse.Namespace(ovito_repeats=None))
    result = table10_comparison.measure_in_process("JP8", mode, tmp_path)
    assert "SIGKILL" in result["stopped"] and "the CGT build timing" in result["stopped"]
    assert isinstance(result["loop_a"]["cgt"], common.Spread) and result["peak_rss_gb"] > 0

    written = {}

    def write_table(number, title, header, rows, mode, settings, reading, *rest, **kwargs):
        written.update(rows=rows, reading=reading)

    monkeypatch.setattr(table10_comparison, "write_table", write_table)
    table10_comparison.write([result], mode, False, "absent")
    row = written["rows"][0]
    assert row[:2] == ["JP8", 5] and float(row[2]) == 75.0  # loop A's CGT fps (of 10, 20 ms), kept
    assert row[3] == row[8] == table10_comparison.ABSENT  # no single-ray frames, no build
    assert "JP8 stopped in the CGT build timing: killed by SIGKILL" in written["reading"]
    assert (
        f"Peak memory of each dataset's process (all its loops): JP8 {result['peak_rss_gb']:.1f} GB"
        in written["reading"]
    )


def test_13_cpu_model_names_the_family_and_model(monkeypatch):
    """Virtual machines call Zen 1 and Zen 3 both "AMD EPYC": the machine line adds the
    first processor's family and model, so tables from different generations differ."""
    cpuinfo = ("processor\t: 0\nvendor_id\t: AuthenticAMD\ncpu family\t: 25\nmodel\t\t: 1\n"
               "model name\t: AMD EPYC\n\nprocessor\t: 1\ncpu family\t: 23\nmodel\t\t: 49\n"
               "model name\t: AMD EPYC\n")  # fmt: skip

    class FakePath:
        def __init__(self, path):
            assert path == "/proc/cpuinfo"

        def read_text(self):
            return cpuinfo

    monkeypatch.setattr(common, "Path", FakePath)
    assert common._cpu_model() == "AMD EPYC (family 25, model 1)"
    cpuinfo = "processor\t: 0\nmodel name\t: Some CPU\n"
    assert common._cpu_model() == "Some CPU"


def test_14_load_note_reports_the_measured_load_not_a_fixed_claim():
    note = common.load_note([0.3, 2.1], 2)
    assert "0.3 before the run and 2.1 after it, on 2 cores" in note and "shared" not in note
    assert "keeps no load average" in common.load_note(None, 2)  # a record from before
    assert common.load_average() >= 0.0


def timed(median_, lo, hi):
    return {"median": median_, "min": lo, "max": hi, "n": 3, "samples": [lo, median_, hi]}


def test_15_packet_goals_follow_the_json_and_say_what_is_missing(tables_dir):
    """Each goal of the packet study is judged on the benchmarks' JSON: the verdict moves
    with the numbers, the build's profile names its kernels, and an absent benchmark reads
    'not measured yet' without stopping the page."""
    from experiments import packet_goals

    def build_json(ms, lo, hi):
        sc = {
            "build_ms": timed(ms, lo, hi),
            "phase_ms": {"insert": ms / 2, "merge": ms / 3, "macrocells": ms / 6},
        }
        kernels = [["MkPerm", 10, 0, 2.0], ["JIT", 10, 18, 5.0], ["Memset", 10, 0, 0.5]]
        return {"results": [{"scene": "uniform 1,000,000", "sphere_center": sc}],
                "kernels": {"kernels": kernels, "kernels_ms": 7.5, "record_bytes": 32e6,
                            "copy_records_ms": timed(1.6, 1.5, 1.8)}}  # fmt: skip

    write(tables_dir, "bench_build", build_json(28.0, 26.0, 31.0))
    verdict, measured, why = packet_goals.goal_build()
    assert verdict == "missed" and "28.00 (26.00-31.00) ms" in measured
    assert "3 kernels" in why and "2.0 ms" in why and "5.0 ms" in why and "1.6 ms" in why
    write(tables_dir, "bench_build", build_json(18.0, 17.0, 19.0))
    assert packet_goals.goal_build()[0] == "met"
    write(tables_dir, "bench_build", build_json(21.0, 19.0, 23.0))
    assert packet_goals.goal_build()[0] == "within noise"

    # The series is judged across it (frames over their summed time), not by its median step.
    steps = [{"step": i, "build_ms": 20.0, "render_ms": r}
             for i, r in enumerate([500.0, 400.0, 30.0, 30.0, 30.0, 250.0])]  # fmt: skip
    series = {
        "size": 1024,
        "per_step": steps,
        "build_ms": timed(20, 20, 20),
        "frames_per_s": timed(20.0, 3.7, 20.0),
        "wall_frames_per_s_mean": 12.0,
    }
    write(tables_dir, "bench_timeseries", {"results": [series], "peers": []})
    verdict, measured, why = packet_goals.goal_series()
    assert verdict == "missed" and "9.52 frames/s" in measured  # 4 frames in 420 ms
    assert "1 of the 4 timed steps" in why
    for s in steps[5:]:
        s["render_ms"] = 30.0
    write(tables_dir, "bench_timeseries", {"results": [series], "peers": []})
    assert packet_goals.goal_series()[0] == "met"

    packet_goals.write()  # the other benchmarks are absent here
    page = (tables_dir / "packet_goals.md").read_text()
    assert page.count("| **not measured yet** |") == len(packet_goals.GOALS) - 2
    assert "bench_traversal.json is absent" in page
    saved = json.loads((tables_dir / "packet_goals.json").read_text())
    verdicts = [g["verdict"] for g in saved["goals"]]
    assert verdicts.count("met") == 1 and verdicts.count("within noise") == 1  # series, build


def test_16_goal_verdicts_at_least_and_at_most():
    from experiments.packet_goals import verdict_at_least, verdict_at_most

    assert verdict_at_least(timed(3.2, 3.1, 3.3), 3.0) == "met"
    assert verdict_at_least(timed(3.1, 2.9, 3.3), 3.0) == "met (within noise)"
    assert verdict_at_least(timed(2.9, 2.7, 3.1), 3.0) == "within noise"
    assert verdict_at_least(timed(1.0, 0.9, 1.1), 3.0) == "missed"
    assert verdict_at_most(timed(6.3, 5.4, 6.8), 6.0) == "within noise"
    assert verdict_at_most(timed(6.3, 6.1, 6.8), 6.0) == "missed"
    assert verdict_at_most(timed(5.0, 4.0, 5.5), 6.0) == "met"
