"""One way to pick, spin and stop an rclpy executor, for every tog node and the composed bringup.

Executors by name (``EXECUTORS``):

- ``events``: ``rclpy.experimental.EventsExecutor``, the default of the graph nodes
  (``DEFAULT_EXECUTOR``) and of the grasp CLI (``GRASP_DEFAULT_EXECUTOR``). In the installed rclpy (7.1.6 wheels) its
  ``spin()`` is broken: a steady-clock timer never fires, a ROS-time timer fires once, and
  neither SIGINT, SIGTERM, ``executor.shutdown()`` nor ``rclpy.shutdown()`` from another
  thread ends it (the last two hang). Its ``spin_once()`` works (timers, subscriptions,
  services, signals, publishing from other threads), so this module drives it with a
  ``spin_once`` loop and never calls its ``spin()``. It refuses nodes with guard conditions
  (``RuntimeError: Guard conditions not supported``).
- ``single``: ``rclpy.executors.SingleThreadedExecutor`` (rebuilds its wait set on every spin);
- ``multi``: ``MultiThreadedExecutor(num_threads)``; rclpy's version busy-spins on a node's
  traffic (90% CPU, episodes 10x slower, measured on the grasp node), kept for nodes whose
  callbacks block (the Grasp action's execute).

``spin_until_shutdown`` runs an executor in the calling thread until Ctrl-C, SIGTERM or a
context shutdown, without a traceback; ``SpinThread`` runs one in a thread of its own and
stops it before its nodes are destroyed; ``run_node`` is a node process's whole ``main``.
"""

from __future__ import annotations

import os
import sys
import threading
from collections.abc import Callable

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.node import Node

EXECUTORS = ("events", "single", "multi")
"""Executor names accepted by ``make_executor``, the ``executor`` parameter and ``--executor``."""
EXECUTOR_ENV = "TOG_EXECUTOR"
"""Environment variable that overrides ``DEFAULT_EXECUTOR`` for every node and the composed
bringup started with it (``TOG_EXECUTOR=events pytest tests/test_graph.py`` runs the graph tests
on another executor); an explicit ``-p executor:=`` or ``--executor`` still wins."""
DEFAULT_EXECUTOR = os.environ.get(EXECUTOR_ENV) or "events"
"""The graph nodes' default (sim, osc, decoder, foxglove, the composed bringup): ``events``, which
measured fastest in lockstep (``bench_lockstep.py --executors events,single``, loaded 2-core
machine: 78.0 vs 41.7 control steps/s with one process per node; realtime missed periods 7.3% vs
46.7%), and runs the graph tests (``TOG_EXECUTOR=single pytest tests/test_graph.py`` runs them on
the other). ``TOG_EXECUTOR=single`` (or ``-p executor:=single``, ``bringup --executor single``)
goes back. Its steady timers do fire in use_sim_time nodes (a use_sim_time node on a spin_once
loop with /clock at ~400 Hz and 2 s pauses kept 0.1 s and 0.125 s steady timers at rate)."""
GRASP_DEFAULT_EXECUTOR = os.environ.get(EXECUTOR_ENV) or "events"
"""The grasp CLI's state-answering node (its Grasp action node stays on ``multi``): events, 3.17 /
3.40 CPU ms per step against 5.44 / 4.39 on single (back-to-back bench_lockstep runs); it heard
the restarted sim and commanded again in the restart test above."""
EVENTS_POLL_S = 0.1
"""The ``spin_once`` timeout (s) of the spin loop (the events executor's, and every ``SpinThread``'s):
how soon a stop request is noticed."""
EXECUTOR_PARAMETER = "executor"


def make_executor(name: str, num_threads: int = 2, context=None):
    """A fresh executor by name (``EXECUTORS``); ``num_threads`` is for ``multi`` only."""
    if name == "single":
        return SingleThreadedExecutor(context=context)
    if name == "multi":
        return MultiThreadedExecutor(num_threads=num_threads, context=context)
    if name == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)  # spin_until_shutdown drives it with spin_once
    raise ValueError(f"unknown executor {name!r}; valid executors: {', '.join(EXECUTORS)}")


def is_events(executor) -> bool:
    """True for an ``rclpy.experimental.EventsExecutor`` (a C++ object, not an rclpy Executor)."""
    from rclpy.impl.implementation_singleton import rclpy_implementation

    return isinstance(executor, rclpy_implementation.EventsExecutor)


_PR_SET_TIMERSLACK = 29


def fine_timer_slack() -> bool:
    """Set the calling thread's timer slack to 1 ns (Linux ``prctl(PR_SET_TIMERSLACK)``; False
    where that is not available). A zero-timeout ``spin_once`` still waits on a timed condition,
    which the kernel lets expire up to the thread's slack (50 us by default) late: in a spin loop
    between bus drains that was 0.30 ms per turn against 0.053 ms with the slack at 1 ns
    (``grasp --composed``, 8 episodes each, beside a training run)."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        return ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_TIMERSLACK, 1, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _spin(executor, stop: threading.Event | None, bus=None) -> None:
    """Spin until shutdown (or ``stop``); raises what the executor raises.

    With a ``stop`` event (a ``SpinThread``) every executor runs a ``spin_once`` loop that ends on
    it, so the executor is shut down only after its thread has left the wait: rclpy's
    ``Executor.shutdown()`` from another thread destroys the guard conditions the spinning
    thread's wait set is built from (``AttributeError: 'NoneType' object has no attribute
    'handle'`` in ``_wait_for_ready_callbacks``, seen with ``grasp --executor single``).

    With an intra-process ``bus`` (``tog_ros.intra``) this thread spins it: after each
    ``spin_once`` it delivers what the callbacks queued on the bus for up to ``DRAIN_BUDGET_S``,
    then gives the executor its turn again (without waiting while deliveries are queued)."""
    if bus is None and not is_events(executor) and stop is None:
        executor.spin()
        return
    context = executor.context if hasattr(executor, "context") else rclpy.get_default_context()
    if bus is not None:
        from tog_ros.intra import DRAIN_BUDGET_S

        bus.bind()
        fine_timer_slack()  # its spin_once(0.0) turns wait out the kernel's timer slack otherwise
    try:
        while context.ok() and not (stop is not None and stop.is_set()):
            executor.spin_once(timeout_sec=0.0 if bus is not None and bus.pending else EVENTS_POLL_S)
            if bus is not None:
                bus.drain(DRAIN_BUDGET_S)
    finally:
        if bus is not None:
            bus.unbind()


def spin_until_shutdown(executor, bus=None) -> None:
    """Spin in this thread until Ctrl-C, SIGTERM or a context shutdown; return quietly on each.
    ``bus``: an intra-process bus this thread spins too (see ``_spin``).

    A callback that raises because a signal shut the context down while it was publishing is
    part of the shutdown too; any other exception propagates."""
    try:
        _spin(executor, None, bus)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():
            raise


class SpinThread:
    """An executor spinning in a thread of its own, stopped and joined before its nodes go.

    A thread still inside rclpy's wait when its nodes are destroyed or the interpreter exits
    aborts the process ("terminate called without an active exception", exit code -6 / 134):
    call ``stop()`` (or leave the ``with`` block) before destroying the executor's nodes. The
    spin ends quietly on a context shutdown (Ctrl-C), and so does a callback that races it.
    """

    def __init__(self, executor, name: str = "tog_spin", bus=None):
        self.executor = executor
        self.bus = bus  # an intra-process bus this thread spins too (see _spin)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, name=name, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        try:
            _spin(self.executor, self._stop, self.bus)
        except ExternalShutdownException:
            pass
        except Exception:
            if rclpy.ok():
                raise
            # the context was shut down while a callback was publishing: that is the shutdown

    def stop(self, timeout_s: float = 5.0) -> bool:
        """Stop the executor and join the thread; False if it is still running after ``timeout_s``."""
        self._stop.set()  # the spin_once loop ends on it (see _spin); then the executor goes
        self.thread.join(timeout_s)
        if not self.thread.is_alive():
            self.executor.shutdown()
        return not self.thread.is_alive()

    def __enter__(self) -> SpinThread:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def declare_executor_parameter(node: Node, default: str = DEFAULT_EXECUTOR) -> str:
    """Declare the node's ``executor`` parameter (read once, at start-up) and return its valid value."""
    name = node.declare_parameter(EXECUTOR_PARAMETER, default, ParameterDescriptor(
        description=f"executor this node spins on, read at start-up: {', '.join(EXECUTORS)}",
        read_only=True)).value
    if name not in EXECUTORS:
        raise ValueError(f"executor must be one of {', '.join(EXECUTORS)}, got {name!r}")
    return name


def run_node(make_node: Callable[[], Node], threads: int = 1, default_executor: str = DEFAULT_EXECUTOR) -> int:
    """rclpy.init, build the node, spin until Ctrl-C / SIGTERM / shutdown; exit without a traceback.

    The node's ``executor`` parameter (``-p executor:=events|single|multi``, default
    ``default_executor``) picks the executor; ``threads`` is ``multi``'s thread count. A managed
    node (``tog_ros.lifecycle.ManagedNode``) is configured and activated before it spins unless its
    ``autostart`` parameter is false. A node whose construction or autostart fails on bad
    configuration (ValueError, ConfigError, a missing file, a parameter of the wrong type) prints
    the reason and exits 1; one left for a lifecycle manager stays up whatever its configure says.
    """
    from tog_ros.lifecycle import autostart

    rclpy.init(args=sys.argv)
    node = None
    try:
        try:
            node = make_node()
            name = declare_executor_parameter(node, default_executor)
            autostart(node)
        except (ValueError, OSError, ParameterException) as exc:
            print(f"{sys.argv[0].rsplit('/', 1)[-1]}: error: {exc}", file=sys.stderr)
            return 1
        executor = make_executor(name, num_threads=max(2, threads))
        executor.add_node(node)
        spin_until_shutdown(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
