"""`aerobelief bench` and `aerobelief episodes` on bad input and failing runs (issue #15), run as a
user runs them: the exit code and the one-line message on stderr."""

from __future__ import annotations

import copy
import gzip
import http.server
import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from companion.cli import main
from sim.bench import runner

SAMPLE = Path(__file__).resolve().parents[1] / "data" / "uavon_sample_episodes.json"
"""Real UAV-ON records (no scene reference: readable, not simulatable)."""


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    """Exit code and stderr of one command (argparse errors exit through SystemExit)."""
    try:
        rc = main(argv)
    except SystemExit as exc:
        rc = int(exc.code or 0)
    return rc, capsys.readouterr().err


def error_line(err: str) -> str:
    """The one ``error:`` line of stderr (there must be exactly one)."""
    lines = [line for line in err.splitlines() if line.startswith("error:")]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def bench(out: Path, *extra: str, count: int = 1, seed: int = 5) -> list[str]:
    """``bench`` of the full method on generated episodes of ``seed``, without the progress bar."""
    head = ["bench", "--agent", "aerobelief", "--seed", str(seed), "--count", str(count)]
    return [*head, "--out", str(out), "--quiet", *extra]


@pytest.fixture
def short_mission(tmp_path: Path) -> Path:
    path = tmp_path / "short.yaml"
    path.write_text("actions:\n  max_actions: 10\n")
    return path


def _free_port() -> int:
    """A port nothing listens on (bound, then closed)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


# -- checks before any work ----------------------------------------------------------------------


def test_unknown_observer_is_refused_before_work(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    rc, err = run(bench(out, "--observer", "nope"), capsys)
    line = error_line(err)
    assert rc == 2 and "observer profile 'nope'" in line and "vlm-default" in line and "oracle" in line
    assert not out.exists()


def test_unknown_agent_is_refused_listing_the_known(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    rc, err = run(
        ["bench", "--agent", "aerobelief,nope", "--seed", "5", "--count", "1", "--out", str(out)], capsys
    )
    line = error_line(err)
    assert (
        rc == 2 and "unknown agent 'nope'" in line and "known agents: aerobelief" in line and "random" in line
    )
    assert not out.exists()


def test_real_uavon_file_is_refused_by_bench(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    rc, err = run(
        ["bench", "--agent", "aerobelief", "--episodes", str(SAMPLE), "--out", str(out), "--quiet"], capsys
    )
    line = error_line(err)
    assert rc == 2 and str(SAMPLE) in line and "61 of 61 records have no scene reference" in line
    assert "episodes stats" in line
    assert not (out / "aerobelief").exists()  # nothing run, nothing written
    # ...while `episodes stats` reads every one of them.
    assert main(["episodes", "stats", str(SAMPLE)]) == 0
    stats = json.loads(capsys.readouterr().out)
    assert stats["count"] == 61 and stats["rejected"] == []


@pytest.mark.parametrize("count", ["0", "-3", "two"])
def test_count_must_be_a_positive_integer(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], count: str
) -> None:
    rc, err = run(
        ["bench", "--agent", "aerobelief", "--seed", "5", "--count", count, "--out", str(tmp_path)], capsys
    )
    assert rc == 2 and "--count" in error_line(err) and count in err


def test_count_default_is_in_the_help(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["bench", "--help"])
    assert exc.value.code == 0
    assert "(default: 200)" in " ".join(capsys.readouterr().out.split())


def test_split_and_seed_are_exclusive(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, err = run(
        ["bench", "--agent", "aerobelief", "--split", "dev", "--seed", "4", "--out", str(tmp_path)], capsys
    )
    line = error_line(err)
    assert rc == 2 and "--seed" in line and "--split" in line and "not allowed" in line


@pytest.mark.parametrize("under_a_file", [False, True])
def test_out_that_is_a_file_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], under_a_file: bool
) -> None:
    afile = tmp_path / "afile"
    afile.write_text("x")
    out = afile / "sub" if under_a_file else afile
    rc, err = run(bench(out), capsys)
    line = error_line(err)
    assert rc == 2 and str(out) in line and "--out" in line


def test_openai_endpoint_with_nothing_listening(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    url = f"http://127.0.0.1:{_free_port()}/v1"
    rc, err = run(bench(tmp_path / "out", "--perception", "openai", "--endpoint", url), capsys)
    line = error_line(err)
    assert rc == 2 and f"nothing listening at {url}" in line and "--endpoint" in line


@pytest.mark.parametrize(
    ("backend", "module", "extra"), [("openai", "httpx", "openai"), ("transformers", "torch", "vlm")]
)
def test_missing_model_package_names_the_extra(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    backend: str,
    module: str,
    extra: str,
) -> None:
    monkeypatch.setitem(sys.modules, module, None)  # as if not installed
    rc, err = run(bench(tmp_path / "out", "--perception", backend), capsys)
    line = error_line(err)
    assert rc == 2 and module in line and f"pip install 'aerobelief[{extra}]'" in line


def _gzip(data: bytes) -> bytes:
    return gzip.compress(data, mtime=0)


@pytest.mark.parametrize(
    ("name", "content", "why"),
    [
        ("missing.json", None, "no such file"),
        ("empty.json", b"", "the file is empty"),
        ("truncated.json", SAMPLE.read_bytes()[:700], "truncated"),
        ("notes.json", b"these are not episodes\n", "not valid JSON"),
        ("object.json", b'{"count": 3}', "expected a list of episode records"),
        ("corrupt.json.gz", b"\x1f\x8b\x08\x00garbage", "gzip"),
        ("truncated.json.gz", _gzip(SAMPLE.read_bytes())[:400], "gzip"),
    ],
)
def test_episodes_stats_on_an_unusable_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str, content: bytes | None, why: str
) -> None:
    path = tmp_path / name
    if content is not None:
        path.write_bytes(content)
    rc, err = run(["episodes", "stats", str(path)], capsys)
    line = error_line(err)
    assert rc == 2 and str(path) in line and why in line


def test_real_size_strings_are_accepted(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    records = json.loads(SAMPLE.read_text())
    # As real UAV-ON test records write them: singular "square", integer sides, stray spaces.
    sizes = [
        " small(1*1=1 square)",
        "small(1*1=1 square)",
        "small(1.0*1.0= 1.0 square)",
        " big(5*5=25 squares)",
    ]
    for rec, size in zip(records, sizes, strict=False):
        rec["size"] = size
    path = tmp_path / "eps.json"
    path.write_text(json.dumps(records))
    assert main(["episodes", "stats", str(path)]) == 0
    stats = json.loads(capsys.readouterr().out)
    assert stats["count"] == 61 and stats["rejected"] == []


@pytest.mark.parametrize(
    ("field", "edit"),
    [
        ("pose[0][1]", lambda r: r["pose"][0].__setitem__(1, math.nan)),
        (
            "start_pose.start_position[0]",
            lambda r: r["start_pose"]["start_position"].__setitem__(0, math.inf),
        ),
        ("info.geodesic_distance", lambda r: r["info"].__setitem__("geodesic_distance", -math.inf)),
    ],
)
def test_non_finite_numbers_are_rejected_naming_record_and_field(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], field: str, edit
) -> None:
    records = json.loads(SAMPLE.read_text())[:3]
    bad = copy.deepcopy(records[1])
    bad["episode_id"] = "nan-1"
    edit(bad)
    path = tmp_path / "eps.json"
    path.write_text(json.dumps([*records, bad]))  # Python writes NaN / Infinity, as its reader accepts
    assert main(["episodes", "stats", str(path)]) == 0
    stats = json.loads(capsys.readouterr().out)
    assert stats["count"] == 3
    [why] = stats["rejected"]
    assert "episode nan-1" in why and field in why and "finite" in why


# -- runs that start --------------------------------------------------------------------------------


@pytest.mark.render
def test_errored_episodes_fail_the_run_and_are_listed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, short_mission: Path
) -> None:
    real = runner.simulate_episode

    def flaky(ep, *args, **kwargs):
        if ep.episode_id == "s5-00001":
            raise RuntimeError("renderer exploded")
        return real(ep, *args, **kwargs)

    monkeypatch.setattr(runner, "simulate_episode", flaky)
    out = tmp_path / "out"
    rc, err = run(bench(out, "--mission", str(short_mission), count=2), capsys)
    line = error_line(err)
    assert rc == 1 and "1 of 2 episodes did not finish (1 errored" in line
    assert "s5-00001" in line and "renderer exploded" in line and "--resume" in line
    summary = json.loads((out / "aerobelief" / "summary.json").read_text())
    assert summary["episodes"] == 2 and summary["finished"] == 1 and summary["errors"] == 1
    # The errored episode is a failure in the rates, not left out of them.
    done = json.loads((out / "aerobelief" / "episodes" / "s5-00000.json").read_text())
    assert summary["sr"] == done["metrics"]["success"] / 2 and summary["spl"] == done["metrics"]["spl"] / 2
    assert summary["unfinished"] == [
        {"episode_id": "s5-00001", "termination": "error", "error": "RuntimeError: renderer exploded"}
    ]


@pytest.mark.render
def test_a_nan_in_a_record_makes_the_episode_an_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, short_mission: Path
) -> None:
    real = runner.episode_metrics
    monkeypatch.setattr(runner, "episode_metrics", lambda rec, r: {**real(rec, r), "spl": math.nan})
    out = tmp_path / "out"
    rc, err = run(bench(out, "--mission", str(short_mission)), capsys)
    assert rc == 1 and "metrics.spl is not a finite number" in error_line(err)
    record = json.loads((out / "aerobelief" / "episodes" / "s5-00000.json").read_text())
    assert record["termination"] == "error" and "metrics.spl" in record["error"]


class _FailingModelServer(http.server.BaseHTTPRequestHandler):
    """An OpenAI-compatible endpoint that is up but answers every request with HTTP 500."""

    def do_POST(self) -> None:
        self.rfile.read(int(self.headers.get("Content-Length", 0)))
        self.send_response(500)
        self.send_header("Content-Length", "0")
        self.end_headers()

    def log_message(self, *args: object) -> None:
        pass


@pytest.fixture
def failing_endpoint() -> Iterator[str]:
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), _FailingModelServer)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}/v1"
    finally:
        server.shutdown()
        server.server_close()


@pytest.mark.render
def test_perception_failing_on_most_views_ends_the_episode_as_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], failing_endpoint: str
) -> None:
    pytest.importorskip("httpx")
    mission = tmp_path / "m.yaml"
    mission.write_text("actions:\n  max_actions: 40\nperception:\n  vlm:\n    chat:\n      max_retries: 0\n")
    out = tmp_path / "out"
    rc, err = run(
        bench(out, "--mission", str(mission), "--perception", "openai", "--endpoint", failing_endpoint),
        capsys,
    )
    line = error_line(err)
    assert rc == 1 and "perception failed on 12 of 12 views" in line
    record = json.loads((out / "aerobelief" / "episodes" / "s5-00000.json").read_text())
    assert record["termination"] == "error" and record["error"] == "perception failed on 12 of 12 views"
    assert record["perception"] == {"views": 12, "failed_views": 12}
    assert record["steps"] < 5  # ended after a few steps, not a blind flight of 40 actions


@pytest.mark.render
def test_resume_refuses_another_set_observer_or_mission(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], short_mission: Path
) -> None:
    out = tmp_path / "out"
    mission = ["--mission", str(short_mission)]
    assert run(bench(out, *mission, count=2), capsys)[0] == 0
    before = (out / "aerobelief" / "mission.json").read_text()

    rc, err = run(bench(out, *mission, "--resume", count=2, seed=6), capsys)
    assert rc == 2 and "outside this set" in error_line(err) and "s5-0000" in err
    rc, err = run(bench(out, *mission, "--resume", count=1), capsys)  # a smaller set leaves records out
    assert rc == 2 and "outside this set" in error_line(err)
    rc, err = run(bench(out, *mission, "--resume", "--observer", "oracle", count=2), capsys)
    line = error_line(err)
    assert rc == 2 and "observer 'vlm-realistic'" in line and "'oracle'" in line
    longer = tmp_path / "longer.yaml"
    longer.write_text("actions:\n  max_actions: 12\n")
    rc, err = run(bench(out, "--mission", str(longer), "--resume", count=2), capsys)
    line = error_line(err)
    assert rc == 2 and "mission.json" in line and "actions.max_actions (10 then, 12 now)" in line
    assert (out / "aerobelief" / "mission.json").read_text() == before  # refused before writing anything
    # Without --resume, another episode set would be mixed into the report.
    rc, err = run(bench(out, *mission, count=2, seed=6), capsys)
    assert rc == 2 and "the report would mix them" in error_line(err)

    rc, err = run(bench(out, *mission, "--resume", count=3), capsys)
    assert rc == 0 and "resuming: 2 of 3 done (aerobelief)" in err
    assert "bench: 3 episodes (seed 5, --count 3)" in err

    # A record of an older schema was scored by other rules: it is not mixed into a resumed run.
    first = sorted((out / "aerobelief" / "episodes").glob("*.json"))[0]
    record = json.loads(first.read_text())
    first.write_text(json.dumps({**record, "schema_version": 1}))
    rc, err = run(bench(out, *mission, "--resume", count=3), capsys)
    assert rc == 2 and "of record schema 1" in error_line(err)


@pytest.mark.render
@pytest.mark.parametrize("workers", ["2", "1"])
def test_ctrl_c_stops_cleanly(tmp_path: Path, short_mission: Path, workers: str) -> None:
    out = tmp_path / "out"
    code = "import sys; from companion.cli import main; sys.exit(main(sys.argv[1:]))"
    argv = bench(out, "--mission", str(short_mission), "--workers", workers, count=12)
    # Its own process group, as a terminal's Ctrl-C reaches the parent and every worker at once.
    proc = subprocess.Popen(
        [sys.executable, "-c", code, *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    folder = out / "aerobelief" / "episodes"
    deadline = time.monotonic() + 120
    while not (folder.is_dir() and any(folder.glob("*.json"))):
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and err.splitlines()[-1] == "interrupted"
    records = [json.loads(p.read_text()) for p in folder.glob("*.json")]
    assert 1 <= len(records) < 12 and all(r["termination"] != "error" for r in records)
    assert not list(folder.glob(".*.tmp"))
