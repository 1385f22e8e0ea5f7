"""Checks of the command-line options that config validation cannot see, run before any stage and before the run
lock (each raises :class:`benchmark.config.ConfigError`, exit status 2, within ~2 s):

* the training device: ``cuda`` needs a visible CUDA GPU;
* the Ray executor: Ray installed, and a cluster address reachable (a TCP connect with a timeout; ``auto`` needs a
  running cluster on this machine);
* ``--workers``: >= 1; more than the CPUs is capped at the CPUs (said in the log; the executor caps again at the
  units to compute);
* output paths (``--out`` of ``run``, ``--out`` / ``--json`` of ``identify``): writable, probed by creating a file.
"""

from __future__ import annotations

import logging
import os
import socket
import tempfile
from pathlib import Path

from benchmark.errors import ConfigError

logger = logging.getLogger(__name__)

#: seconds a Ray address gets to accept a TCP connection
CONNECT_TIMEOUT_S = 1.5
#: Ray's port of a head node when an address names none
RAY_DEFAULT_PORT = 6379


def check_device(device: str) -> None:
    """``cuda`` needs ``torch.cuda.is_available()``; ``cpu`` and ``auto`` always pass."""
    if device != "cuda":
        return
    import torch

    if not torch.cuda.is_available():
        built = f"built with CUDA {torch.version.cuda}" if torch.version.cuda else "a CPU-only build"
        raise ConfigError(f"--device cuda (training.device): no CUDA GPU is visible to torch {torch.__version__} "
                          f"({built}); use --device cpu, or auto (a GPU when there is one)")


def _ray_current_cluster() -> str | None:
    """The address ``ray.init(address="auto")`` would use: $RAY_ADDRESS, else the running local cluster's file."""
    if os.environ.get("RAY_ADDRESS"):
        return os.environ["RAY_ADDRESS"]
    p = Path(tempfile.gettempdir()) / "ray" / "ray_current_cluster"
    try:
        return p.read_text().strip() or None
    except OSError:
        return None


def _host_port(address: str) -> tuple[str, int]:
    addr = address.split("://", 1)[-1].rstrip("/")
    host, sep, port = addr.rpartition(":")
    if not sep:
        return addr, RAY_DEFAULT_PORT
    try:
        return host.strip("[]"), int(port)
    except ValueError:
        raise ConfigError(f"--ray-address {address!r}: expected host:port, 'auto' or ray://host:port") from None


def ray_available() -> bool:
    """Is Ray installed (the optional ``[ray]`` extra)? Found, not imported: importing it alone takes a second."""
    from importlib.util import find_spec

    return find_spec("ray") is not None


def check_ray(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """Ray installed; a non-empty ``address`` reachable within ``timeout_s`` ('' starts a local instance)."""
    if not ray_available():
        raise ConfigError("--executor ray: Ray is not installed (pip install -e '.[ray]')")
    if not address:
        return
    target = address
    if address == "auto":
        target = _ray_current_cluster()
        if target is None:
            raise ConfigError("--ray-address auto: no running Ray cluster on this machine ($RAY_ADDRESS unset, no "
                              f"{tempfile.gettempdir()}/ray/ray_current_cluster); start one with `ray start --head`, "
                              "give host:port, or leave the address out for a local instance")
    host, port = _host_port(target)
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            pass
    except OSError as exc:
        via = f" (from {address!r})" if target != address else ""
        raise ConfigError(f"--ray-address {target}{via}: not reachable within {timeout_s:g} s "
                          f"({exc.__class__.__name__}: {exc}); is the cluster running?") from None


def check_workers(workers: int | None, executor: str, ray_address: str) -> int | None:
    """``--workers`` >= 1, capped at the CPUs where it sets processes or CPUs of this machine; returns it."""
    from learners.training import available_cpus

    if workers is None:
        return None
    if workers < 1:
        raise ConfigError(f"--workers {workers}: expected an integer >= 1 (leave it out for one per CPU)")
    local = executor == "local" or (executor == "ray" and not ray_address)
    cpus = available_cpus()
    if local and workers > cpus:
        logger.info(f"--workers {workers}: capped at {cpus} (the CPUs this process may use)")
        return cpus
    return workers


def check_writable_dir(path: Path, option: str) -> None:
    """``path`` is (or can be made as) a folder this process can write: the nearest existing ancestor is a folder
    and a file can be created in it."""
    path = Path(path)
    probe = path
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        raise ConfigError(f"{option} {path}: {probe} is not a folder")
    try:
        fd, name = tempfile.mkstemp(prefix=".write-probe-", dir=probe)
    except OSError as exc:
        raise ConfigError(f"{option} {path}: cannot write in {probe} ({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(name)


def check_writable_file(path: Path, option: str) -> None:
    """A file can be written at ``path``: not a folder, its folder exists and is writable."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{option} {path}: is a folder, expected a file path")
    parent = path.parent
    if not parent.is_dir():
        raise ConfigError(f"{option} {path}: the folder {parent} does not exist" if not parent.exists()
                          else f"{option} {path}: {parent} is not a folder")
    check_writable_dir(parent, option)
