"""An estimator over a socket: ``t6d serve --estimator SPEC`` and the client
``remote:tcp://HOST:PORT``, so a model in another environment or on another machine drives the
benchmark (closed loop too).

Transport: ZeroMQ request-reply (pyzmq), messages packed with msgpack. Nothing is pickled:
arrays travel as ``{"dtype", "shape", "data"}`` with the raw little-endian bytes and a dtype
from :data:`ARRAY_DTYPES`, and the server rebuilds them with ``np.frombuffer``; floats are
float64 on the wire, so a served estimator returns bit for bit what it returns in process.

Protocol (version :data:`PROTOCOL_VERSION`; every message carries ``"v"``, a request of another
version is answered with an error, an answer of another version raises):

- ``{"op": "hello"}`` -> ``{"ok": true, "name", "uses_ground_truth"}`` (the client sends it once).
- ``{"op": "estimate", "rgb", "depth" (array or nil), "K", "reset"?, "ground_truth"?,
  "frame_id"?, "context"?}`` -> ``{"ok": true, "detections": [...], "reported_time"}``.
- any failure -> ``{"ok": false, "error": "one line"}`` (raised by the client as
  :class:`t6d.errors.RemoteEstimatorError`).

The rest of the Estimator interface travels with the next ``estimate``, in one round trip:
``reset(seed)`` as ``"reset": {"seed": seed}`` (applied first), ``set_frame_id`` as
``"frame_id"``, ``set_frame_context`` as ``"context"`` (``{"T_world_cam": 4x4 array, "time",
"camera", "closed_loop"}``), and ``set_ground_truth`` as ``"ground_truth"`` -- sent only when the served
estimator says ``uses_ground_truth`` (the oracles). A served oracle therefore sees ground truth
only because this client sends it; a learned model never receives it.

The client waits ``timeout`` [s] (``remote:tcp://HOST:PORT?timeout=S``, default
:data:`DEFAULT_TIMEOUT`) for each answer and then raises ``RemoteEstimatorError`` saying the
server is gone (the benchmark records ``estimator_error`` for that episode and goes on); its
next call starts on a fresh socket, so a restarted server is picked up. The server binds the
loopback address unless given ``--host``.
"""

from __future__ import annotations

import logging
import time
from urllib.parse import parse_qs, urlsplit

import numpy as np

from sim.pose import Pose
from t6d.detection import Detection
from t6d.errors import RemoteEstimatorError
from t6d.estimators.base import Estimator, FrameContext

log = logging.getLogger(__name__)

PROTOCOL_VERSION = 1
DEFAULT_TIMEOUT = 60.0  # [s] per answer: a GPU model's first call may warm up for a while
DEFAULT_PORT = 5577
ARRAY_DTYPES = ("uint8", "uint16", "int16", "int32", "int64", "float32", "float64", "bool")
MAX_MESSAGE_BYTES = 256 * 2**20  # a 4K rgb + depth frame is ~80 MB; refuse anything far larger


# -- wire format -----------------------------------------------------------------------------
def pack_array(a: np.ndarray | None) -> dict | None:
    """An array as ``{"dtype", "shape", "data"}`` (C order, little-endian), None as None."""
    if a is None:
        return None
    a = np.asarray(a)
    if a.dtype.name not in ARRAY_DTYPES:
        raise ValueError(f"arrays on the wire are one of {ARRAY_DTYPES}, found {a.dtype}")
    a = np.ascontiguousarray(a, dtype=a.dtype.newbyteorder("<"))
    return {"dtype": a.dtype.name, "shape": list(a.shape), "data": a.tobytes()}


def unpack_array(d: dict | None) -> np.ndarray | None:
    """The inverse of :func:`pack_array`; ``ValueError`` for an unknown dtype or a size that does
    not fit the shape."""
    if d is None:
        return None
    if not isinstance(d, dict) or set(d) != {"dtype", "shape", "data"}:
        raise ValueError("an array is a map with exactly dtype, shape and data")
    if d["dtype"] not in ARRAY_DTYPES:
        raise ValueError(f"array dtype must be one of {ARRAY_DTYPES}, found {d['dtype']!r}")
    dtype = np.dtype(d["dtype"]).newbyteorder("<")
    shape = tuple(int(n) for n in d["shape"])
    if int(np.prod(shape)) * dtype.itemsize != len(d["data"]):
        raise ValueError(f"array of shape {shape} and dtype {d['dtype']} needs {int(np.prod(shape)) * dtype.itemsize} "
                         f"bytes, found {len(d['data'])}")
    return np.frombuffer(d["data"], dtype=dtype).reshape(shape).astype(dtype.newbyteorder("="))


def pack_detection(d: Detection) -> dict:
    return {"obj_id": int(d.obj_id), "score": float(d.score), "R": pack_array(np.asarray(d.R, np.float64)),
            "t": pack_array(np.asarray(d.t, np.float64)),
            "box": None if d.box_xyxy is None else pack_array(np.asarray(d.box_xyxy, np.float64))}


def unpack_detection(m: dict) -> Detection:
    return Detection(int(m["obj_id"]), float(m["score"]), Pose(unpack_array(m["R"]), unpack_array(m["t"])),
                     unpack_array(m["box"]))


def _dumps(message: dict) -> bytes:
    import msgpack

    return msgpack.packb({"v": PROTOCOL_VERSION, **message}, use_bin_type=True)


def _loads(data: bytes) -> dict:
    import msgpack

    # No ext types are registered: msgpack yields only plain maps, lists, numbers, str, bytes.
    message = msgpack.unpackb(data, raw=False)  # size: the server socket's MAXMSGSIZE
    if not isinstance(message, dict):
        raise ValueError(f"a message is a map, found {type(message).__name__}")
    return message


# -- client ----------------------------------------------------------------------------------
def parse_address(address: str) -> tuple[str, float]:
    """``tcp://HOST:PORT[?timeout=S]`` -> (``tcp://HOST:PORT``, timeout [s] or the default)."""
    parts = urlsplit(address)
    if parts.scheme != "tcp" or not parts.hostname or parts.port is None:
        raise RemoteEstimatorError(f"a served estimator's address is tcp://HOST:PORT[?timeout=S], found {address!r}")
    query = parse_qs(parts.query)
    unknown = sorted(set(query) - {"timeout"})
    if unknown:
        raise RemoteEstimatorError(f"{address!r}: unknown options {unknown}; the only one is timeout=S")
    try:
        timeout = float(query["timeout"][0]) if "timeout" in query else DEFAULT_TIMEOUT
    except ValueError:
        raise RemoteEstimatorError(f"{address!r}: timeout must be a number of seconds") from None
    if not timeout > 0:
        raise RemoteEstimatorError(f"{address!r}: timeout must be > 0 s, found {timeout}")
    return f"tcp://{parts.hostname}:{parts.port}", timeout


_NO_RESET = object()


class RemoteEstimator(Estimator):
    """The estimator served at ``address`` (``tcp://HOST:PORT[?timeout=S]``) by ``t6d serve``.

    Args:
        address: the server's address.
        timeout: seconds to wait for each answer (overrides the address's ``timeout``).
    Raises:
        RemoteEstimatorError: at construction when the server does not answer ``hello``.
    """

    def __init__(self, address: str, timeout: float | None = None) -> None:
        import zmq

        self.endpoint, url_timeout = parse_address(address)
        self.timeout = float(timeout) if timeout is not None else url_timeout
        self._context = zmq.Context.instance()
        self._socket = None
        self._reset = _NO_RESET
        self._gt = None
        self._frame_id = None
        self._frame_context = None
        hello = self._call({"op": "hello"})
        self.name = f"remote:{hello.get('name', '?')}"
        self.uses_ground_truth = bool(hello.get("uses_ground_truth", False))

    def _open(self):
        import zmq

        if self._socket is None:
            s = self._context.socket(zmq.REQ)
            s.setsockopt(zmq.LINGER, 0)
            s.setsockopt(zmq.RCVTIMEO, int(1000 * self.timeout))
            s.setsockopt(zmq.SNDTIMEO, int(1000 * self.timeout))
            s.connect(self.endpoint)
            self._socket = s
        return self._socket

    def _drop_socket(self) -> None:
        if self._socket is not None:
            self._socket.close(linger=0)
            self._socket = None

    def _call(self, request: dict) -> dict:
        import zmq

        socket = self._open()
        try:
            socket.send(_dumps(request))
            reply = _loads(socket.recv())
        except zmq.Again:
            self._drop_socket()  # a REQ socket without its answer cannot send again
            raise RemoteEstimatorError(f"no answer from {self.endpoint} within {self.timeout:g} s: the server is gone "
                                       "or stuck (is `t6d serve` running there?)") from None
        except (zmq.ZMQError, ValueError) as e:
            self._drop_socket()
            raise RemoteEstimatorError(f"{self.endpoint}: {type(e).__name__}: {e}") from e
        if reply.get("v") != PROTOCOL_VERSION:
            raise RemoteEstimatorError(f"{self.endpoint} speaks protocol version {reply.get('v')!r}, "
                                       f"this client {PROTOCOL_VERSION}")
        if not reply.get("ok"):
            raise RemoteEstimatorError(f"{self.endpoint}: the served estimator failed: {reply.get('error')}")
        return reply

    def reset(self, seed: int | None = None) -> None:
        self._reset = seed  # sent with the next estimate

    def set_ground_truth(self, ground_truth) -> None:
        if self.uses_ground_truth:
            self._gt = list(ground_truth)

    def set_frame_id(self, scene_id: int, im_id: int) -> None:
        self._frame_id = [int(scene_id), int(im_id)]

    def set_frame_context(self, context: FrameContext) -> None:
        self._frame_context = {"T_world_cam": pack_array(context.T_world_cam.as_matrix()), "time": float(context.time),
                         "camera": str(context.camera), "closed_loop": bool(context.closed_loop)}

    def estimate(self, rgb, depth, K) -> list[Detection]:
        request = {"op": "estimate", "rgb": pack_array(np.asarray(rgb)),
                   "depth": pack_array(None if depth is None else np.asarray(depth)),
                   "K": pack_array(np.asarray(K, dtype=np.float64))}
        if self._reset is not _NO_RESET:
            request["reset"] = {"seed": None if self._reset is None else int(self._reset)}
        if self._gt is not None:
            request["ground_truth"] = [pack_detection(d) for d in self._gt]
        if self._frame_id is not None:
            request["frame_id"] = self._frame_id
        if self._frame_context is not None:
            request["context"] = self._frame_context
        reply = self._call(request)
        self._reset = _NO_RESET  # applied (a failed call keeps it for the next one)
        self.reported_time = reply.get("reported_time")
        return [unpack_detection(m) for m in reply["detections"]]

    def close(self) -> None:
        self._drop_socket()


# -- server ----------------------------------------------------------------------------------
def handle(estimator: Estimator, message: dict) -> dict:
    """The answer to one request (never raises: failures become ``{"ok": False, "error"}``)."""
    try:
        if message.get("v") != PROTOCOL_VERSION:
            return {"ok": False, "error": f"protocol version {message.get('v')!r} is not this server's "
                                          f"{PROTOCOL_VERSION}"}
        op = message.get("op")
        if op == "hello":
            name = getattr(estimator, "name", None)
            return {"ok": True, "name": name if isinstance(name, str) and name else type(estimator).__name__,
                    "uses_ground_truth": bool(estimator.uses_ground_truth)}
        if op != "estimate":
            return {"ok": False, "error": f"unknown op {op!r}; expected hello or estimate"}
        if "reset" in message:
            estimator.reset(message["reset"]["seed"])
        if "frame_id" in message:
            estimator.set_frame_id(*message["frame_id"])
        if "context" in message:
            c = message["context"]
            T = np.asarray(unpack_array(c["T_world_cam"]), dtype=np.float64)
            estimator.set_frame_context(FrameContext(Pose(T[:3, :3], T[:3, 3]), float(c["time"]), str(c["camera"]),
                                                     bool(c["closed_loop"])))
        if "ground_truth" in message:
            estimator.set_ground_truth([unpack_detection(m) for m in message["ground_truth"]])
        dets = estimator.estimate(unpack_array(message["rgb"]), unpack_array(message["depth"]),
                                  unpack_array(message["K"]))
        return {"ok": True, "detections": [pack_detection(d) for d in dets],
                "reported_time": estimator.reported_time}
    except Exception as e:  # the client gets every failure as one line; the server goes on
        log.warning("request failed: %s: %s", type(e).__name__, e)
        return {"ok": False, "error": f"{type(e).__name__}: {e}".replace("\n", " ")}


def serve(estimator: Estimator, host: str = "127.0.0.1", port: int = DEFAULT_PORT, ready=None,
          max_requests: int | None = None) -> None:
    """Answer requests for ``estimator`` on ``tcp://host:port`` until interrupted (or
    ``max_requests``); ``port`` 0 picks a free port. ``ready(endpoint)`` is called once bound."""
    import zmq

    context = zmq.Context.instance()
    socket = context.socket(zmq.REP)
    socket.setsockopt(zmq.LINGER, 0)
    socket.setsockopt(zmq.MAXMSGSIZE, MAX_MESSAGE_BYTES)
    if port == 0:
        port = socket.bind_to_random_port(f"tcp://{host}")
    else:
        socket.bind(f"tcp://{host}:{port}")
    endpoint = f"tcp://{host}:{port}"
    if ready is not None:
        ready(endpoint)
    served = 0
    try:
        while max_requests is None or served < max_requests:
            data = socket.recv()
            start = time.perf_counter()
            try:
                reply = handle(estimator, _loads(data))
            except Exception as e:  # not msgpack, too large, not a map
                reply = {"ok": False, "error": f"unreadable request: {type(e).__name__}: {e}"}
            socket.send(_dumps(reply))
            served += 1
            log.debug("request %d answered in %.1f ms", served, 1000 * (time.perf_counter() - start))
    finally:
        socket.close(linger=0)
