"""A UDP impairment relay: loss, one-way delay, jitter, duplication and reordering, seeded.

    python -m testkit.impair --listen 127.0.0.1:14541 --forward 127.0.0.1:14540 \\
        --loss 20 --delay 20 --jitter 2 --dup 1 --reorder 1 --seed 1

Topology. The relay binds `--listen`. Every datagram that arrives there from a *client* (any address) is
sent on to `--forward` from a socket of its own for that client (a small NAT table, at most `max_clients`
clients, least recently heard dropped first), and every datagram the forward side sends back to that socket
is returned to the client's address. So a sender that talks first (sim_vehicle `udpout:` to the relay) and a
listener (quadlink `udpin:`) can be put on either side without either knowing. Both directions are impaired,
each with its own settings (`up` = client -> forward, `down` = forward -> client; the CLI uses the same
settings for both unless --down-* is given).

Per datagram, in this order, each direction with its own `random.Random` seeded from (seed, direction), so a
run is reproducible given the same sequence of datagrams in that direction:
- loss:      dropped with probability loss_pct / 100 (independent, Bernoulli);
- delay:     held for delay_ms + U(-jitter_ms, +jitter_ms), never below 0 (jitter may reorder packets, as
             netem does);
- duplicate: with probability dup_pct / 100 a second copy is sent right after the first;
- reorder:   with probability reorder_pct / 100 the datagram is held back until the next datagram of that
             direction has been released and goes right after it (a guaranteed swap of neighbours); if no
             next datagram comes within `reorder_hold_ms` it is released alone (not counted as reordered).

Counters (`Relay.stats()`, also printed by the CLI as one JSON line at exit and every --stats-every s):
received, dropped, duplicated, reordered, sent, send_errors, queued_max, discarded_at_stop, per direction.
Stop with `Relay.stop()` (or SIGINT/SIGTERM for the CLI): the thread ends, sockets close, datagrams still
queued are discarded and counted.
"""
from __future__ import annotations

import argparse
import heapq
import itertools
import json
import math
import random
import select
import signal
import socket
import sys
import threading
import time
from dataclasses import asdict, dataclass, field

UP, DOWN = "up", "down"


@dataclass
class Impairment:
    """Settings of one direction. Percentages in 0..100, times in milliseconds."""

    loss_pct: float = 0.0
    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    dup_pct: float = 0.0
    reorder_pct: float = 0.0
    reorder_hold_ms: float = 50.0

    def __post_init__(self):
        for name in ("loss_pct", "dup_pct", "reorder_pct"):
            v = float(getattr(self, name))
            if not 0.0 <= v <= 100.0:
                raise ValueError(f"{name} must be in 0..100, got {v}")
            setattr(self, name, v)
        for name in ("delay_ms", "jitter_ms", "reorder_hold_ms"):
            v = float(getattr(self, name))
            if not 0.0 <= v <= 60_000.0:
                raise ValueError(f"{name} must be in 0..60000 ms, got {v}")
            setattr(self, name, v)


@dataclass
class DirectionStats:
    received: int = 0
    dropped: int = 0
    duplicated: int = 0
    reordered: int = 0
    sent: int = 0
    send_errors: int = 0
    queued_max: int = 0
    discarded_at_stop: int = 0


@dataclass
class _Direction:
    name: str
    imp: Impairment
    rng: random.Random
    stats: DirectionStats = field(default_factory=DirectionStats)
    held: list = field(default_factory=list)     # [release_deadline, sock, data, addr] waiting for a successor


def parse_hostport(text: str) -> tuple:
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ValueError(f"expected HOST:PORT, got {text!r}")
    return (host or "127.0.0.1", int(port))


class Relay:
    """The relay. `Relay(forward=("127.0.0.1", 14540), loss_pct=20, delay_ms=20).start()`;
    `listen_address` is the bound (host, port) (pass port 0 to let the OS choose); `stop()` ends it.
    Impairment keywords apply to both directions; `up=`/`down=` (Impairment) override per direction."""

    def __init__(self, forward, listen=("127.0.0.1", 0), *, seed: int = 0, up: Impairment | None = None,
                 down: Impairment | None = None, max_clients: int = 8, rcvbuf_bytes: int = 1 << 22,
                 frame_filter=None, **kw):
        both = Impairment(**kw)
        # frame_filter(direction, datagram) -> datagram or None: a test's scalpel after the random draws (drop
        # or rewrite chosen messages, e.g. every COMMAND_ACK of one command); None = dropped, counted as such
        self.frame_filter = frame_filter
        self.forward = (socket.gethostbyname(forward[0]), int(forward[1]))
        self.seed = int(seed)
        self._dirs = {
            UP: _Direction(UP, up or both, random.Random(f"{self.seed}/up")),
            DOWN: _Direction(DOWN, down or both, random.Random(f"{self.seed}/down")),
        }
        self.max_clients = max_clients
        self._rcvbuf = rcvbuf_bytes
        self._listen = self._udp(listen[0], int(listen[1]))
        self.listen_address = self._listen.getsockname()
        self._up_host = "127.0.0.1" if self.forward[0].startswith("127.") else "0.0.0.0"
        self._by_client: dict = {}      # client addr -> upstream socket
        self._client_of: dict = {}      # upstream socket -> client addr
        self._heard: dict = {}          # client addr -> last monotonic time
        self._heap: list = []           # (release_time, seq, direction, sock, data, addr)
        self._seq = itertools.count()
        self._lock = threading.Lock()
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None

    # ------------------------------------------------------------------ public
    def start(self) -> "Relay":
        self._thread = threading.Thread(target=self._run, name="impair-relay", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 5.0) -> dict:
        """Stop the thread, close every socket, return the final stats."""
        self._stop.set()
        try:
            self._wake_w.send(b"x")
        except OSError:
            pass
        if self._thread is not None:
            self._thread.join(timeout_s)
        with self._lock:
            for item in self._heap:
                self._dirs[item[2]].stats.discarded_at_stop += 1
            self._heap.clear()
            for d in self._dirs.values():
                d.stats.discarded_at_stop += len(d.held)
                d.held.clear()
        for s in [self._listen, self._wake_r, self._wake_w, *self._client_of]:
            try:
                s.close()
            except OSError:
                pass
        return self.stats()

    def set_impairment(self, direction: str | None = None, **kw) -> None:
        """Change settings while running (direction UP, DOWN or None for both)."""
        with self._lock:
            for name in ([direction] if direction else [UP, DOWN]):
                d = self._dirs[name]
                d.imp = Impairment(**{**asdict(d.imp), **kw})

    def stats(self) -> dict:
        with self._lock:
            out = {name: asdict(d.stats) for name, d in self._dirs.items()}
            out["clients"] = len(self._by_client)
            return out

    @property
    def impairments(self) -> dict:
        return {name: asdict(d.imp) for name, d in self._dirs.items()}

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    # ------------------------------------------------------------------ internals
    def _udp(self, host: str, port: int) -> socket.socket:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, self._rcvbuf)
        except OSError:
            pass
        s.bind((host, port))
        s.setblocking(False)
        return s

    def _upstream_for(self, client) -> socket.socket:
        s = self._by_client.get(client)
        if s is None:
            if len(self._by_client) >= self.max_clients:
                oldest = min(self._heard, key=self._heard.get)
                old = self._by_client.pop(oldest)
                self._heard.pop(oldest, None)
                self._client_of.pop(old, None)
                old.close()
            s = self._udp(self._up_host, 0)
            self._by_client[client] = s
            self._client_of[s] = client
        self._heard[client] = time.monotonic()
        return s

    def _admit(self, d: _Direction, sock, data: bytes, addr, now: float) -> None:
        """Decide the fate of one datagram of direction d (called with the lock held)."""
        imp, rng, st = d.imp, d.rng, d.stats
        st.received += 1
        # Draw every random number for every datagram, so changing one setting does not shift the others.
        r_loss, r_jit, r_dup, r_reo = rng.random(), rng.random(), rng.random(), rng.random()
        if r_loss * 100.0 < imp.loss_pct:
            st.dropped += 1
            return
        if self.frame_filter is not None:
            data = self.frame_filter(d.name, data)
            if not data:
                st.dropped += 1
                return
        delay = max(0.0, imp.delay_ms + (2.0 * r_jit - 1.0) * imp.jitter_ms) / 1000.0
        release = now + delay
        copies = 2 if r_dup * 100.0 < imp.dup_pct else 1
        if copies == 2:
            st.duplicated += 1
        if d.held:
            # this datagram overtakes the held ones: they go right after it
            for h in d.held:
                _deadline, hsock, hdata, haddr, hcopies = h
                for _ in range(hcopies):
                    heapq.heappush(self._heap, (release, next(self._seq) + (1 << 40), d.name, hsock, hdata, haddr))
                st.reordered += 1
            d.held.clear()
            # the overtaking datagram must be ahead of them in the heap: give it a smaller sequence number
            for _ in range(copies):
                heapq.heappush(self._heap, (release, next(self._seq), d.name, sock, data, addr))
            return
        if r_reo * 100.0 < imp.reorder_pct:
            d.held.append([release + imp.reorder_hold_ms / 1000.0, sock, data, addr, copies])
            return
        for _ in range(copies):
            heapq.heappush(self._heap, (release, next(self._seq), d.name, sock, data, addr))

    def _release_due(self, now: float) -> None:
        with self._lock:
            for d in self._dirs.values():
                keep = []
                for h in d.held:
                    if h[0] <= now:       # no successor came: release alone
                        for _ in range(h[4]):
                            heapq.heappush(self._heap, (h[0], next(self._seq), d.name, h[1], h[2], h[3]))
                    else:
                        keep.append(h)
                d.held = keep
            due = []
            while self._heap and self._heap[0][0] <= now:
                due.append(heapq.heappop(self._heap))
        for _t, _s, dname, sock, data, addr in due:
            st = self._dirs[dname].stats
            try:
                sock.sendto(data, addr)
                st.sent += 1
            except OSError:
                st.send_errors += 1

    def _next_deadline(self) -> float | None:
        with self._lock:
            times = [self._heap[0][0]] if self._heap else []
            for d in self._dirs.values():
                times.extend(h[0] for h in d.held)
        return min(times) if times else None

    def _drain(self, sock, direction: str) -> None:
        while True:
            try:
                data, addr = sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:         # ICMP port unreachable from an earlier send, or closed socket
                if sock.fileno() < 0:
                    return
                continue
            now = time.monotonic()
            with self._lock:
                if direction == UP:
                    up = self._upstream_for(addr)
                    self._admit(self._dirs[UP], up, data, self.forward, now)
                else:
                    client = self._client_of.get(sock)
                    if client is None:
                        continue
                    self._admit(self._dirs[DOWN], self._listen, data, client, now)
                qlen = len(self._heap)
                for d in self._dirs.values():
                    if qlen > d.stats.queued_max:
                        d.stats.queued_max = qlen

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                deadline = self._next_deadline()
                timeout = None if deadline is None else max(0.0, deadline - time.monotonic())
                socks = [self._listen, self._wake_r, *list(self._client_of)]
                r, _, _ = select.select(socks, (), (), timeout if timeout is None else min(timeout, 0.5))
                for s in r:
                    if s is self._wake_r:
                        try:
                            s.recv(64)
                        except OSError:
                            pass
                    elif s is self._listen:
                        self._drain(s, UP)
                    else:
                        self._drain(s, DOWN)
                self._release_due(time.monotonic())
        except BaseException as e:     # noqa: BLE001 - reported by the CLI / tests, never silent
            if not self._stop.is_set():
                self.error = e
                raise


# ---------------------------------------------------------------------- CLI
def _imp(args, prefix: str) -> Impairment:
    g = lambda n: getattr(args, prefix + n) if getattr(args, prefix + n) is not None else getattr(args, n)  # noqa: E731
    return Impairment(loss_pct=g("loss"), delay_ms=g("delay"), jitter_ms=g("jitter"), dup_pct=g("dup"),
                      reorder_pct=g("reorder"), reorder_hold_ms=args.reorder_hold)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m testkit.impair", description=__doc__.split("\n\n")[0])
    p.add_argument("--listen", required=True, help="HOST:PORT to bind (clients send here)")
    p.add_argument("--forward", required=True, help="HOST:PORT to forward to")
    p.add_argument("--loss", type=float, default=0.0, help="loss, percent (default 0)")
    p.add_argument("--delay", type=float, default=0.0, help="one-way delay, ms (default 0)")
    p.add_argument("--jitter", type=float, default=0.0, help="uniform +-jitter on the delay, ms (default 0)")
    p.add_argument("--dup", type=float, default=0.0, help="duplication, percent (default 0)")
    p.add_argument("--reorder", type=float, default=0.0, help="neighbour swaps, percent (default 0)")
    p.add_argument("--reorder-hold", type=float, default=50.0, help="max hold of a datagram to reorder, ms")
    for n in ("loss", "delay", "jitter", "dup", "reorder"):
        p.add_argument(f"--down-{n}", dest=f"down_{n}", type=float, default=None,
                       help=f"--{n} for the forward->client direction only")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--duration", type=float, default=None, help="stop after S seconds (default: run until signalled)")
    p.add_argument("--stats-every", type=float, default=None, help="print counters every S seconds")
    args = p.parse_args(argv)
    for n in ("loss", "delay", "jitter", "dup", "reorder"):
        setattr(args, "up_" + n, None)
    try:
        # NaN would never end (now >= nan is False), a negative time ends at once, 0 s stats would spin
        for name, v in (("--duration", args.duration), ("--stats-every", args.stats_every)):
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number of seconds > 0, got {v!r}")
        listen, forward = parse_hostport(args.listen), parse_hostport(args.forward)
        if forward[1] == 0:
            raise ValueError(f"--forward {args.forward!r}: port 0 is not an address to forward to")
        relay = Relay(forward, listen, seed=args.seed, up=_imp(args, "up_"), down=_imp(args, "down_"))
    except (ValueError, OSError) as e:
        print(f"impair: {e}", file=sys.stderr)
        return 2
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    relay.start()
    la = relay.listen_address
    print(f"impair: listening on {la[0]}:{la[1]}, forwarding to {forward[0]}:{forward[1]}, seed {args.seed}, "
          f"up {json.dumps(relay.impairments[UP])}, down {json.dumps(relay.impairments[DOWN])}", flush=True)
    t_end = None if args.duration is None else time.monotonic() + args.duration
    t_stats = None if args.stats_every is None else time.monotonic() + args.stats_every
    while not stop.is_set():
        now = time.monotonic()
        if t_end is not None and now >= t_end:
            break
        if relay.error is not None:
            break
        if t_stats is not None and now >= t_stats:
            print("impair: stats " + json.dumps(relay.stats()), flush=True)
            t_stats += args.stats_every
        stop.wait(0.1)
    final = relay.stop()
    print("impair: final " + json.dumps(final), flush=True)
    if relay.error is not None:
        print(f"impair: relay thread failed: {relay.error!r}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
