"""Shared ROS 2 test fixtures: a private rclpy Context and ROS_DOMAIN_ID per test.

Each test that uses ``ros_context`` gets its own :class:`rclpy.context.Context`
initialised on its own DDS domain, with discovery limited to localhost, so tests (and
concurrent test runs) do not hear each other. A domain id is reserved for the test's
lifetime with an exclusive ``flock`` on ``/tmp/xbridge_ros_domain_<id>.lock``; an id
another run holds is passed over. Subprocesses started by a test inherit the same
domain through the environment. Nothing here imports rclpy at module level, so
ROS-free tests run where rclpy is missing.

With ``XBRIDGE_ROS_REQUIRE_ROS=1`` (scripts/test.sh sets it) a missing ROS piece
(rclpy, an installed executable, ...) fails the test instead of skipping it, so a
broken environment cannot pass as a green run.
"""

from __future__ import annotations

import fcntl
import importlib
import itertools
import os
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path

import pytest

_counter = itertools.count()
#: The library path the ROS wheels' bootstrap set for this process. Some packages
#: (opensim) overwrite ``LD_LIBRARY_PATH`` on import; children started after that
#: would not find the ROS libraries, so every test starts from this value again.
_LD_LIBRARY_PATH = os.environ.get("LD_LIBRARY_PATH")


@pytest.fixture(autouse=True)
def _keep_ros_library_path():
    """Restore ``LD_LIBRARY_PATH`` before each test (see ``_LD_LIBRARY_PATH``)."""
    if _LD_LIBRARY_PATH is None:
        os.environ.pop("LD_LIBRARY_PATH", None)
    else:
        os.environ["LD_LIBRARY_PATH"] = _LD_LIBRARY_PATH
    yield


#: Domain ids used: 1 .. 200 (Fast DDS ports stay below 65535 up to 232).
_DOMAIN_SPAN = 200
#: Lock file reserving one domain id across processes (format with the id).
DOMAIN_LOCK = "/tmp/xbridge_ros_domain_{}.lock"
#: Set to ``1`` to turn a missing ROS environment into test failures (see module doc).
REQUIRE_ROS_ENV = "XBRIDGE_ROS_REQUIRE_ROS"


def ros_required() -> bool:
    """Whether ``XBRIDGE_ROS_REQUIRE_ROS=1``: missing ROS pieces fail instead of skip."""
    return os.environ.get(REQUIRE_ROS_ENV) == "1"


def ros_missing(reason: str):
    """Skip the test because a ROS piece is missing, or fail it if ROS is required.

    Args:
        reason: what is missing, for the skip or failure message.
    """
    if ros_required():
        pytest.fail(f"{reason} ({REQUIRE_ROS_ENV}=1: the ROS environment is required)",
                    pytrace=False)
    pytest.skip(reason)


def import_ros(name: str = "rclpy"):
    """Import a ROS Python module; skip (or fail, see :func:`ros_missing`) if it is missing.

    Args:
        name: dotted module name, e.g. ``"rclpy"`` or ``"std_msgs.msg"``.
    """
    try:
        return importlib.import_module(name)
    except ImportError as exc:
        ros_missing(f"cannot import {name}: {exc}")


def reserve_domain_id() -> tuple[int, int]:
    """Reserve a free ROS domain id in 1 .. 200: ``(domain_id, lock_fd)``.

    The id is held by an exclusive non-blocking ``flock`` on :data:`DOMAIN_LOCK` until
    :func:`release_domain_id`; ids another process (or test) holds are skipped. The
    search starts at a pid- and counter-derived id so concurrent runs rarely probe the
    same files. The lock fd is not inherited by children (close-on-exec).
    """
    start = os.getpid() * 7 + next(_counter)
    for k in range(_DOMAIN_SPAN):
        domain = 1 + (start + k) % _DOMAIN_SPAN
        try:
            fd = os.open(DOMAIN_LOCK.format(domain), os.O_RDONLY | os.O_CREAT, 0o666)
        except OSError:  # e.g. a lock file of another user we may not read: not ours
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:  # held by another run
            os.close(fd)
            continue
        return domain, fd
    raise RuntimeError(f"all {_DOMAIN_SPAN} ROS domain ids are reserved by other test runs")


def release_domain_id(fd: int) -> None:
    """Release a reservation made by :func:`reserve_domain_id`.

    Args:
        fd: the lock file descriptor it returned.
    """
    try:
        fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


@pytest.fixture
def ros_domain(monkeypatch: pytest.MonkeyPatch):
    """A reserved ROS_DOMAIN_ID for this test, exported (with localhost discovery) to children."""
    domain, fd = reserve_domain_id()
    try:
        monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
        monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        monkeypatch.delenv("ROS_LOCALHOST_ONLY", raising=False)
        monkeypatch.setenv("RMW_IMPLEMENTATION", os.environ.get("RMW_IMPLEMENTATION",
                                                                "rmw_fastrtps_cpp"))
        yield domain
    finally:
        release_domain_id(fd)


@pytest.fixture
def ros_context(ros_domain: int):
    """An initialised private rclpy Context on this test's domain (shut down afterwards)."""
    rclpy = import_ros("rclpy")
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain,
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        yield ctx
    finally:
        ctx.try_shutdown()


class Spinner:
    """A SingleThreadedExecutor of one context spun in a background thread."""

    def __init__(self, context) -> None:
        from rclpy.executors import SingleThreadedExecutor

        self.executor = SingleThreadedExecutor(context=context)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._started = False

    def add(self, *nodes) -> Spinner:
        """Add nodes; start spinning on the first call."""
        for n in nodes:
            self.executor.add_node(n)
        if not self._started:
            self._started = True
            self._thread.start()
        return self

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # context shut down under us at teardown
                if self._stop.is_set():
                    return
                raise

    def stop(self) -> None:
        """Stop the thread and the executor."""
        self._stop.set()
        if self._started:
            self._thread.join(timeout=5)
        self.executor.shutdown(timeout_sec=1.0)


@pytest.fixture
def spinner(ros_context):
    """A :class:`Spinner` for ``ros_context``; nodes added to it are spun until teardown."""
    s = Spinner(ros_context)
    try:
        yield s
    finally:
        s.stop()


def installed_executable(name: str) -> str:
    """Path of an installed console script (``.venv/bin/NAME`` after env.sh).

    Skips the test if it is missing, or fails it under ``XBRIDGE_ROS_REQUIRE_ROS=1``.

    Args:
        name: the console script's name, e.g. ``"muscle_node"``.
    """
    path = shutil.which(name) or str(Path(sys.prefix) / "bin" / name)
    if not Path(path).exists():
        ros_missing(f"{name} is not installed (run scripts/setup.sh)")
    return path


def setup_console_scripts() -> dict[str, str]:
    """The console scripts setup.py declares: name -> ``module:function``."""
    import ast

    tree = ast.parse((Path(__file__).resolve().parents[1] / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values):
                if isinstance(key, ast.Constant) and key.value == "console_scripts":
                    entries = ast.literal_eval(value)
                    return dict((part.strip() for part in e.split("=", 1)) for e in entries)
    raise AssertionError("setup.py declares no console_scripts")


def console_script(name: str, directory: Path) -> Path:
    """Write the console script ``name`` as pip generates it from setup.py's entry point
    (this interpreter's ``#!`` line, import the entry function, call it) into
    ``directory``: the executable as this checkout defines it, also where ``.venv/bin``
    holds one generated from an older setup.py."""
    module, _, func = setup_console_scripts()[name].partition(":")
    path = directory / name
    path.write_text(f"#!{sys.executable}\n"
                    "import sys\n"
                    f"from {module} import {func}\n"
                    "if __name__ == '__main__':\n"
                    "    sys.argv[0] = sys.argv[0].removesuffix('.exe')\n"
                    f"    sys.exit({func}())\n")
    path.chmod(0o755)
    return path


#: ``python -c SIGINT_AT_IMPORT SCRIPT TRIGGER LOG [ARGS...]`` runs the console script
#: SCRIPT as its own interpreter would (as ``__main__``, its directory first on sys.path)
#: and sends itself SIGINT when the script first imports the module TRIGGER (the
#: interpreter's "import" audit event, raised before the module is loaded). LOG gets
#: one line per module imported after the script started while SIGINT still had
#: Python's default handler (a SIGINT then is a KeyboardInterrupt traceback).
SIGINT_AT_IMPORT = """
import os, signal, sys
script, trigger, log = sys.argv[1:4]
signal.signal(signal.SIGINT, signal.default_int_handler)  # as a fresh interpreter's
out = open(log, "w")
state = {"started": False, "sent": False}
def hook(event, args):
    if event != "import" or not state["started"]:
        return
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        out.write(args[0] + "\\n")
        out.flush()
    if args[0] == trigger and not state["sent"]:
        state["sent"] = True
        os.kill(os.getpid(), signal.SIGINT)
sys.addaudithook(hook)
sys.argv = [script, *sys.argv[4:]]
sys.path[0] = os.path.dirname(os.path.abspath(script))
with open(script) as f:
    code = compile(f.read(), script, "exec")
state["started"] = True
exec(code, {"__name__": "__main__", "__file__": script, "__builtins__": __builtins__})
"""


def sigint_at_import(script: str | Path, trigger: str, log: Path, *, args: Sequence[str] = (),
                     env: dict[str, str] | None = None,
                     timeout: float = 60.0) -> tuple[subprocess.CompletedProcess, list[str]]:
    """Run ``script`` with :data:`SIGINT_AT_IMPORT`: SIGINT when it first imports
    ``trigger``. Returns the finished process (stdout and stderr together, text) and the
    modules it imported while a SIGINT would still have been a KeyboardInterrupt."""
    proc = subprocess.run([sys.executable, "-c", SIGINT_AT_IMPORT, str(script), trigger,
                           str(log), *args], stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, text=True, env=env, timeout=timeout)
    return proc, log.read_text().split()


def _importing_rclpy(pid: int) -> bool:
    """True once the process has started loading rclpy's C libraries (librcl is mapped):
    the interpreter is up and the node's (slow, ~0.5 s) imports are under way."""
    try:
        with open(f"/proc/{pid}/maps") as f:
            return any("librcl.so" in ln for ln in f)
    except OSError:
        return False


def sigint_while_importing_rclpy(args: Sequence[str], delay_s: float) -> tuple[int, str]:
    """Start ``args``, send SIGINT ``delay_s`` s after it has begun importing rclpy, and
    return its exit code and output (stdout and stderr together)."""
    import signal

    p = subprocess.Popen(list(args), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                         text=True)
    try:
        end = time.monotonic() + 20
        while not _importing_rclpy(p.pid):
            assert time.monotonic() < end and p.poll() is None
            time.sleep(0.001)
        time.sleep(delay_s)
        p.send_signal(signal.SIGINT)
        out, _ = p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    return p.returncode, out


class SimTimeProbe:
    """Test node for a sim-time muscle_node: command publishers, /clock, ``~/record``, outputs.

    Publishes ``std_msgs/Float64`` on ``{ns}/{command}`` for each command topic and
    ``rosgraph_msgs/Clock`` on ``/clock``; subscribes to ``{ns}/{output}`` (``Bool`` for
    ``slack``, ``Float64`` otherwise), collecting every value in :attr:`data` under
    :attr:`cond`. rclpy is imported here, not at module level.

    Args:
        context: the rclpy Context of the test.
        ns: the node's namespace, e.g. ``"/arm"``.
        commands: command topic names relative to ``ns``.
        outputs: output topic names relative to ``ns``.
        name: prefix of the probe node's name.
        command_settle_s: wall time slept after each :meth:`command`, s.
    """

    def __init__(self, context, ns: str, commands: tuple[str, ...], outputs: tuple[str, ...],
                 name: str = "probe", command_settle_s: float = 0.0) -> None:
        from rclpy.node import Node
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import Bool, Float64
        from std_srvs.srv import SetBool

        self.node = Node(f"{name}_{id(self) % 100000}", context=context)
        self.ns, self.outputs = ns, outputs
        self.command_settle_s = command_settle_s
        self.pub = {k: self.node.create_publisher(Float64, f"{ns}/{k}", 10) for k in commands}
        self.pub_clock = self.node.create_publisher(Clock, "/clock", 10)
        self.record = self.node.create_client(SetBool, f"{ns}/muscle/record")
        self._Clock, self._Float64, self._SetBool = Clock, Float64, SetBool
        self.cond = threading.Condition()
        self.data: dict[str, list] = {k: [] for k in outputs}
        self.subs = [self.node.create_subscription(Bool if k == "slack" else Float64,
                                                   f"{ns}/{k}", self._cb(k), 10)
                     for k in outputs]

    def _cb(self, key):
        def cb(msg) -> None:
            with self.cond:
                self.data[key].append(msg.data)
                self.cond.notify_all()
        return cb

    def wait_connected(self) -> None:
        """Wait (up to 60 s wall: a process starting on a busy machine) until every topic
        has a peer; AssertionError otherwise."""
        end = time.monotonic() + 60
        while time.monotonic() < end:
            if (all(p.get_subscription_count() for p in self.pub.values())
                    and all(s.get_publisher_count() for s in self.subs)
                    and self.pub_clock.get_subscription_count()):
                time.sleep(0.1)
                return
            time.sleep(0.02)
        raise AssertionError("topics did not connect")

    def command(self, **values: float) -> None:
        """Publish each ``topic=value``, then sleep ``command_settle_s``."""
        for k, v in values.items():
            self.pub[k].publish(self._Float64(data=float(v)))
        if self.command_settle_s > 0:
            time.sleep(self.command_settle_s)

    def clock(self, t_ns: int) -> None:
        """Publish /clock = t_ns."""
        from builtin_interfaces.msg import Time
        self.pub_clock.publish(self._Clock(clock=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9)))

    def start(self, spinner: Spinner, node, t_ns: int, pause_s: float) -> int:
        """Spin ``node`` and the probe, wait until connected, send 3 anchor /clock = t_ns.

        Args:
            spinner: the test's :class:`Spinner`.
            node: the muscle_node under test.
            t_ns: the anchor clock time, ns (no steps are taken at it).
            pause_s: wall time slept after each anchor, s.

        Returns:
            ``t_ns``.
        """
        spinner.add(node, self.node)
        self.wait_connected()
        for _ in range(3):
            self.clock(t_ns)
            time.sleep(pause_s)
        return t_ns

    def call_record(self, on: bool) -> str:
        """Call ``{ns}/muscle/record`` with ``on``; assert success; return its message."""
        assert self.record.wait_for_service(timeout_sec=5)
        fut = self.record.call_async(self._SetBool.Request(data=on))
        end = time.monotonic() + 5
        while not fut.done() and time.monotonic() < end:
            time.sleep(0.01)
        assert fut.done() and fut.result().success, fut.result()
        return fut.result().message

    def tick(self, t_ns: int) -> dict:
        """Publish /clock = t_ns; wait for the outputs of the tick it causes; return them."""
        with self.cond:
            n = min(len(v) for v in self.data.values())
        self.clock(t_ns)
        end = time.monotonic() + 10
        with self.cond:
            while min(len(v) for v in self.data.values()) <= n:
                assert self.cond.wait(end - time.monotonic()), "no outputs"
            return {k: v[-1] for k, v in self.data.items()}
