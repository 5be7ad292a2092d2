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


def test_csv_round_trip_is_bit_exact_for_awkward_floats(tmp_path):
    """Vectorised reading and writing keep every double exactly (repr out, correctly
    rounded parse in), also subnormals, huge and negative-zero values."""
    from xbridge_ros.core.protocol_io import write_result_csv
    from xbridge_ros.core.simulate import OUTPUT_COLUMNS

    rng = np.random.default_rng(3)
    n = 2000
    t = np.arange(n) * 1e-3 + 1e-3
    fa = rng.random(n)
    fa[:4] = [0.0, 1.0, 5e-324, 0.1]
    L = np.exp(rng.uniform(-700, 700, n))
    L[:3] = [1.7976931348623157e308, 2.2250738585072014e-308, 1160.0000000000002]
    write_protocol_csv(tmp_path / "p.csv", t, fa, L)
    p = read_protocol_csv(tmp_path / "p.csv")
    assert np.array_equal(p.f_act, fa) and np.array_equal(p.cmd_length, L)
    assert np.array_equal(p.t, t)
    res = {k: rng.standard_normal(n) * 10.0 ** rng.integers(-300, 300, n)
           for k in OUTPUT_COLUMNS}
    res["force"][:2] = [-0.0, 5e-324]
    res["slack"] = rng.random(n) < 0.5
    write_result_csv(tmp_path / "o.csv", t, res)
    rows = read_rows(tmp_path / "o.csv")
    for k in ("force", "hs_length", "f_bound"):
        got = np.array([float(r[k]) for r in rows])
        assert np.array_equal(got, res[k]) and np.array_equal(np.signbit(got),
                                                               np.signbit(res[k]))
    assert [r["slack"] for r in rows] == [str(int(v)) for v in res["slack"]]


def test_a_utf8_bom_and_crlf_are_accepted(tmp_path):
    f = tmp_path / "bom.csv"
    f.write_bytes(b"\xef\xbb\xbft,f_act,cmd_length\r\n0,0.5,1160\r\n0.001,0.5,1150\r\n")
    p = read_protocol_csv(f)
    assert p.dt_s == 0.001 and list(p.cmd_length) == [1160.0, 1150.0]


@pytest.mark.parametrize("data", [bytes(range(256)) * 8, b"\x00" * 100,
                                  b"t,f_act,cmd_length\n0,1,\xff\n"])
def test_binary_input_is_one_line_and_exit_2(tmp_path, data):
    f = tmp_path / "bin.csv"
    f.write_bytes(data)
    proc = subprocess.run(
        [sys.executable, "-m", "xbridge_ros.cli.main", "simulate", str(f), "-o",
         str(tmp_path / "o.csv")], capture_output=True, text=True)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "not a text CSV" in lines[0], proc.stderr


def test_a_non_utf8_params_file_is_one_line_and_exit_2(tmp_path):
    good = tmp_path / "p.csv"
    make_protocol(good, n=10)
    bad = tmp_path / "p.yaml"
    bad.write_bytes(b"dx_nm: \xff\xfe\n")
    proc = subprocess.run(
        [sys.executable, "-m", "xbridge_ros.cli.main", "simulate", str(good), "-o",
         str(tmp_path / "o.csv"), "--params", str(bad)], capture_output=True, text=True)
    assert proc.returncode == 2 and "not UTF-8" in proc.stderr, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_rows_refused_by_the_fast_reader_get_the_per_row_message(tmp_path):
    f = write(tmp_path / "p.csv", "t,f_act,cmd_length,note\n0,1,1160,\"a, b\"\n\n"
              "0.001,1,1160,x\n0.002,inf,1160,y\n")
    with pytest.raises(ProtocolError, match=r"row 5: column f_act=inf is not finite"):
        read_protocol_csv(f)
    f = write(tmp_path / "q.csv", "t,f_act,cmd_length,note\n0,1,1160,\"a, b\"\n\n"
              "0.001,1,1160,x\n")
    p = read_protocol_csv(f)  # a quoted comma in an ignored column, a blank line
    assert list(p.t) == [0.0, 0.001]


def test_parquet_in_and_out_is_exact_and_matches_csv(tmp_path):
    pa = pytest.importorskip("pyarrow")
    import pyarrow.parquet as pq

    t, fa, L = make_protocol(tmp_path / "p.csv", n=300)
    pq.write_table(pa.table({"t": t, "f_act": fa, "cmd_length": L, "note": ["x"] * 300}),
                   tmp_path / "p.parquet")
    assert main(["simulate", str(tmp_path / "p.parquet"), "-o", str(tmp_path / "o.parquet")]) == 0
    assert main(["simulate", str(tmp_path / "p.csv"), "-o", str(tmp_path / "o.csv")]) == 0
    got = pq.read_table(tmp_path / "o.parquet")
    rows = read_rows(tmp_path / "o.csv")
    assert got.num_rows == len(rows) == 300
    for k in ("force", "hs_length", "t"):
        assert np.array_equal(got.column(k).to_numpy(), [float(r[k]) for r in rows])
    assert got.column("slack").to_pylist() == [int(r["slack"]) for r in rows]
    pq.write_table(pa.table({"t": t, "f_act": fa}), tmp_path / "bad.parquet")
    assert main(["simulate", str(tmp_path / "bad.parquet"), "-o", str(tmp_path / "x.csv")]) == 2
    (tmp_path / "junk.parquet").write_bytes(b"PAR1 not really")
    assert main(["simulate", str(tmp_path / "junk.parquet"), "-o", str(tmp_path / "x.csv")]) == 2


def test_a_non_utf8_protocol_yaml_to_xbridge_experiment_is_one_line(tmp_path, capsys):
    bad = tmp_path / "latin1.yaml"
    bad.write_bytes(b"name: d\xe9mo\n")
    assert main(["experiment", str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not UTF-8" in err[0]
