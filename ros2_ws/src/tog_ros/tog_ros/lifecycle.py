"""Managed (lifecycle) nodes: the graph's nodes as ROS 2 managed nodes, and their autostart.

``ManagedNode`` is an ``rclpy.lifecycle.LifecycleNode`` (services ``<node>/change_state``,
``<node>/get_state``, ... from lifecycle_msgs) whose transitions call four small hooks:

- ``configure()``: read the parameters, load what they name (models, checkpoints), refuse bad
  values by raising one of ``CONFIG_ERRORS``; the transition then returns FAILURE, the reason is
  logged and kept (``transition_error``), what was loaded is released (``cleanup()``) and the node
  stays unconfigured and alive;
- ``activate()`` / ``deactivate()``: start and stop acting (``active`` is set before
  ``activate()`` runs and cleared before ``deactivate()`` runs, so callbacks that read it stop
  at once);
- ``cleanup()``: release what ``configure()`` loaded (also called after a failed configure and
  on shutdown or destruction, so it tolerates a half-configured node).

Shutdown from any state deactivates and cleans up as needed. An unexpected exception in a hook
is logged with its traceback and returns ERROR; the node then releases everything and is back
in unconfigured.

The ``autostart`` parameter (default true; read once, at start-up) says whether the process
drives the node to active itself (``start``: what ``tog_ros.executors.run_node`` and the graph
composition do) or leaves it unconfigured for an external lifecycle manager.
"""

from __future__ import annotations

import traceback

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn

AUTOSTART = "autostart"
"""The parameter that makes a managed node configure and activate itself at start-up."""
UNCONFIGURED, INACTIVE, ACTIVE, FINALIZED = "unconfigured", "inactive", "active", "finalized"
"""The primary lifecycle states' labels (lifecycle_msgs/State)."""


class ManagedNode(LifecycleNode):
    """A lifecycle node whose transitions call ``configure``, ``activate``, ``deactivate`` and
    ``cleanup`` (see the module docstring); ``autostart``: the parameter's default."""

    CONFIG_ERRORS: tuple[type[BaseException], ...] = (ValueError, OSError, ParameterException)
    """What ``configure()`` raises for a bad parameter or a file that does not load: FAILURE, not ERROR."""

    def __init__(self, node_name: str, *, autostart: bool = True, **kwargs):
        super().__init__(node_name, **kwargs)
        self.autostart = bool(self.declare_parameter(AUTOSTART, autostart, ParameterDescriptor(
            description="configure and activate at start-up (false: wait for a lifecycle manager's "
                        "change_state calls)", read_only=True)).value)
        self.active = False
        """True from activation until deactivation: the node acts (publishes, steps, serves)."""
        self.configured = False
        """True in inactive and active: what configure loaded is there."""
        self.transition_error: BaseException | None = None
        """Why the latest transition failed (None after one that succeeded)."""
        self._quiet = False  # start(): the caller reports a failure itself
        self._refuse_invalid_transitions()

    def _refuse_invalid_transitions(self) -> None:
        """A ChangeState request for a transition the current state does not have (deactivate while
        unconfigured) raises out of rclpy's service callback, which ends the executor's spin and
        the node with it; here it is answered ``success: false`` and logged, as rclcpp does."""
        from rclpy.impl.implementation_singleton import rclpy_implementation

        service = self._service_change_state
        change_state = service.callback

        def refusing(request, response):
            try:
                return change_state(request, response)
            except rclpy_implementation.RCLError as exc:
                self.get_logger().warning(f"refused transition {request.transition.id} "
                                          f"{request.transition.label!r} in state {self.lifecycle_state}: {exc}")
                response.success = False
                return response

        service.callback = refusing

    # ---------------------------------------------------------------- hooks (override)

    def configure(self) -> None:
        """Read the parameters and load what they name; raise one of ``CONFIG_ERRORS`` to refuse."""

    def activate(self) -> None:
        """Start acting."""

    def deactivate(self) -> None:
        """Stop acting."""

    def cleanup(self) -> None:
        """Release what ``configure`` loaded (tolerates a half-configured node)."""

    # ---------------------------------------------------------------- state

    @property
    def lifecycle_state(self) -> str:
        """The current state's label: unconfigured, inactive, active, finalized, or a transition's
        (configuring, activating, ...) while one runs."""
        return self._state_machine.current_state[1]  # rclpy 7.1 has no public accessor

    # ---------------------------------------------------------------- transitions (rclpy's callbacks)

    def on_configure(self, state) -> TransitionCallbackReturn:
        result = self._run("configure", self.configure)
        if result == TransitionCallbackReturn.SUCCESS:
            self.configured = True
        else:
            self._release()
        return result

    def on_activate(self, state) -> TransitionCallbackReturn:
        self.active = True
        result = self._run("activate", self.activate)
        if result != TransitionCallbackReturn.SUCCESS:
            self.active = False
        return result

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        self.active = False
        return self._run("deactivate", self.deactivate)

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        result = self._run("cleanup", self.cleanup)
        if result == TransitionCallbackReturn.SUCCESS:
            self.configured = False
        return result

    def on_shutdown(self, state) -> TransitionCallbackReturn:
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state) -> TransitionCallbackReturn:
        self._release()
        return TransitionCallbackReturn.SUCCESS  # back to unconfigured

    def _run(self, name: str, hook) -> TransitionCallbackReturn:
        try:
            hook()
        except self.CONFIG_ERRORS as exc:
            self.transition_error = exc
            if not self._quiet:
                self.get_logger().error(f"{name} refused: {exc}")
            return TransitionCallbackReturn.FAILURE
        except Exception as exc:  # noqa: BLE001 - a bug in a hook: say where, go back to unconfigured
            self.transition_error = exc
            self.get_logger().error(f"{name} raised:\n{traceback.format_exc()}")
            return TransitionCallbackReturn.ERROR
        self.transition_error = None
        return TransitionCallbackReturn.SUCCESS

    def _release(self) -> None:
        """Deactivate and clean up whatever is up (shutdown, an error, destruction, a failed configure)."""
        if self.active:
            self.active = False
            self._best_effort("deactivate", self.deactivate)
        self._best_effort("cleanup", self.cleanup)
        self.configured = False

    def _best_effort(self, name: str, hook) -> None:
        try:
            hook()
        except Exception:  # noqa: BLE001 - releasing on the way out: log it, release the rest
            self.get_logger().error(f"{name} while releasing raised:\n{traceback.format_exc()}")

    def destroy_node(self):
        self._release()
        return super().destroy_node()


class TransitionFailed(RuntimeError):
    """``start`` could not drive a node to active and the hook raised nothing to pass on."""


def start(node: ManagedNode) -> None:
    """Configure and activate ``node`` (its autostart); a refusal re-raises what the hook raised
    (a ValueError naming the bad parameter, ...), without the node also logging it."""
    node._quiet = True
    try:
        for name, trigger in (("configure", node.trigger_configure), ("activate", node.trigger_activate)):
            if trigger() != TransitionCallbackReturn.SUCCESS:
                if node.transition_error is not None:
                    raise node.transition_error
                raise TransitionFailed(f"{node.get_name()}: {name} failed")
    finally:
        node._quiet = False


def autostart(node) -> None:
    """``start(node)`` for a managed node whose ``autostart`` parameter is true; nothing otherwise."""
    if isinstance(node, ManagedNode) and node.autostart:
        start(node)
