"""A TCP proxy that delays every byte by a fixed time in each direction.

The multi-host tests put it between a host's namespace and the router's: the kernel here has
no sch_netem, so `tc netem delay` is not available. Bytes keep their order; each chunk read is
written once its delay has passed. Runs until killed.

    python3 delay_proxy.py LISTEN_HOST:PORT TARGET_HOST:PORT DELAY_MS
"""

import socket
import sys
import threading
import time
from collections import deque


def pump(src, dst, delay_s):
    queue = deque()
    ready = threading.Condition()
    done = []

    def reader():
        while True:
            try:
                data = src.recv(65536)
            except OSError:
                data = b""
            with ready:
                queue.append((time.monotonic() + delay_s, data))
                ready.notify()
            if not data:
                return

    threading.Thread(target=reader, daemon=True).start()
    while True:
        with ready:
            while not queue:
                ready.wait()
            due, data = queue.popleft()
        wait = due - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        if not data:
            try:
                dst.shutdown(socket.SHUT_WR)
            except OSError:
                pass
            return
        try:
            dst.sendall(data)
        except OSError:
            return


def serve(listen, target, delay_s):
    host, port = listen.rsplit(":", 1)
    server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    server.bind((host, int(port)))
    server.listen(16)
    thost, tport = target.rsplit(":", 1)
    while True:
        client, _ = server.accept()
        upstream = socket.create_connection((thost, int(tport)))
        for s in (client, upstream):
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        threading.Thread(target=pump, args=(client, upstream, delay_s), daemon=True).start()
        threading.Thread(target=pump, args=(upstream, client, delay_s), daemon=True).start()


if __name__ == "__main__":
    serve(sys.argv[1], sys.argv[2], float(sys.argv[3]) / 1000.0)
