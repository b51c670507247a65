"""The Ray connection of a sweep: a local Ray of its own, or a cluster checked before it is joined.

:func:`ray_session` is the one place the kit starts or joins Ray; :func:`probe` tells within seconds
whether a cluster head answers at an address, with one clear error naming it.
"""
from __future__ import annotations

import contextlib
import logging
import os
import socket
import time
from pathlib import Path

DEFAULT_PORT = 6379


def _split_address(address: str) -> tuple[str, int]:
    hostport = address.split("://", 1)[-1]
    host, _, port = hostport.rpartition(":")
    if not host:
        return hostport, DEFAULT_PORT
    try:
        return host.strip("[]"), int(port)
    except ValueError:
        raise ConnectionError(f"Ray address {address!r}: port {port!r} is not a number (expected host:port)") from None


def probe(address: str, timeout_s: float = 10.0) -> None:
    """Fail within about ``timeout_s`` with one clear error if no Ray head answers at ``address``.

    A plain socket check, because Ray offers no public call that fits: ``ray.init(address=...)`` has no
    connect timeout (it retries an unreachable head for minutes, or aborts the process), and
    ``ray.util.state`` and ``ray.job_submission`` talk to the dashboard's HTTP port (another port, only
    with ``ray[default]`` on this machine and a dashboard on the head) after finding it through Ray's
    internal GCS client. So the check connects to the head's GCS port over TCP and, the GCS being a
    gRPC server, sends the HTTP/2 connection preface, which an HTTP/2 server must answer with a
    SETTINGS frame first (RFC 9113, section 3.4). That tells a Ray head from a wrong host, a closed port,
    a silent port and a server of another protocol (not from another gRPC server); a refused
    authentication token or a version mismatch is then reported by ``ray.init`` itself. With TLS
    (``RAY_USE_TLS``) and for a Ray Client address (``ray://``) the TCP connect is the whole check.
    """
    if address == "auto":
        return  # Ray reads the local cluster's address file and fails at once if there is none
    host, port = _split_address(address)
    where = f"Ray cluster at {address!r}"
    hint = "start one with `ray start --head` (see the README), or leave the address out for a local Ray"
    deadline = time.monotonic() + timeout_s
    try:
        sock = socket.create_connection((host, port), timeout=timeout_s)
    except socket.gaierror:
        raise ConnectionError(f"{where}: cannot resolve host {host!r}; {hint}") from None
    except ConnectionRefusedError:
        raise ConnectionError(f"{where}: connection refused (nothing listens on port {port}); {hint}") from None
    except TimeoutError:
        raise ConnectionError(f"{where}: no answer within {timeout_s:g} s (host down or port filtered); {hint}") from None
    except OSError as exc:
        raise ConnectionError(f"{where}: unreachable ({exc.strerror or exc}); {hint}") from None
    with sock:
        if address.startswith("ray://") or os.environ.get("RAY_USE_TLS", "0").lower() in ("1", "true"):
            return
        preface = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + bytes([0, 0, 0, 4, 0, 0, 0, 0, 0])  # + empty SETTINGS
        head = b""
        try:
            sock.sendall(preface)
            while len(head) < 9:  # the first frame's header: length (3), type (1), flags (1), stream (4)
                sock.settimeout(max(0.01, deadline - time.monotonic()))
                chunk = sock.recv(9 - len(head))
                if not chunk:
                    break
                head += chunk
        except TimeoutError:
            raise ConnectionError(f"{where}: port {port} is open but no Ray head answered within {timeout_s:g} s") from None
        except OSError as exc:
            raise ConnectionError(f"{where}: port {port} answers but is not a Ray head "
                                  f"({exc.strerror or exc} during the HTTP/2 handshake)") from None
    if len(head) < 9 or head[3] != 4 or head[4] & 1 or any(head[5:9]):
        got = f"it sent {head!r}" if head else "it closed the connection"
        raise ConnectionError(f"{where}: port {port} answers but is not a Ray head (no HTTP/2 SETTINGS frame: "
                              f"{got})")


LOCAL_START_TRIES = 3
"""Starts of a local Ray before giving up: Ray waits a fixed 30 s for its raylet, which a loaded machine can miss."""


def start_local(cpus: int | None = None, tries: int = LOCAL_START_TRIES) -> None:
    """``ray.init`` of a new local Ray with ``cpus`` CPUs (default: all), retried after Ray's own "timed out
    during startup" (its raylet did not register within Ray's fixed 30 s, as happens on a loaded machine)."""
    import ray

    for attempt in range(1, tries + 1):
        try:
            ray.init(address="local", num_cpus=cpus or os.cpu_count(), include_dashboard=False,
                     object_store_memory=150 * 2 ** 20, logging_level=logging.WARNING)
            return
        except Exception as exc:  # Ray raises a bare Exception for this
            if "timed out during startup" not in str(exc) or attempt == tries:
                raise
            ray.shutdown()


@contextlib.contextmanager
def ray_session(address: str | None = None, cpus: int | None = None, connect_timeout_s: float = 10.0,
                ship_code: bool | None = None):
    """Ray for one sweep: an existing connection of this process as it is; else the cluster at
    ``address`` (or ``RAY_ADDRESS``); else (no address, or ``"local"``) an embedded local Ray with
    ``cpus`` CPUs, shut down after."""
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    import ray

    address = None if address == "local" else (address or os.environ.get("RAY_ADDRESS") or None)
    if address:
        probe(address, connect_timeout_s)
    if ray.is_initialized():
        if address and address != "auto":
            current = ray.get_runtime_context().gcs_address
            if _split_address(current) != _split_address(address) and not address.startswith("ray://"):
                raise ConnectionError(f"Ray cluster at {address!r}: this process is already connected to Ray at "
                                      f"{current}; call ray.shutdown() first")
        yield ray
        return
    if address:
        env = {}
        if ship_code is None or ship_code:  # the driver's hsp_lib on every node (same code as the driver)
            import hsp_lib
            env = {"py_modules": [str(Path(hsp_lib.__file__).parent)], "excludes": ["__pycache__"]}
        try:
            ray.init(address=address, runtime_env=env or None, log_to_driver=True, logging_level=logging.WARNING)
        except ConnectionError as exc:  # the head answered the probe, so the connection itself was refused
            token = " (a head started with token authentication needs RAY_AUTH_MODE=token and the cluster's token in " \
                    "RAY_AUTH_TOKEN or ~/.ray/auth_token on this machine)" if not os.environ.get("RAY_AUTH_TOKEN") else ""
            raise ConnectionError(f"Ray cluster at {address!r}: the head answers but refused this client: {exc}{token}") from None
    else:
        os.environ.pop("RAY_ADDRESS", None)  # an empty RAY_ADDRESS would make ray.init look for a cluster
        # "local": a new Ray of this process's own, whatever cluster file another Ray left behind
        start_local(cpus)
    try:
        yield ray
    finally:
        ray.shutdown()
