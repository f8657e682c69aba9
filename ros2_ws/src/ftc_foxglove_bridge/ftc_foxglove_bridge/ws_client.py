"""A minimal client of the Foxglove WebSocket protocol, without rclpy: the client of the bridge's
graph test and of the benchmark (Foxglove itself is the bridge's real client).

`FoxgloveClient(url)` connects with the subprotocol of foxglove-sdk's server (SUBPROTOCOL), reads
what the server sends on a thread of its own, and offers:

- `channels` (topic -> the advertised channel: id, encoding, schemaName, schemaEncoding, schema)
  and `services` (name -> the advertised service: id, type, request and response schemas), with
  `wait_for_channels(topics, timeout)`;
- `subscribe(topic)`: a list that receives every message of the channel from then on, as
  (log_time ns, payload bytes);
- `call(service, payload, timeout)`: the response payload of a service call (the payload in the
  service's request encoding); ServiceCallError with the server's message on a failure.

Frames (little-endian): JSON text for serverInfo, advertise, advertiseServices,
serviceCallFailure and the client's subscribe; binary for message data (opcode 1: u32
subscription id, u64 log time, payload), the client's service call request (opcode 2: u32 service
id, u32 call id, u32 encoding length, encoding, payload) and the server's response (opcode 3, the
same layout).
"""
import itertools
import json
import struct
import threading
import time

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

SUBPROTOCOL = 'foxglove.sdk.v1'    # foxglove-sdk 0.30's name of the Foxglove WebSocket protocol
MESSAGE_DATA = 0x01
SERVICE_CALL_REQUEST = 0x02
SERVICE_CALL_RESPONSE = 0x03
_HEADER = struct.Struct('<BII')    # opcode, service id, call id (then encoding length)
_MESSAGE = struct.Struct('<BIQ')   # opcode, subscription id, log time


class ServiceCallError(Exception):
    """The server answered a service call with a failure; the message is the server's."""


class FoxgloveClient:
    """One connection to a Foxglove WebSocket server (use as a context manager)."""

    def __init__(self, url, open_timeout=10.0):
        # legacy=True: the connection itself, closed by close() (websockets 17)
        self._ws = connect(url, subprotocols=[SUBPROTOCOL], open_timeout=open_timeout,
                           max_size=None, legacy=True)
        self.server_info = None
        self.channels = {}
        self.services = {}
        self._cond = threading.Condition()
        self._received = {}       # subscription id -> list of (log_time, payload)
        self._replies = {}        # call id -> ('ok', payload) or ('failed', message)
        self._ids = itertools.count(1)
        self.closed = False
        self._reader = threading.Thread(target=self._read, name='foxglove-client', daemon=True)
        self._reader.start()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        self._ws.close()
        self._reader.join(5.0)

    # -- receiving ---------------------------------------------------------------------------
    def _read(self):
        try:
            for frame in self._ws:
                if isinstance(frame, str):
                    self._on_text(json.loads(frame))
                else:
                    self._on_binary(frame)
        except ConnectionClosed:
            pass
        finally:
            with self._cond:
                self.closed = True
                self._cond.notify_all()

    def _on_text(self, message):
        op = message.get('op')
        with self._cond:
            if op == 'serverInfo':
                self.server_info = message
            elif op == 'advertise':
                self.channels.update({c['topic']: c for c in message['channels']})
            elif op == 'advertiseServices':
                self.services.update({s['name']: s for s in message['services']})
            elif op == 'serviceCallFailure':
                self._replies[message['callId']] = ('failed', message['message'])
            self._cond.notify_all()

    def _on_binary(self, frame):
        opcode = frame[0]
        if opcode == MESSAGE_DATA:
            _op, subscription, log_time = _MESSAGE.unpack_from(frame)
            with self._cond:
                target = self._received.get(subscription)
                if target is not None:
                    target.append((log_time, bytes(frame[_MESSAGE.size:])))
        elif opcode == SERVICE_CALL_RESPONSE:
            _op, _service, call, length = struct.unpack_from('<BIII', frame)
            payload = bytes(frame[_HEADER.size + 4 + length:])
            with self._cond:
                self._replies[call] = ('ok', payload)
                self._cond.notify_all()

    def _wait(self, predicate, timeout, what):
        with self._cond:
            if not self._cond.wait_for(lambda: predicate() or self.closed, timeout):
                raise TimeoutError(f'waited {timeout} s for {what}')
            if not predicate():
                raise ConnectionError(f'the server closed the connection while waiting for '
                                      f'{what}')

    # -- requests ----------------------------------------------------------------------------
    def wait_for_channels(self, topics, timeout=10.0):
        """Until every topic of `topics` is advertised; returns {topic: channel}."""
        topics = list(topics)
        self._wait(lambda: all(t in self.channels for t in topics), timeout,
                   f'channels {topics} (advertised: {sorted(self.channels)})')
        with self._cond:
            return {t: self.channels[t] for t in topics}

    def subscribe(self, topic, timeout=10.0):
        """A list receiving (log_time ns, payload) of every message of `topic` from now on."""
        channel = self.wait_for_channels([topic], timeout)[topic]
        subscription = next(self._ids)
        received = []
        with self._cond:
            self._received[subscription] = received
        self._ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
            {'id': subscription, 'channelId': channel['id']}]}))
        return received

    def call(self, service, payload, timeout=10.0):
        """The response payload of one call of `service` (payload in its request encoding)."""
        self._wait(lambda: service in self.services, timeout, f'service {service}')
        advertised = self.services[service]
        encoding = advertised['request']['encoding'].encode()
        call = next(self._ids)
        self._ws.send(struct.pack('<BIII', SERVICE_CALL_REQUEST, advertised['id'], call,
                                  len(encoding)) + encoding + bytes(payload))
        started = time.monotonic()
        self._wait(lambda: call in self._replies, timeout, f'the reply of {service}')
        with self._cond:
            kind, value = self._replies.pop(call)
        if kind == 'failed':
            raise ServiceCallError(f'{service} failed after {time.monotonic() - started:.3f} s: '
                                   f'{value}')
        return value
