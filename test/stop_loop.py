"""Start a node program many times and stop each with SIGTERM at a random moment, as the supervisor does
(graph/processes.py Processes.stop): one JSON line per start on stdout.

    python test/stop_loop.py MODULE STARTS SEED [--preload MODULE,...] [ARG ...]

The program (and the modules it imports when it starts, ``--preload``: a composed process's nodes) is imported
once; each start is a fork of this process that runs its main(ARG ...) and leaves through the interpreter's
normal exit (SystemExit at the top of the child), so a start costs the node's construction and stop, not
Python's imports. The moment is drawn uniformly from 10 ms to 1 s after the child called the node's main():
while the node loads and validates its parameters, while it waits in the
start-up handshake, or while it runs. A start that has not ended STOP_BOUND s after its SIGTERM is asked for
its Python stacks (SIGUSR1, nodes/base.py) and killed; its line then has "stop_s": null. A "{dir}" in an
argument becomes a fresh directory of this start (a recorder's bag)."""

from __future__ import annotations

import importlib
import json
import os
import random
import signal
import sys
import tempfile
import time

STOP_BOUND = 10.0           # s: the patience the supervisor gives a node before it kills it


def _one(main, argv: list[str], delay: float) -> dict:
    ready_r, ready_w = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(ready_r)
        os.setsid()                     # a session of its own, as Processes.start gives every node
        os.dup2(2, 1)                   # what the node prints goes with its log, not into these lines
        code = 1
        try:
            os.write(ready_w, b"m")     # in the node's main() now
            os.close(ready_w)
            code = main(argv)
        finally:
            sys.exit(code)
    os.close(ready_w)
    # the moment counts from the child's call of main(): on a loaded machine a fork may wait longer than the
    # whole delay before it runs, and a signal before main() ends it by the default action (no node exists)
    with os.fdopen(ready_r, "rb") as ready:
        ready.read(1)
    time.sleep(delay)
    t0 = time.monotonic()
    os.kill(pid, signal.SIGTERM)
    while time.monotonic() - t0 < STOP_BOUND:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return {"stop_s": round(time.monotonic() - t0, 3), "exit": os.waitstatus_to_exitcode(status)}
        time.sleep(0.005)
    os.kill(pid, signal.SIGUSR1)        # its stacks to its stderr, then SIGKILL
    time.sleep(1.0)
    os.kill(pid, signal.SIGKILL)
    _, status = os.waitpid(pid, 0)
    return {"stop_s": None, "exit": os.waitstatus_to_exitcode(status)}


def main() -> int:
    module, starts, seed, args = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4:]
    if args[:1] == ["--preload"]:
        for m in args[1].split(","):
            importlib.import_module(m)
        args = args[2:]
    program = importlib.import_module(module)
    rng = random.Random(seed)
    with tempfile.TemporaryDirectory(prefix="stops-") as tmp:
        for i in range(starts):
            out = os.path.join(tmp, str(i))
            argv = [module, *(a.replace("{dir}", out) for a in args)]
            delay = rng.uniform(0.01, 1.0)
            line = {"start": i, "delay_s": round(delay, 3), **_one(program.main, argv, delay)}
            print(json.dumps(line), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
