"""Bad YAML inputs give one line in the caller's own error class, the same for every loader.

The five YAML loaders (parameter file, protocol, fit spec, hopper muscle file, spindle
parameter file) all read through :func:`xbridge_ros.core.yaml_files.load_yaml_mapping`;
each bad input (missing, a directory, unreadable, not UTF-8, YAML syntax, empty, not a
mapping) is checked for each of them, and on the command line for ``xbridge fit`` and
``body_node`` (the hopper muscle file).
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from xbridge_ros.body.muscles import load_hopper_muscle
from xbridge_ros.core.params import HalfSarcomereParams, ParameterError
from xbridge_ros.core.protocols import ProtocolSpecError, load_protocol
from xbridge_ros.core.yaml_files import load_yaml_mapping
from xbridge_ros.fitting import FitError, load_spec
from xbridge_ros.runtime.muscle_config import MuscleConfigError, spindle_params

#: name -> (load(path), the caller's error class, what the message calls the file)
LOADERS: dict[str, tuple[Callable[[Path], object], type[Exception], str]] = {
    "params": (HalfSarcomereParams.from_yaml, ParameterError, "parameter file"),
    "protocol": (load_protocol, ProtocolSpecError, "protocol file"),
    "fit_spec": (load_spec, FitError, "fit spec"),
    "hopper_muscle": (load_hopper_muscle, ParameterError, "hopper muscle file"),
    "spindle": (lambda p: spindle_params({"spindle_params_file": str(p)}),
                MuscleConfigError, "spindle_params_file"),
}


def _missing(tmp: Path) -> Path:
    return tmp / "missing.yaml"


def _directory(tmp: Path) -> Path:
    (tmp / "adir.yaml").mkdir()
    return tmp / "adir.yaml"


def _unreadable(tmp: Path) -> Path:  # a path through a regular file: ENOTDIR
    (tmp / "plain.yaml").write_text("a: 1\n")
    return tmp / "plain.yaml" / "x.yaml"


def _file(content: bytes) -> Callable[[Path], Path]:
    def make(tmp: Path) -> Path:
        (tmp / "f.yaml").write_bytes(content)
        return tmp / "f.yaml"
    return make


#: case -> (make the path in tmp_path, a regex the message must match)
CASES: dict[str, tuple[Callable[[Path], Path], str]] = {
    "missing": (_missing, r"does not exist"),
    "directory": (_directory, r"is a directory, not a file"),
    "unreadable": (_unreadable, r"^cannot read .*: Not a directory$"),
    "not_utf8": (_file(b"\xff\xfe name: x"), r"is not UTF-8 text \(byte 0 is 0xff\)"),
    "yaml_syntax": (_file(b"name: [unclosed\n"),
                    r"is not valid YAML: line 2, column 1: expected ',' or '\]'.*"
                    r"while parsing a flow sequence at line 1"),
    "not_a_mapping": (_file(b"- 1\n- 2\n"), r"must hold a mapping of keys to values at the "
                                            r"top level, not a list"),
    "empty": (_file(b"# nothing here\n"), r"is empty"),
}


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("loader", LOADERS)
def test_each_loader_gives_one_line_in_its_own_error_class(tmp_path, loader, case) -> None:
    load, error_cls, what = LOADERS[loader]
    make, pattern = CASES[case]
    path = make(tmp_path)
    with pytest.raises(Exception) as err:
        load(path)
    assert type(err.value) is error_cls, repr(err.value)  # not e.g. UnicodeDecodeError
    msg = str(err.value)
    assert "\n" not in msg, msg
    assert f"{what} {path}" in msg, msg
    assert err.match(pattern)


def test_load_yaml_mapping_details(tmp_path) -> None:
    def err(content: bytes) -> str:
        (tmp_path / "x.yaml").write_bytes(content)
        with pytest.raises(ValueError) as e:
            load_yaml_mapping(tmp_path / "x.yaml", "thing", ValueError)
        assert "\n" not in str(e.value)
        return str(e.value)

    f = tmp_path / "ok.yaml"
    f.write_bytes(b"\xef\xbb\xbfa: 1\nb: [2, 3]\n")  # a UTF-8 byte-order mark is fine
    assert load_yaml_mapping(f, "thing", ValueError) == {"a": 1, "b": [2, 3]}
    assert load_yaml_mapping(str(f), "thing", ValueError) == {"a": 1, "b": [2, 3]}
    assert "byte 7 is 0xe9" in err(b"name: d\xe9mo\n")  # Latin-1
    assert "not a string" in err(b"just words\n")
    assert "is empty" in err(b"")
    assert "line 2, column 1: expected a single document in the stream, but found another " \
           "document" in err(b"a: 1\n---\nb: 2\n")
    assert "line 2: unacceptable character #x0000" in err(b"a: 1\nb: \x00\n")
    assert "line 1, column 5: mapping values are not allowed here" in err(b"a: b: c\n")
    assert "could not determine a constructor" in err(b"x: !!python/object:os.system ls\n")
    assert "nested too deeply" in err(b"[" * 5000)


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0,
                    reason="root reads files without read permission")
def test_a_file_without_read_permission_gives_strerror(tmp_path) -> None:
    f = tmp_path / "secret.yaml"
    f.write_text("a: 1\n")
    f.chmod(0)
    with pytest.raises(FitError, match=rf"^cannot read fit spec {f}: Permission denied$"):
        load_spec(f)


def test_xbridge_fit_with_a_non_utf8_spec_is_one_line_exit_2(tmp_path) -> None:
    bad = tmp_path / "latin1_spec.yaml"
    bad.write_bytes(b"\xff\xfe name: x")
    proc = subprocess.run(
        [sys.executable, "-m", "xbridge_ros.cli.main", "fit", str(bad), "--out",
         str(tmp_path / "out")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert f"fit spec {bad} is not UTF-8 text" in lines[0], proc.stderr


@pytest.mark.ros
def test_body_node_with_a_non_utf8_muscle_file_is_one_line_exit_2(ros_domain,
                                                                  tmp_path) -> None:
    pytest.importorskip("mujoco")
    from conftest import installed_executable

    bad = tmp_path / "latin1_muscle.yaml"
    bad.write_bytes(b"\xff\xfe name: x")
    r = subprocess.run([installed_executable("body_node"), "--ros-args", "-p",
                        f"muscle_file:={bad}"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr, r.stderr
    errors = [ln for ln in r.stderr.splitlines() if "error" in ln.lower()]
    assert len(errors) == 1, r.stderr
    assert f"hopper muscle file {bad} is not UTF-8 text" in errors[0], r.stderr
