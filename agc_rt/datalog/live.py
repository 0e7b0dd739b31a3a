"""The live view: a Foxglove WebSocket server (foxglove-sdk) fed by the log writer.

:class:`LiveView` lives beside the :class:`~agc_rt.datalog.logfile.LogFile` that writes the
MCAP parts, in the writer process (or the writer thread), never in the loop. Every message the
log gets is handed to it with the same bytes, the same topic, the same schema and the same
``log_time`` (Unix epoch), so a Foxglove layout opens the live stream and a recorded log alike;
``/agc/cycle`` is thinned to every ``log.live_decimate``-th cycle. foxglove-sdk queues each
client's messages and drops the oldest when a client is slow, so a slow viewer costs the writer
nothing more than the hand-off (~4 us a message, foxglove-sdk's Rust core).

There is no authentication in the Foxglove protocol: the server binds ``log.live_host``
(127.0.0.1 by default); binding another address exposes the mill's signals to that network.
"""

from __future__ import annotations

from typing import Any

from agc_rt.errors import AgcError


class LiveViewError(AgcError, OSError):
    """The live server cannot start (foxglove-sdk missing, port in use)."""


def _bind_failure(err: Exception, host: str, port: int) -> str:
    """The SDK's bind error in the words of the config keys (it names only the OS error)."""
    text = str(err)
    if "os error 98" in text:
        return f"port {port} on {host} is in use (another agc-run's live view?); set log.live_port"
    if "os error 99" in text:
        return f"{host} is not an address of this machine; set log.live_host"
    return text


class LiveView:
    """A Foxglove WebSocket server with the log's channels.

    :param cycle_topic: the topic thinned by ``decimate``.
    :raises LiveViewError:
    """

    def __init__(self, host: str, port: int, decimate: int, cycle_topic: str) -> None:
        try:
            import foxglove
        except ImportError as err:
            raise LiveViewError("log.live needs foxglove-sdk (pip install 'agc_rt[plant]')") from err
        self._foxglove = foxglove
        self.context = foxglove.Context()
        try:
            self.server = foxglove.start_server(name="agc_rt", host=host, port=port,
                                                context=self.context)
        except Exception as err:  # noqa: BLE001 - the SDK raises its own error types
            raise LiveViewError(f"log.live: cannot serve ws://{host}:{port}: "
                                f"{_bind_failure(err, host, port)}") from err
        self.host, self.decimate, self.cycle_topic = host, decimate, cycle_topic
        self.channels: dict[str, Any] = {}
        self.cycles = 0
        self.sent = 0

    @property
    def port(self) -> int:
        return int(self.server.port)

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def channel(self, topic: str, schema_name: str, schema: bytes) -> None:
        """Advertise ``topic`` (once; the log registers its channels again in every part)."""
        if topic not in self.channels:
            fg = self._foxglove
            self.channels[topic] = fg.Channel(
                topic, message_encoding="json", context=self.context,
                schema=fg.Schema(name=schema_name, encoding="jsonschema", data=schema))

    def message(self, topic: str, log_time: int, data: bytes) -> None:
        if topic == self.cycle_topic:
            self.cycles += 1
            if (self.cycles - 1) % self.decimate:
                return
        ch = self.channels.get(topic)
        if ch is not None:
            ch.log(data, log_time=log_time)
            self.sent += 1

    def close(self) -> None:
        try:
            self.server.stop()
        except Exception:  # noqa: BLE001 - closing on the way out
            pass
