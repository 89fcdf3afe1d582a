"""A point-to-point IPv4 link with a fixed delay and random loss, emulated in user space.

For kernels built without netem (``CONFIG_NET_SCH_NETEM``): two TUN devices, one per end of the
link, and this process between them. Each IP packet read from one device (an IP fragment is a
packet of its own, as on Ethernet, at the devices' MTU of 1500 bytes) is dropped with
probability ``loss``, or written to the other device ``delay`` seconds after it was read.

``python -m support.link_emulator NAME_A NAME_B --delay 0.005 --loss 0.01`` creates the two
devices in its own network namespace, prints ``ready`` on stdout and relays until SIGINT or
SIGTERM; it then prints its counts as one JSON line. A line ``loss P`` on stdin sets the loss
probability to P from then on (answered by the same line on stdout). Move the devices into their
namespaces (``ip link set NAME netns NS``) after ``ready``: a TUN device keeps its file
descriptor when it changes namespace, and it disappears when this process ends.
"""

import argparse
import collections
import errno
import fcntl
import json
import os
import random
import select
import signal
import struct
import sys
import time

TUNSETIFF = 0x400454ca
IFF_TUN = 0x0001
IFF_NO_PI = 0x1000
READ_SIZE = 65536


def open_tun(name):
    """A non-blocking file descriptor of a new TUN device ``name`` (IP packets, no header)."""
    fd = os.open('/dev/net/tun', os.O_RDWR | os.O_NONBLOCK)
    try:
        fcntl.ioctl(fd, TUNSETIFF, struct.pack('16sH', name.encode(), IFF_TUN | IFF_NO_PI))
    except OSError:
        os.close(fd)
        raise
    return fd


class Direction:
    """Packets on their way from one device to the other, and what became of them."""

    def __init__(self, name):
        self.name = name
        self.queue = collections.deque()  # (due time (monotonic s), packet)
        self.received = 0
        self.dropped = 0
        self.sent = 0
        self.overrun = 0       # packets the receiving device refused (its queue full)
        self.down = 0          # packets for a receiving device that was down
        self.late_max = 0.0    # s, the most a packet was written after it was due

    def counts(self):
        return {'received': self.received, 'dropped': self.dropped, 'sent': self.sent,
                'overrun': self.overrun, 'down': self.down,
                'late_max_ms': round(1e3 * self.late_max, 2)}


def read_command(control, loss):
    """The loss probability after the command line waiting on ``control`` (a file)."""
    line = control.readline()
    if not line:
        return loss, False  # the controlling process closed our stdin: no more commands
    words = line.split()
    if len(words) == 2 and words[0] == 'loss' and 0.0 <= float(words[1]) <= 1.0:
        loss = float(words[1])
        print(f'loss {loss:g}', flush=True)
    else:
        print(f'unknown command: {line.strip()}', file=sys.stderr, flush=True)
    return loss, True


def relay(fd_a, fd_b, delay, loss, rng, stopped, control=None):
    """Relay between the two devices until ``stopped()``, taking commands from ``control``
    (a file, or None); returns the two Directions."""
    ways = {fd_a: (Direction('a_to_b'), fd_b), fd_b: (Direction('b_to_a'), fd_a)}
    inputs = [fd_a, fd_b] + ([control] if control is not None else [])
    while not stopped():
        now = time.monotonic()
        due = [way.queue[0][0] for way, _ in ways.values() if way.queue]
        timeout = 0.05 if not due else max(0.0, min(due) - now)
        try:
            readable, _, _ = select.select(inputs, [], [], timeout)
        except InterruptedError:
            continue
        now = time.monotonic()
        if control is not None and control in readable:
            readable.remove(control)
            loss, open_ = read_command(control, loss)
            if not open_:
                inputs.remove(control)
        for fd in readable:
            way, _ = ways[fd]
            while True:  # drain the device: its queue is short next to an image's fragments
                try:
                    packet = os.read(fd, READ_SIZE)
                except BlockingIOError:
                    break
                way.received += 1
                if rng.random() < loss:
                    way.dropped += 1
                else:
                    way.queue.append((now + delay, packet))
        now = time.monotonic()
        for way, out in ways.values():
            while way.queue and way.queue[0][0] <= now:
                due_at, packet = way.queue.popleft()
                way.late_max = max(way.late_max, now - due_at)
                try:
                    os.write(out, packet)
                    way.sent += 1
                except BlockingIOError:
                    way.overrun += 1
                except OSError as e:
                    if e.errno != errno.EIO:
                        raise
                    way.down += 1  # the receiving device is not up (yet, or any more)
    return [way for way, _ in ways.values()]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('device_a')
    parser.add_argument('device_b')
    parser.add_argument('--delay', type=float, default=0.005, help='one-way delay (s)')
    parser.add_argument('--loss', type=float, default=0.01, help='loss probability per packet')
    parser.add_argument('--seed', type=int, default=0, help='seed of the loss draws')
    args = parser.parse_args(argv)
    if not (0.0 <= args.delay <= 1.0 and 0.0 <= args.loss <= 1.0):
        parser.error('--delay must lie in [0, 1] s and --loss in [0, 1]')
    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.append(True))
    fd_a = open_tun(args.device_a)
    fd_b = open_tun(args.device_b)
    print('ready', flush=True)
    ways = relay(fd_a, fd_b, args.delay, args.loss, random.Random(args.seed), lambda: stop,
                 control=sys.stdin)
    os.close(fd_a)
    os.close(fd_b)
    print(json.dumps({way.name: way.counts() for way in ways}), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
