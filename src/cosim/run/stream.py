"""A live stream of a run: each communication point as one UDP datagram of flat JSON.

``{"timestamp": t, "<column>": value, ...}`` with every recorded column by its CSV name and
a non-finite value as ``null``: the form PlotJuggler's UDP JSON source reads, and any
dashboard can. Sending never blocks and never raises: a run without a listener goes on,
and the datagrams that could not be sent are counted in the sidecar (``stream``).
"""

from __future__ import annotations

import json
import math
import socket
from urllib.parse import urlsplit

import numpy as np

from cosim.base.errors import InputError
from cosim.run.observers import Observer
from cosim.run.system import System

MAX_DATAGRAM = 65507  # the largest UDP payload over IPv4
#: The longest a number is written (shortest round trip of a double, with its sign).
NUMBER_CHARACTERS = 24


def address(url: str) -> tuple[str, int]:
    """``udp://HOST:PORT`` as (host, port); anything else is an :class:`InputError`."""
    try:
        parts = urlsplit(url)
        port = parts.port
    except ValueError:
        port = None
        parts = None
    if parts is None or parts.scheme != "udp" or not parts.hostname or port is None:
        raise InputError(f"--stream {url!r}: give udp://HOST:PORT")
    if port == 0:
        raise InputError(f"--stream {url!r}: port 0 names no listener: give the port it listens on")
    return parts.hostname, port


def _plain(value: np.generic) -> int | float:
    """A typed buffer's value as JSON writes it: an int (a bool as 0/1) or a float."""
    item = value.item()
    return int(item) if isinstance(item, bool | int) else float(item)


class UdpStream(Observer):
    """Sends every communication point to ``url`` (``udp://HOST:PORT``)."""

    def __init__(self, url: str) -> None:
        self.url = url
        self.target = address(url)
        self.typed: list = []  # bound in start

    def start(self, system: System, n_steps: int) -> None:
        self.system, self.view, self.index = system, system.view, system.record_index
        self.keys = [json.dumps(h) for h in system.headers[1:]]
        #: the typed columns (after the Real ones): their buffer and index, read after
        #: the recorder read them (it runs first)
        self.typed = [(system.typed_views[key], i) for key, i in system.typed_record]
        widest = sum(len(k) + 2 + NUMBER_CHARACTERS for k in self.keys) + 40
        if widest > MAX_DATAGRAM:
            raise InputError(
                f"--stream: {len(self.keys)} recorded columns make datagrams of up to "
                f"{widest} bytes, more than UDP's {MAX_DATAGRAM}: record fewer columns"
            )
        try:
            info = socket.getaddrinfo(*self.target, type=socket.SOCK_DGRAM)[0]
        except OSError as exc:
            raise InputError(f"--stream {self.url}: {exc.strerror or exc}") from None
        self.socket = socket.socket(info[0], socket.SOCK_DGRAM)
        self.socket.setblocking(False)
        self.where = info[4]
        self.sent = self.failed = 0
        self.after_step(0, system.scenario.start_time)

    def after_step(self, k: int, t: float) -> None:
        row = np.take(self.view, self.index).tolist()
        if self.typed:  # integers exact, Booleans 0/1 (a C int in FMI 2.0), Float32 as float
            row += [_plain(view[i]) for view, i in self.typed]
        values = ",".join(
            f"{key}:{value!r}" if math.isfinite(value) else f"{key}:null"
            for key, value in zip(self.keys, row)
        )
        try:
            self.socket.sendto(f'{{"timestamp":{t!r},{values}}}'.encode(), self.where)
            self.sent += 1
        except OSError:  # no listener (ICMP refused), a full buffer: counted, never raised
            self.failed += 1

    def finish(self, complete: bool) -> None:
        if hasattr(self, "socket"):
            self.socket.close()
            self.system.metadata["stream"] = {
                "url": self.url,
                "sent": self.sent,
                "failed": self.failed,
            }
