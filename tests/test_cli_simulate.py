"""``xbridge simulate`` and the protocol CSV format."""

from __future__ import annotations

import csv
import subprocess
import sys

import numpy as np
import pytest

from xbridge_ros.cli.main import main
from xbridge_ros.core import HalfSarcomere
from xbridge_ros.core.protocol_io import ProtocolError, read_protocol_csv, write_protocol_csv


def write(path, text):
    path.write_text(text)
    return path


def make_protocol(path, n=400, dt=1e-3):
    t = np.arange(n) * dt
    fa = np.where(t > 0.05, 1.0, 0.0)
    L = 1160.0 + np.where(t > 0.3, -4000.0 * (t - 0.3), 0.0)  # fast release: slack
    write_protocol_csv(path, t, fa, L)
    return t, fa, L


def read_rows(path):
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def test_simulate_matches_the_model_step_by_step(tmp_path, capsys):
    proto = tmp_path / "p.csv"
    t, fa, L = make_protocol(proto)
    out = tmp_path / "o.csv"
    assert main(["simulate", str(proto), "-o", str(out)]) == 0
    rows = read_rows(out)
    assert len(rows) == len(t)
    assert {"t", "cmd_length", "hs_length", "f_bound", "force", "slack"} <= set(rows[0])
    hs = HalfSarcomere("thesis", initial_length_nm=L[0])
    for k, row in enumerate(rows):
        r = hs.step(1e-3, fa[k], L[k])
        assert float(row["force"]) == r.force  # repr round-trips exactly
        assert float(row["hs_length"]) == r.hs_length
        assert float(row["f_bound"]) == r.f_bound
        assert row["slack"] == str(int(r.slack))
        assert float(row["t"]) == t[k]
    assert any(row["slack"] == "1" for row in rows)
    assert "wrote 400 rows" in capsys.readouterr().out


def test_simulate_with_params_file_and_preset(tmp_path):
    proto = tmp_path / "p.csv"
    make_protocol(proto, n=50)
    params = write(tmp_path / "p.yaml", "preset: thesis\npassive_offset_N_per_m2: 1000\n")
    out1, out2 = tmp_path / "a.csv", tmp_path / "b.csv"
    assert main(["simulate", str(proto), "-o", str(out1), "--params", str(params)]) == 0
    assert main(["simulate", str(proto), "-o", str(out2), "--preset", "thesis"]) == 0
    f1 = float(read_rows(out1)[0]["force"])
    f2 = float(read_rows(out2)[0]["force"])
    assert f1 == pytest.approx(f2 + 1000.0)


@pytest.mark.parametrize("text,message", [
    ("t,f_act\n0,1\n0.001,1\n", "missing column"),
    ("t,f_act,cmd_length\n0,1,1160\n0.001,1,1160\n0.003,1,1160\n", "non-uniform time step"),
    ("t,f_act,cmd_length\n0,1,1160\n0.001,abc,1160\n", "not a number"),
    ("t,f_act,cmd_length\n0,1,1160\n0.001,1\n", "not a number"),
    ("t,f_act,cmd_length\n0,1,1160\n0.001,1,nan\n", "not finite"),
    ("t,f_act,cmd_length\n0,1,1160\n0.001,1.5,1160\n", "outside"),
    ("t,f_act,cmd_length\n0,1,1160\n0.001,1,-3\n", "must be > 0"),
    ("t,f_act,cmd_length\n0,1,1160\n", "at least 2 rows"),
    ("", "empty file"),
    ("t,f_act,cmd_length\n0.002,1,1160\n0.001,1,1160\n", "must increase"),
])
def test_bad_protocol_files_get_a_clear_error(tmp_path, text, message):
    f = write(tmp_path / "bad.csv", text)
    with pytest.raises(ProtocolError, match=message):
        read_protocol_csv(f)


def test_cli_reports_bad_input_in_one_line_without_traceback(tmp_path):
    f = write(tmp_path / "bad.csv", "t,f_act\n0,1\n")
    proc = subprocess.run(
        [sys.executable, "-m", "xbridge_ros.cli.main", "simulate", str(f), "-o",
         str(tmp_path / "o.csv")], capture_output=True, text=True)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "missing column(s) cmd_length" in lines[0]
    bad_params = write(tmp_path / "p.yaml", "dx_nm: -1\n")
    good = tmp_path / "p.csv"
    make_protocol(good, n=10)
    proc = subprocess.run(
        [sys.executable, "-m", "xbridge_ros.cli.main", "simulate", str(good), "-o",
         str(tmp_path / "o.csv"), "--params", str(bad_params)], capture_output=True, text=True)
    assert proc.returncode == 2 and "dx_nm=-1.0" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_protocol_reads_exact_values(tmp_path):
    t = np.arange(5) * 0.0005
    write_protocol_csv(tmp_path / "p.csv", t, [0, 0.25, 0.5, 0.75, 1.0], [1100.5] * 5)
    p = read_protocol_csv(tmp_path / "p.csv")
    assert p.dt_s == 0.0005
    assert list(p.f_act) == [0, 0.25, 0.5, 0.75, 1.0]
