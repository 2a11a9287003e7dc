"""The one `main()` body of our ROS nodes: init, build, spin, and always clean up.

A node whose parameters are invalid raises ConfigError (tello_common.params) while being
built; that is logged as one line naming the parameter, the value and what was expected, and
the process exits with code 2, so a runner or a test sees the reason and the status. rclpy's
own parameter errors (e.g. `-p use_sim_time:=abc`, declared inside rclpy) end the same way.
Ctrl-C and an external shutdown end the spin quietly.

SIGINT and SIGTERM are ours, not rclpy's: Python's default SIGINT handler raises
KeyboardInterrupt at whatever Python line runs, and that may be inside rclpy's C++ take of a
message (the generated converter calls the message class's Python constructor and setters).
The converter then returns NULL and rclpy fails with pybind11's "Unable to convert call
argument '0' to Python object", a RuntimeError that is no KeyboardInterrupt: the node died with
a traceback and exit code 1 (seen once in gate_detector at the end of a race, when the runner
stops the nodes while 30 images a second are being taken). So a signal only triggers a guard
condition, and its callback ends the spin between callbacks. Python runs a handler only when
the main thread is back in Python, so the executor waits at most SPIN_POLL_S at a time (rclpy's
own handler, now off, woke the wait itself).
"""
from __future__ import annotations

import signal
from typing import Callable, TypeVar

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from .params import ConfigError

N = TypeVar("N", bound=Node)
EXIT_INVALID_PARAMETERS = 2
#: what ends a node's start with exit code 2
PARAMETER_ERRORS: tuple[type[Exception], ...] = (ConfigError, ParameterException)
#: longest wait for work in one go: a signal is handled within this
SPIN_POLL_S = 0.1


class StopRequested(KeyboardInterrupt):
    """SIGINT or SIGTERM, raised by a guard condition's callback: between callbacks."""


class _StopSignals:
    """SIGINT/SIGTERM: a guard condition of the node once it spins; KeyboardInterrupt before."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.guard = None  # set once the node spins
        self.done = False  # the spin has ended: the shutdown sequence must not be cut short
        self._old = {s: signal.signal(s, self._on_signal) for s in self.SIGNALS}

    def _on_signal(self, _signum, _frame) -> None:
        if self.done:
            return
        if self.guard is None:  # still building the node: nothing of rclpy's C++ is running
            raise KeyboardInterrupt
        self.guard.trigger()  # thread- and signal-safe: the executor wakes, the callback raises

    def arm(self, node: Node) -> None:
        """Let a signal end `node`'s spin from now on."""
        self.guard = node.create_guard_condition(self._stop)

    @staticmethod
    def _stop() -> None:
        raise StopRequested

    def restore(self) -> None:
        """Put back the handlers that were there before."""
        for sig, handler in self._old.items():
            signal.signal(sig, handler)


def log_invalid_parameters(logger_name: str, exc: Exception) -> int:
    """Log the one line a user reads to fix the parameter; returns the exit code (2)."""
    rclpy.logging.get_logger(logger_name).fatal(f"invalid parameters: {exc}")
    return EXIT_INVALID_PARAMETERS


def spin_node(make_node: Callable[[], N], logger_name: str,
              config_error: type[Exception] = ConfigError,
              args: list[str] | None = None,
              make_executor: Callable[[], Executor] = SingleThreadedExecutor,
              before_destroy: Callable[[N], None] | None = None,
              spin: Callable[[N, Executor], None] | None = None) -> int:
    """Build the node, spin it until a signal or shutdown, clean up; return the exit code.

    `spin(node, executor)` replaces the spin for a node that runs its own loop; it must wait
    in spin_once with a timeout (at most ~SPIN_POLL_S), so that a signal is handled.
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    signals = _StopSignals()
    node: N | None = None
    executor: Executor | None = None
    code = 0
    try:
        node = make_node()
        executor = make_executor()
        executor.add_node(node)
        signals.arm(node)
        if spin is None:
            while executor.context.ok():  # executor.spin(), with a bounded wait
                executor.spin_once(timeout_sec=SPIN_POLL_S)
        else:
            spin(node, executor)
    except (config_error, *PARAMETER_ERRORS) as exc:
        code = log_invalid_parameters(logger_name, exc)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        signals.done = True
        if node is not None and before_destroy is not None:
            try:
                before_destroy(node)
            except Exception:  # noqa: BLE001 - the context may already be gone
                pass
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
        signals.restore()
    return code
