"""A network namespace with only the loopback interface, for the tests that start Ray.

Ray 2.60 listens on every interface and advertises the machine's address even when told
``--node-ip-address 127.0.0.1``. Inside a namespace whose only interface is ``lo`` it has
nothing else: its ports are on 127.0.0.1 and unreachable from any network. Making one needs
root (``ip netns``); without root the tests run Ray outside one, with token authentication, and
say so.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import uuid
import warnings
from contextlib import contextmanager


@contextmanager
def loopback_only():
    """Yields the command prefix that runs a program in a loopback-only namespace (``[]`` when
    one cannot be made), and removes the namespace afterwards."""
    ip = shutil.which("ip")
    if os.geteuid() != 0 or ip is None:
        if os.environ.get("CI"):
            raise RuntimeError("CI runs the Ray tests in a loopback-only namespace: it needs root and iproute2")
        warnings.warn("not root: Ray runs outside a loopback-only network namespace", stacklevel=2)
        yield []
        return
    name = f"vgrasp-{uuid.uuid4().hex[:8]}"
    subprocess.run([ip, "netns", "add", name], check=True)
    try:
        subprocess.run([ip, "netns", "exec", name, ip, "link", "set", "lo", "up"], check=True)
        yield [ip, "netns", "exec", name]
    finally:
        subprocess.run([ip, "netns", "delete", name], check=False)
