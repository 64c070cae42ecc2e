"""Subscriptions that tell who published each message, and the GID of a node's own publishers.

rclpy hands a subscription callback a MessageInfo with the publisher's GID only from rclpy 10 on
(Rolling); the Jazzy wheels installed here (rclpy 7.1) give timestamps and sequence numbers, no
GID (measured: ``source_timestamp``, ``received_timestamp``, ``publication_sequence_number``,
``reception_sequence_number``). The rmw layer has it all along (``rmw_message_info_t.publisher_gid``).
So :class:`BoundSubscription` is an rclpy ``Waitable`` (the extension point rclpy's action server
is built on, run by every executor: single, multi, events) over a plain rcl subscription; it takes
each message with ``rcl_take_serialized_message`` (ctypes on the loaded librcl), which fills the
message info, GID included, and deserializes the bytes with ``rclpy.serialization``. It costs
about 12 us of CPU a message more than a plain subscription (events executor, a 26-joint
JointState: publish, take and callback 22 -> 34 us, one run). On a context with an intra-process
bus (``tog_ros.intra``) it is registered there too: a message handed over in the process
reaches the callback with GID None.

``publisher_gid(publisher)`` is the GID of one of this process's publishers
(``rmw_get_gid_for_publisher``), which tells this node's own endpoints from others' in the graph.
"""

from __future__ import annotations

import ctypes
import fnmatch
import threading
from collections.abc import Callable
from functools import cache

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.qos import QoSDurabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.type_support import check_is_valid_msg_type
from rclpy.waitable import NumberOfEntities, Waitable

GID_BYTES = 16
"""RMW_GID_STORAGE_SIZE of the installed rmw (rmw/types.h)."""
_TAKE_FAILED = 401
"""RCL_RET_SUBSCRIPTION_TAKE_FAILED: nothing to take (another take got it first)."""


class _Allocator(ctypes.Structure):
    _fields_ = [("allocate", ctypes.c_void_p), ("deallocate", ctypes.c_void_p), ("reallocate", ctypes.c_void_p),
                ("zero_allocate", ctypes.c_void_p), ("state", ctypes.c_void_p)]


class _Bytes(ctypes.Structure):
    """rcutils_uint8_array_t, which rcl_serialized_message_t is."""

    _fields_ = [("buffer", ctypes.POINTER(ctypes.c_uint8)), ("buffer_length", ctypes.c_size_t),
                ("buffer_capacity", ctypes.c_size_t), ("allocator", _Allocator)]


class _Gid(ctypes.Structure):
    _fields_ = [("implementation_identifier", ctypes.c_char_p), ("data", ctypes.c_uint8 * GID_BYTES)]


class _MessageInfo(ctypes.Structure):
    _fields_ = [("source_timestamp", ctypes.c_int64), ("received_timestamp", ctypes.c_int64),
                ("publication_sequence_number", ctypes.c_uint64), ("reception_sequence_number", ctypes.c_uint64),
                ("publisher_gid", _Gid), ("from_intra_process", ctypes.c_bool)]


def _loaded(*patterns: str) -> list[str]:
    """Paths of the shared libraries this process has loaded whose file names match ``patterns``
    (fnmatch), in the order of the patterns."""
    with open("/proc/self/maps") as maps:
        paths = {fields[5] for fields in (line.split() for line in maps) if len(fields) >= 6}
    return [path for pattern in patterns
            for path in sorted(p for p in paths if fnmatch.fnmatch(p.rsplit("/", 1)[-1], pattern))]


@cache
def _libs():
    """(librcl, librcutils, the rmw implementation's library) as loaded by rclpy, with the argument types set."""
    import rclpy  # noqa: F401 - loads librcl and the rmw implementation

    try:
        rcl = ctypes.CDLL(_loaded("librcl.so*")[0])
        rcutils = ctypes.CDLL(_loaded("librcutils.so*")[0])
    except IndexError as exc:
        raise RuntimeError("librcl.so / librcutils.so are not loaded in this process: is rclpy imported?") from exc
    rmw = next((lib for lib in map(ctypes.CDLL, _loaded("librmw_implementation.so*", "librmw_*.so*"))
                if hasattr(lib, "rmw_get_gid_for_publisher")), None)
    rcutils.rcutils_get_default_allocator.restype = _Allocator
    rcutils.rcutils_uint8_array_init.argtypes = [ctypes.POINTER(_Bytes), ctypes.c_size_t, ctypes.POINTER(_Allocator)]
    rcutils.rcutils_uint8_array_fini.argtypes = [ctypes.POINTER(_Bytes)]
    rcl.rcl_take_serialized_message.argtypes = [ctypes.c_void_p, ctypes.POINTER(_Bytes),
                                                ctypes.POINTER(_MessageInfo), ctypes.c_void_p]
    rcl.rcl_publisher_get_rmw_handle.argtypes = [ctypes.c_void_p]
    rcl.rcl_publisher_get_rmw_handle.restype = ctypes.c_void_p
    if rmw is not None:
        rmw.rmw_get_gid_for_publisher.argtypes = [ctypes.c_void_p, ctypes.POINTER(_Gid)]
    return rcl, rcutils, rmw


def publisher_gid(publisher) -> bytes:
    """The GID of an rclpy publisher of this process, as ``get_publishers_info_by_topic`` lists it."""
    rcl, _, rmw = _libs()
    if rmw is None:
        raise RuntimeError("no loaded rmw library exports rmw_get_gid_for_publisher")
    gid = _Gid()
    with publisher.handle:
        handle = rcl.rcl_publisher_get_rmw_handle(publisher.handle.pointer)
        if not handle or rmw.rmw_get_gid_for_publisher(handle, ctypes.byref(gid)) != 0:
            raise RuntimeError(f"cannot read the GID of the publisher on {publisher.topic_name}")
    return bytes(gid.data)


async def _done() -> None:
    """An awaitable that is done at once (``BoundSubscription.execute``)."""


class BoundSubscription(Waitable):
    """A subscription whose callback gets ``(message, publisher GID)``; GID None for a message
    handed over in the process by the intra-process bus. Destroy it with :meth:`destroy`."""

    def __init__(self, node, msg_type, topic: str, callback: Callable[[object, bytes | None], None], qos,
                 callback_group=None):
        super().__init__(callback_group or node.default_callback_group)
        check_is_valid_msg_type(msg_type)  # imports the type support
        self._rcl, self._rcutils, _ = _libs()
        self._node = node
        self.msg_type = msg_type
        self.callback = callback
        with node.handle:
            self._subscription = _rclpy.Subscription(node.handle, msg_type, node.resolve_topic_name(topic),
                                                     qos.get_c_qos_profile())
        self.topic_name = self._subscription.get_topic_name()
        self._buffer = _Bytes()
        allocator = self._rcutils.rcutils_get_default_allocator()
        if self._rcutils.rcutils_uint8_array_init(ctypes.byref(self._buffer), 1024, ctypes.byref(allocator)) != 0:
            raise MemoryError("cannot allocate a serialized message buffer")
        self._take_lock = threading.Lock()
        self._index: int | None = None
        self._destroyed = False
        node.add_waitable(self)
        from tog_ros.intra import bus_of

        bus = bus_of(node)
        if bus is not None and qos.durability != QoSDurabilityPolicy.TRANSIENT_LOCAL:
            bus.add(self.topic_name, lambda msg: callback(msg, None))

    # ---------------------------------------------------------------- rclpy Waitable

    def __enter__(self):
        self._subscription.__enter__()

    def __exit__(self, *exc):
        self._subscription.__exit__(*exc)

    def get_num_entities(self) -> NumberOfEntities:
        return NumberOfEntities(num_subs=1)

    def add_to_wait_set(self, wait_set) -> None:
        self._index = wait_set.add_subscription(self._subscription)

    def is_ready(self, wait_set) -> bool:
        return self._index is not None and wait_set.is_ready("subscription", self._index)

    def take_data(self):
        """(serialized bytes, publisher GID), or None when there was nothing to take."""
        info = _MessageInfo()
        with self._take_lock:
            # checked before the handle is entered: once destroy() has set it (under this lock) the
            # handle may already be marked for destruction, and entering it would raise InvalidHandle
            # in the executor's thread, ending the node's spin
            if self._destroyed:
                return None
            with self._subscription:
                ret = self._rcl.rcl_take_serialized_message(self._subscription.pointer, ctypes.byref(self._buffer),
                                                            ctypes.byref(info), None)
                if ret != 0:
                    if ret != _TAKE_FAILED:
                        self._node.get_logger().error(f"taking a message of {self.topic_name} failed (rcl {ret})",
                                                      throttle_duration_sec=5.0)
                    return None
                return (ctypes.string_at(self._buffer.buffer, self._buffer.buffer_length),
                        bytes(info.publisher_gid.data))

    def execute(self, taken):
        """Run the callback now, inside the executor's take, and return an awaitable that is already
        done: a callback's exception then leaves ``spin_once`` as a plain subscription's does, on
        every executor. Not a coroutine function on purpose: rclpy's EventsExecutor (7.1) runs a
        coroutine's exception through a handler that, with one node on the executor, looks the
        node up as ``nodes_[0]`` on a set, which pybind11 reads as the key ``(const char *) 0``:
        a segfault (a grasp CLI stopped by Ctrl-C whose callback published on the shut-down
        context died with -11)."""
        if taken is not None:
            self.callback(deserialize_message(taken[0], self.msg_type), taken[1])
        return _done()

    # ---------------------------------------------------------------- lifetime

    def destroy(self) -> None:
        """Leave the node and free the rcl subscription and the buffer (before the node is destroyed)."""
        with self._take_lock:
            if self._destroyed:
                return
            self._destroyed = True
        self._node.remove_waitable(self)
        self._subscription.destroy_when_not_in_use()
        self._rcutils.rcutils_uint8_array_fini(ctypes.byref(self._buffer))
