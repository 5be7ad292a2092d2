"""How an executable answers a SIGINT in its first moments (a script, not a test).

Starts each executable (``muscle_node``, ``protocol_player``, ``body_node`` from this
environment's ``bin``, or the paths given), sends SIGINT ``d`` ms after ``Popen``
returned (the executable's ``execve`` has happened then), and sorts the outcome:

* ``traceback``: stderr shows a Python traceback (``Traceback``);
* ``killed``: ended by the signal itself (the interpreter had no handler yet; silent);
* ``clean``: exit 0 and no traceback (the stop handlers ran: one line or nothing);
* ``lost``: still running after ``--timeout`` s, or the interpreter printed and dropped
  the KeyboardInterrupt ("Exception ignored in ...", raised in a callback); killed;
* ``other``: any other exit code (e.g. 1 with a bare ``KeyboardInterrupt`` line: raised
  where the interpreter's start-up had no Python frame to show).

Children get this environment; a Python process of it has been through the ROS wheels'
bootstrap (``ros_wheels_bootstrapper.pth`` re-executes the interpreter once with
``LD_LIBRARY_PATH`` set), so the executables start as under ``ros2 run`` or a launch
file: one interpreter. ``--reexec`` drops the bootstrap's guard variable: started as from
a shell, the interpreter runs its start-up twice.

Prints one row per delay: the count of each outcome out of ``--tries``. The machine may
be shared: the start-up's phases stretch with its load, so compare columns of one run.

Usage: ``source scripts/env.sh; python benchmarks/bench_early_sigint.py [--tries 20]
[--delays 0:100:5] [--exe muscle_node ...]``
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

OUTCOMES = ("traceback", "killed", "clean", "lost", "other")


def resolve(name: str) -> str:
    """The executable's path: as given if it has a slash, else this environment's bin."""
    if "/" in name:
        return name
    return shutil.which(name) or str(Path(sys.prefix) / "bin" / name)


def one_try(argv: list[str], delay_s: float, timeout_s: float,
            env: dict[str, str]) -> tuple[str, str]:
    """Start ``argv``, SIGINT it ``delay_s`` after Popen returned; (outcome, stderr)."""
    p = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         text=True, env=env)
    t0 = time.monotonic()
    while (left := t0 + delay_s - time.monotonic()) > 0:
        time.sleep(left)
    p.send_signal(signal.SIGINT)
    end = time.monotonic() + timeout_s
    while True:
        try:
            err = p.communicate(timeout=0.2)[1]
            break
        except subprocess.TimeoutExpired as exc:
            partial = exc.stderr.decode(errors="replace") if exc.stderr else ""
            if "Exception ignored in" in partial or time.monotonic() > end:
                p.kill()
                return "lost", p.communicate()[1]
    if "Traceback" in err:
        return "traceback", err
    if p.returncode == -signal.SIGINT:
        return "killed", err
    if p.returncode == 0:
        return "clean", err
    return "other", err


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--exe", nargs="+",
                    default=["muscle_node", "protocol_player", "body_node"])
    ap.add_argument("--tries", type=int, default=20)
    ap.add_argument("--delays", default="0:100:5", help="start:stop:step in ms (inclusive)")
    ap.add_argument("--timeout", type=float, default=10.0)
    ap.add_argument("--show", action="store_true", help="print the first traceback seen")
    ap.add_argument("--reexec", action="store_true",
                    help="as started from a shell: without the ROS wheels' bootstrap guard "
                         "(_ROS_WHEELS_BOOTSTRAP_COMPLETE), so the interpreter re-executes "
                         "itself once")
    opts = ap.parse_args()
    # Children start with this process's SIGINT disposition: an ignored SIGINT (a script
    # started with `&` from a non-interactive shell) would be ignored by them too.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    start, stop, step = (int(x) for x in opts.delays.split(":"))
    delays = list(range(start, stop + 1, step))
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("ROS_DOMAIN_ID", "199")
    if opts.reexec:
        env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    for name in opts.exe:
        argv = [resolve(name)]
        if Path(name).name == "protocol_player":
            argv += ["--ros-args", "-p", "protocol:=demo"]
        print(f"\n{argv[0]}{' (re-exec)' if opts.reexec else ''}: outcome counts out of "
              f"{opts.tries} per delay (ms after Popen returned)")
        print(f"{'delay':>6} " + " ".join(f"{o:>9}" for o in OUTCOMES))
        shown = not opts.show
        for d in delays:
            counts = dict.fromkeys(OUTCOMES, 0)
            for _ in range(opts.tries):
                outcome, err = one_try(argv, d / 1000.0, opts.timeout, env)
                counts[outcome] += 1
                if outcome in ("traceback", "lost", "other") and not shown:
                    print(err.rstrip()[-3000:])
                    shown = True
            print(f"{d:>6} " + " ".join(f"{counts[o]:>9}" for o in OUTCOMES), flush=True)


if __name__ == "__main__":
    main()
