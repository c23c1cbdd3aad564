"""The stage runner's command line (core/stage.py run_cli): flag > --params file > dataclass default."""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest
import yaml

from hybridscene.core import stage, threads
from hybridscene.core.params import param


@dataclass
class P:
    x: int = 3
    scale: float = 1.0
    flag: bool = False
    on: bool = True
    names: list[str] = field(default_factory=lambda: ["a"])
    label: str | None = None


def _run(tmp_path, argv, file_values=None) -> P:
    got = {}

    def main(out: str, params: P) -> None:
        got["params"] = params

    args = ["--out", str(tmp_path / "o")]
    if file_values is not None:
        path = tmp_path / "params.yaml"
        path.write_text(yaml.safe_dump(file_values))
        args += ["--params", str(path)]
    stage.run_cli(main, P, inputs=(), outputs=("out",), argv=args + argv)
    return got["params"]


@pytest.fixture(autouse=True)
def _threads_state(restore_threads):
    """run_cli sets the process's thread count: restored afterwards (conftest.restore_threads)."""


def test_explicit_flag_equal_to_default_overrides_file(tmp_path):
    p = _run(tmp_path, ["--x", "3", "--scale", "1.0", "--names", "a", "--label", "z"],
             {"x": 5, "scale": 2.5, "names": ["b", "c"], "label": "y"})
    assert (p.x, p.scale, p.names, p.label) == (3, 1.0, ["a"], "z")


def test_file_only_and_neither(tmp_path):
    p = _run(tmp_path, [], {"x": 5, "names": ["b"]})
    assert (p.x, p.names, p.scale) == (5, ["b"], 1.0)  # unset in the file: default
    assert _run(tmp_path, []) == P()
    assert _run(tmp_path, ["--x", "7"]) == P(x=7)


@pytest.mark.parametrize("file_flag, argv, expected", [
    (True, ["--no-flag"], False),  # explicit --no-flag equals the default, still beats the file
    (True, [], True),
    (False, ["--flag"], True),
    (None, [], False),
])
def test_boolean_flags(tmp_path, file_flag, argv, expected):
    values = None if file_flag is None else {"flag": file_flag}
    assert _run(tmp_path, argv, values).flag is expected


def test_boolean_default_true_turned_on_explicitly(tmp_path):
    assert _run(tmp_path, ["--on"], {"on": False}).on is True
    assert _run(tmp_path, [], {"on": False}).on is False


def test_unknown_key_in_file_is_an_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        _run(tmp_path, [], {"bogus": 1})
    assert e.value.code == 1
    assert "bogus" in capsys.readouterr().err


def test_threads_flag_default_and_value(tmp_path):
    _run(tmp_path, [])
    assert threads.get_threads() == 1  # --threads defaults to 1
    _run(tmp_path, ["--threads", "2"])
    assert threads.get_threads() == 2
    help_text = _help()
    assert "--threads" in help_text and "(default: 3)" in help_text


def _help() -> str:
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), pytest.raises(SystemExit):
        stage.run_cli(lambda out, params: None, P, inputs=(), outputs=("out",), argv=["--help"])
    return buf.getvalue()


def test_finished_line_reports_the_peak_memory(tmp_path, caplog):
    """A stage's last log line has its time and its exact peak RSS, at least the memory it allocated
    (benchmarks/scale.py reads it; Snakemake's benchmark samples too rarely to see a short job's peak)."""
    import logging

    import numpy as np

    def main() -> None:
        big = np.ones(64 * 2**20 // 8)  # 64 MB, touched
        assert big.sum() > 0

    with caplog.at_level(logging.INFO, logger="hybridscene"):
        stage._guard(main, "main")  # what run_cli and run_snakemake call
    peak = stage.logged_peak_rss_mb("\n".join(r.getMessage() for r in caplog.records))
    assert peak is not None and peak >= 64 and peak == pytest.approx(stage.peak_rss_mb(), abs=1)
    assert stage.logged_peak_rss_mb("main failed: disk full") is None


def test_peak_memory_is_the_jobs_own_not_its_parents(repo):
    """A job started by a big process (Snakemake's, which grows with the DAG) reports its own peak: getrusage's
    ru_maxrss survives fork + exec and reported the parent's size instead."""
    import os
    import subprocess
    import sys

    parent = bytearray(400 * 2**20)
    parent[::4096] = b"\1" * len(parent[::4096])  # 400 MB resident in this process
    res = subprocess.run([sys.executable, "-c", "from hybridscene.core.stage import peak_rss_mb; print(peak_rss_mb())"],
                         capture_output=True, text=True, timeout=120,
                         env={**os.environ, "PYTHONPATH": str(repo / "workflow")})
    assert res.returncode == 0, res.stderr[-2000:]
    assert 5 < float(res.stdout) < 300, res.stdout
    del parent


@dataclass
class WithClash:
    cameras: str = param("", "read by the rules only; 100% of them")
    scale: float = param(1.0, "a ratio, in %")


def test_a_parameter_named_like_an_input_is_left_to_the_params_file_and_help_may_contain_percent(tmp_path):
    """render_novel_view has an input ``cameras`` and a parameter ``cameras``: the flag is the input's, the
    parameter comes from --params (or its default), never from the input's path; a ``%`` in a description is
    printed as written."""
    import contextlib
    import io

    got = {}

    def main(cameras: str, params: WithClash) -> None:
        got["cameras"], got["params"] = cameras, params

    (tmp_path / "p.yaml").write_text(yaml.safe_dump({"cameras": "novel.json"}))
    stage.run_cli(main, WithClash, inputs=("cameras",), outputs=(), argv=["--cameras", "in.json", "--scale", "2"])
    assert got["cameras"] == "in.json" and got["params"] == WithClash("", 2.0)
    stage.run_cli(main, WithClash, inputs=("cameras",), outputs=(),
                  argv=["--cameras", "in.json", "--params", str(tmp_path / "p.yaml")])
    assert got["cameras"] == "in.json" and got["params"].cameras == "novel.json"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), pytest.raises(SystemExit) as stop:
        stage.run_cli(main, WithClash, inputs=("cameras",), outputs=(), argv=["--help"])
    assert stop.value.code == 0 and "in %" in buf.getvalue() and "100% of them" not in buf.getvalue()


def test_every_stage_script_answers_help():
    """``<script> --help`` exits 0 with a usage line for every stage script (each run as __main__ in one
    subprocess): the standalone entry points parse their own arguments."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    repo = Path(__file__).resolve().parents[1]
    code = ("import contextlib, io, runpy, sys\n"
            "bad = []\n"
            "for path in sys.argv[1:]:\n"
            "    sys.argv, buf = [path, '--help'], io.StringIO()\n"
            "    try:\n"
            "        with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):\n"
            "            runpy.run_path(path, run_name='__main__')\n"
            "        bad.append(f'{path}: no exit')\n"
            "    except SystemExit as e:\n"
            "        if e.code not in (0, None) or 'usage:' not in buf.getvalue():\n"
            "            bad.append(f'{path}: exit {e.code}: {buf.getvalue()[-300:]}')\n"
            "    except Exception as e:\n"
            "        bad.append(f'{path}: {type(e).__name__}: {e}')\n"
            "print('\\n'.join(bad))\n")
    scripts = sorted(str(p) for p in (repo / "workflow/scripts").glob("*.py"))
    res = subprocess.run([sys.executable, "-c", code, *scripts], capture_output=True, text=True, timeout=600,
                         cwd=repo, env={**os.environ, "PYTHONPATH": str(repo / "workflow")})
    assert res.returncode == 0, res.stderr[-2000:]
    assert len(scripts) > 40 and not res.stdout.strip(), res.stdout
