"""Docs say what was measured (issue 20 item 7): a time or a speed ratio stated in the
hand-written docs comes with the date it was measured (YYYY-MM-DD; beside the bench key or
generated page it is read from) on the same line or in the same paragraph (a block between
blank lines; a table is one block).
docs/results.md is generated (scripts/run_study.sh) and not checked here.

What counts as a measured figure (kept simple; a configured period such as "1 ms steps"
or "SIGTERM after 5 s" is not one):
- a duration in us/µs, minutes or hours (no setting of the project is given in those),
  or a rate such as "points/s";
- a table whose header has a time column (`time`, `s`, `[ms]`, ...);
- a duration in s or ms, or a ratio "N x"/"N×", on a line with a word of measurement
  (took, takes, about, ~, faster, slower, measured, here, wall, costs, per call/...);
  "every 20 ms" is a period, not a measurement.
"""

from __future__ import annotations

import datetime
import platform
import re
from pathlib import Path

import pytest

from scara_common.bench_stamp import bench_stamp

ROOT = Path(__file__).resolve().parents[1]
DOCS = sorted({*ROOT.glob("README.md"), *ROOT.glob("docs/*.md"), *ROOT.glob("src/*/README.md"),
               *ROOT.glob("src/*/docs/*.md")} - {ROOT / "docs" / "results.md"})

NUM = r"(?<![\d.])\d(?:[\d.,]*\d)?(?:\s*[-–]\s*\d(?:[\d.,]*\d)?)?"
ALWAYS = re.compile(NUM + r"\s*(?:µs|us|min|minutes?|hours?)\b|"
                    r"(?:round trips|points|calls|runs|iterations)/s\b")
DURATION = re.compile(r"(?<!every )" + NUM + r"\s*(?:ms|s|seconds?)\b|\b(?:a|one) (?:second|minute)\b")
RATIO = re.compile(NUM + r"\s*[x×](?!\s*\d)")
MEASURE = re.compile(r"\b(?:took|takes?|taking|about|around|roughly|faster|slower|speed-?up|"
                     r"measured|here|this machine|wall|sim/wall|costs?|spends?|instead of|per (?:call|step|iteration|"
                     r"bag|run|point|take|publish|command|second))\b|~|≈")
DATED = re.compile(r"\b20\d\d-\d\d-\d\d\b")

# (file, text on the line): figures that are no measured time, with the reason.
ALLOW = {
    ("src/scara_traj/README.md", "about 3x the default path's worst"),  # a condition number
    ("src/scara_control/README.md", "2.5x per iteration from"),  # an error's growth
}


TIME_COLUMN = re.compile(r"\|\s*(?:time|s|seconds|wall|ms|us|µs|[^|]*\[(?:s|ms|us|µs)\])\s*\|")


def claims(text: str) -> list[str]:
    """The lines of `text` stating a measured time or speed ratio; a table with a time
    column (its header row) is one claim."""
    out = []
    if text.lstrip().startswith("|") and TIME_COLUMN.search(text.lstrip().splitlines()[0]):
        out.append(text.lstrip().splitlines()[0])
    for line in text.splitlines():
        if ALWAYS.search(line) or ((DURATION.search(line) or RATIO.search(line))
                                   and MEASURE.search(line)):
            out.append(line)
    return out


def undated(path: Path, root: Path = ROOT) -> list[str]:
    """The claims of `path` with no date or bench reference in their block."""
    rel = path.relative_to(root).as_posix()
    bad = []
    for block in re.split(r"\n\s*\n", path.read_text(encoding="utf-8")):
        if DATED.search(block):
            continue
        bad += [ln.strip() for ln in claims(block)
                if not any(f == rel and s in ln for f, s in ALLOW)]
    return bad


def test_the_docs_are_found():
    names = {p.relative_to(ROOT).as_posix() for p in DOCS}
    assert {"README.md", "docs/ros.md", "docs/sweeps.md", "docs/architecture.md",
            "src/scara_control/docs/fuzzy.md"} <= names
    assert "docs/results.md" not in names


@pytest.mark.parametrize("path", DOCS, ids=[p.relative_to(ROOT).as_posix() for p in DOCS])
def test_every_time_and_speed_ratio_says_when_it_was_measured(path):
    bad = undated(path)
    assert not bad, f"{len(bad)} undated figure(s) in {path.name}:\n" + "\n".join(bad)


@pytest.mark.parametrize("text, flagged", [
    ("Setup takes about 5 s here.", True),
    ("The single-process cell is ~2.5x faster.", True),
    ("The build takes 1-2 minutes.", True),
    ("Exit 2, in 1-7 s here.", True),
    ("4,100-4,800 round trips/s between two processes", True),
    ("peak joint speed 7.521 rad/s", False),
    ("One call costs 7.7 us.", True),
    ("Stops within about a second.", True),
    ("The suite took 13 min (measured 2026-12-17, 2-core VM).", False),
    ("A call costs 7.7 us (bench/results_fuzzy.json, 2026-12-16).", False),
    ("A call costs 7.7 us (bench/results_fuzzy.json).", True),
    ("The viewer wakes every 20 ms and takes the queued state.", False),
    ("| case | exit | time |\n|---|---|---|\n| kill -9 | 1 | 1.1 s |", True),
    ("| case | exit | time (fault drill, 2026-12-16) |\n|---|---|---|\n| kill | 1 | 1.1 s |", False),
    ("The plant integrates 1 ms steps; SIGTERM after 5 s.", False),
    ("A pick move of 25 x 305 x 25 mm in 0.25 s.", False),
])
def test_the_rules(tmp_path, text, flagged):
    doc = tmp_path / "doc.md"
    doc.write_text(f"# t\n\n{text}\n", encoding="utf-8")
    assert bool(undated(doc, tmp_path)) is flagged


def test_the_stamp_is_todays_date_and_this_machine():
    stamp = bench_stamp()
    assert stamp["date"][:10] == datetime.datetime.now(datetime.timezone.utc).date().isoformat()
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", stamp["date"])
    assert stamp["machine"].startswith(f"{platform.machine()}, {stamp['cpus']} CPUs, ")


def test_every_bench_script_stamps_its_results():
    for script in sorted((ROOT / "scripts").glob("bench_*.py")):
        assert "bench_stamp()" in script.read_text(), f"{script.name} writes no date/machine"


def test_the_sweep_reports_run_time_says_when_and_where():
    from types import SimpleNamespace

    from scara_study.sweep.report import _timing
    call = {"started": "2026-12-17T19:46:30+0000", "machine": "x86_64, 2 CPUs, Linux",
            "workers": 2, "scheduler": "local", "points_run": 4, "wall_seconds": 3.0,
            "cluster_seconds": 1.0, "point_seconds_sum": 5.0}
    line = _timing(SimpleNamespace(summary={"calls": [call], "points_total": 4}))
    assert line.startswith("Run time (2026-12-17, x86_64, 2 CPUs, Linux): 4 of 4 points")
    assert DATED.search(line) and claims(line)
