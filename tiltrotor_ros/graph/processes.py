"""Node processes of one graph, and the supervisor's side of signals: start each node in a session of its
own, watch for one that dies, stop them in order; a ROS context for the supervisor's own listener.

Used by every tool that starts nodes (graph/run.py for the main job and the benchmarks, graph/replay.py).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path


class GraphStopped(RuntimeError):
    """The graph did not run to its end: ``kind`` is "interrupted" (SIGINT/SIGTERM to this process),
    "node_died" (``node`` exited with ``exit_code`` during the run) or "stalled". Raised after every node
    was stopped in order (the recorder last, so its bag is finished); ``msgs`` and ``wall`` hold what was
    heard until then, ``exit_codes`` every node's exit code, ``killed`` the nodes that had to be killed."""

    def __init__(self, message, kind, *, node=None, exit_code=None, signum=None):
        super().__init__(message)
        self.kind, self.node, self.exit_code, self.signum = kind, node, exit_code, signum
        self.msgs: dict = {}
        self.wall = 0.0
        self.exit_codes: dict = {}
        self.killed: list = []


def exit_code(stop: GraphStopped) -> int:
    """The documented exit code of a run that did not reach its end: 130 after SIGINT, 143 after SIGTERM
    (128 + the signal, as a shell reports it), 1 otherwise (a node died, the graph stalled)."""
    return 128 + stop.signum if stop.kind == "interrupted" else 1


class Interrupted(BaseException):
    """Raised by :meth:`Interruptions.check` for the first SIGINT / SIGTERM of an armed run."""

    def __init__(self, signum):
        super().__init__(signum)
        self.signum = signum


class Interruptions:
    """SIGINT and SIGTERM for a supervisor. The handler only notes the signal (``signals``): raising from it
    could land inside rclpy's C++ calls, which turn it into an unrelated error. While ``armed`` the run
    polls :meth:`check`, which raises :class:`Interrupted` for the first one, and then stops every node in
    order; any later one (a second Ctrl-C while the bag is being finished, or one while the summary is
    written) is said and ignored, so nothing is cut short."""

    def __init__(self, name="run"):
        self.name = name
        self.signals: list[int] = []
        self.armed = False
        self.stage = "before"          # before the graph, "stopping" it, "after" it (summary, plots)
        self._old = {}

    def __enter__(self):
        for s in (signal.SIGINT, signal.SIGTERM):
            self._old[s] = signal.signal(s, self._handle)
        return self

    def __exit__(self, *exc):
        for s, h in self._old.items():
            signal.signal(s, h)
        return False

    def check(self) -> None:
        """Raise for the first signal if the run is armed (called from the run's own loop)."""
        if self.armed and self.signals:
            self.armed = False
            raise Interrupted(self.signals[0])

    def _handle(self, signum, frame):
        self.signals.append(signum)
        if self.armed and len(self.signals) == 1:
            return                     # the run's loop sees it within one spin
        what = {"before": "the run stops as soon as its graph is set up",
                "stopping": "already stopping every node; the bag and the summary are finished first",
                "after": "the flight has ended; the summary and plots are finished first"}[self.stage]
        # os.write, not print: a handler may run while the main thread is inside print()
        os.write(2, f"{self.name}: {signal.Signals(signum).name}: {what} (kill -9 {os.getpid()} abandons "
                    "them)\n".encode())


@contextmanager
def listener(name: str):
    """(node, executor) of a supervisor: a ROS context of its own on the run's local domain, without
    rclpy's signal handlers (SIGINT / SIGTERM are :class:`Interruptions`'), shut down on leaving."""
    from tiltrotor_ros.runtime.rosenv import ensure_local_ros_env

    ensure_local_ros_env()
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from tiltrotor_ros.nodes.base import make_executor

    ctx = rclpy.Context()
    rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(name, context=ctx)
    ex = make_executor(ctx)
    ex.add_node(node)
    try:
        yield node, ex
    finally:
        # the executor first: one collected after the context's shutdown raises InvalidHandle in __del__
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def cpu_seconds(pid: int) -> float | None:
    """User + system CPU time of a live process (/proc/<pid>/stat), s."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _orphan_guard():
    """In each node (before exec): its own session, so a terminal's Ctrl-C reaches only the supervisor,
    which stops the nodes in order; and SIGTERM if the supervisor dies (Linux PR_SET_PDEATHSIG)."""
    os.setsid()
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)       # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _signal_session(p, sig) -> None:
    """``sig`` to a node and to whatever it started (its own session: _orphan_guard), e.g. the library probe
    a Python import runs in a child; a probe left behind prints a BrokenPipeError traceback."""
    try:
        os.killpg(p.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def _domain_lock_fds() -> tuple[int, ...]:
    """The run's domain lock (scripts/env.sh), to be held by the nodes too; () when not started from a
    shell that holds it."""
    fd = os.environ.get("TILTROTOR_DOMAIN_LOCK_FD")
    if not (fd and fd.isdigit()):
        return ()
    try:
        os.fstat(int(fd))
    except OSError:
        return ()
    return (int(fd),)


class Processes:
    """The node processes of one graph, by name (``procs``). Each node runs ``python -m MODULE ARGS`` in
    its own session (a terminal's Ctrl-C reaches only the supervisor) and gets SIGTERM if the supervisor
    dies; the run's domain lock is passed on."""

    def __init__(self):
        self.procs: dict[str, subprocess.Popen] = {}
        self._keep = _domain_lock_fds()

    def start(self, name: str, module: list[str], args: list[str]) -> subprocess.Popen:
        """Start node process ``name``: ``module`` is [module, leading arguments], ``args`` the rest."""
        return self.start_command(name, [sys.executable, "-m", *module, *args])

    def start_command(self, name: str, argv: list[str], log: Path | None = None) -> subprocess.Popen:
        """Start node process ``name`` as ``argv``; its standard output and error go to ``log`` (a file, made
        anew) if given. OSError if the program cannot be started."""
        out = open(log, "wb") if log is not None else None
        try:
            p = subprocess.Popen(argv, pass_fds=self._keep, preexec_fn=_orphan_guard, stdin=subprocess.DEVNULL
                                 if log is not None else None, stdout=out, stderr=subprocess.STDOUT if out else None)
        finally:
            if out is not None:
                out.close()
        self.procs[name] = p
        return p

    def dead(self, exclude=()) -> tuple[str, int] | None:
        """(name, exit code) of the first process that has ended, ``exclude`` aside; None while all run.
        A negative exit code is the signal that killed it."""
        for n, p in self.procs.items():
            if n not in exclude and p.poll() is not None:
                return n, p.returncode
        return None

    def cpu_seconds(self) -> dict[str, float]:
        """CPU seconds of every live process, by name."""
        out = {}
        for n, p in self.procs.items():
            c = cpu_seconds(p.pid) if p.poll() is None else None
            if c is not None:
                out[n] = c
        return out

    def exit_codes(self) -> dict[str, int | None]:
        """The exit code of every process by name, as last polled (None: running or not yet polled; negative: the
        signal that killed it)."""
        return {n: p.returncode for n, p in self.procs.items()}

    def stop(self, recorder: str | None = "recorder", patience=(10.0, 10.0, 30.0)) -> list[str]:
        """SIGTERM to the plant, then to every other node but the recorder, then to the recorder (so it
        records what the others sent while stopping, and finishes its bag); each group gets ``patience`` s,
        then its Python stacks are asked for (SIGUSR1, nodes/base.py run_nodes) and it is killed. SIGTERM,
        not SIGINT: a node still importing (before rclpy installs its handlers) then ends quietly instead of
        printing a KeyboardInterrupt traceback; once running, rclpy shuts it down cleanly on either.
        Returns the nodes that had to be killed."""
        procs = self.procs
        groups = [["plant"], [n for n in procs if n not in ("plant", recorder)], [recorder]]
        killed = []
        for group, wait in zip(groups, patience):
            live = [procs[n] for n in group if n in procs and procs[n].poll() is None]
            for p in live:
                _signal_session(p, signal.SIGTERM)
            for sig, t in ((signal.SIGKILL, wait), (None, 10.0)):
                end = time.monotonic() + t
                for p in live:
                    try:
                        p.wait(timeout=max(0.0, end - time.monotonic()))
                    except subprocess.TimeoutExpired:
                        pass
                live = [p for p in live if p.poll() is None]
                if not live or sig is None:
                    break
                names = [n for n in group if procs.get(n) in live]
                print(f"  {', '.join(names)} did not stop within {t:g} s of SIGTERM: its Python stacks follow, then "
                      "SIGKILL", file=sys.stderr, flush=True)
                for p in live:
                    p.send_signal(signal.SIGUSR1)              # faulthandler
                time.sleep(0.5)
                for p in live:
                    _signal_session(p, sig)
                killed += names
        return killed
