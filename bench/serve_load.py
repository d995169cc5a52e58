#!/usr/bin/env python3
"""Bounded load test of `hograspflow serve` on loopback (Python standard library only).

    bench/serve_load.py [--cli build/src/hograspflow] [--requests 200] [--concurrency 4]
                        [--workers 2] [--threads 1] [--options '{"top_k": 10}'] [--out F.json]

Starts the server on a free port with the bundled model, posts the bundled example frame
`--requests` times from `--concurrency` client threads, then stops the server with SIGTERM and
checks it exits 0. Reports p50 / p95 / max latency, throughput, failed requests, and the server's
resident memory (VmRSS) sampled every 0.2 s: after the first 10 % of the requests (warm) and at
the end, so a leak shows as growth. Not a test: its numbers depend on the machine and its load.
"""
import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tools"))
import client  # noqa: E402

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")


def rss_mib(pid):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cli", default=os.path.join(ROOT, "build/src/hograspflow"))
    p.add_argument("--requests", type=int, default=200)
    p.add_argument("--concurrency", type=int, default=4)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--queue", type=int, default=8)
    p.add_argument("--options", default='{"top_k": 10}')
    p.add_argument("--out", help="write the results JSON here")
    a = p.parse_args()

    frame = os.path.join(ROOT, "examples/synthetic-frame")
    files = {k: os.path.join(frame, f) for k, f in [("rgb", "rgb.png"), ("depth", "depth.png"),
                                                     ("intrinsics", "intrinsics.json"),
                                                     ("hands", "hands.json"),
                                                     ("extrinsics", "extrinsics.json")]}
    options = json.loads(a.options)
    with tempfile.TemporaryDirectory() as tmp:
        ready = os.path.join(tmp, "port")
        server = subprocess.Popen(
            [a.cli, "serve", "--port", "0", "--ready-file", ready, "--workers", str(a.workers),
             "--threads", str(a.threads), "--queue", str(a.queue)],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        for _ in range(3000):
            if os.path.exists(ready) or server.poll() is not None:
                break
            time.sleep(0.01)
        if not os.path.exists(ready):
            print("error: the server did not start", file=sys.stderr)
            return 1
        url = f"http://127.0.0.1:{int(open(ready).read())}"

        latencies, failures, lock = [], [], threading.Lock()
        rss, done = [], threading.Event()
        next_index = [0]

        def sampler():
            while not done.is_set():
                with lock:
                    n = len(latencies) + len(failures)
                rss.append((n, rss_mib(server.pid)))
                time.sleep(0.2)

        def worker():
            while True:
                with lock:
                    if next_index[0] >= a.requests:
                        return
                    next_index[0] += 1
                t0 = time.perf_counter()
                try:
                    client.infer(url, files, options)
                    ok, why = True, ""
                except (RuntimeError, OSError) as e:
                    ok, why = False, str(e)
                dt = time.perf_counter() - t0
                with lock:
                    (latencies.append(dt) if ok else failures.append(why))

        watcher = threading.Thread(target=sampler)
        watcher.start()
        t_start = time.perf_counter()
        threads = [threading.Thread(target=worker) for _ in range(a.concurrency)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        wall = time.perf_counter() - t_start
        done.set()
        watcher.join()
        rss.append((a.requests, rss_mib(server.pid)))  # after the last reply
        server.send_signal(signal.SIGTERM)
        exit_code = server.wait(timeout=60)

    lat = sorted(latencies)
    q = lambda f: lat[min(len(lat) - 1, int(f * len(lat)))] * 1000 if lat else float("nan")
    warm = [m for n, m in rss if n >= a.requests // 10] or [m for _, m in rss]
    result = {
        "requests": a.requests, "concurrency": a.concurrency, "workers": a.workers,
        "threads_per_worker": a.threads, "options": options,
        "ok": len(latencies), "failed": len(failures), "failures": failures[:5],
        "p50_ms": q(0.50), "p95_ms": q(0.95), "max_ms": lat[-1] * 1000 if lat else None,
        "mean_ms": statistics.mean(lat) * 1000 if lat else None,
        "throughput_rps": len(latencies) / wall, "wall_s": wall,
        "rss_mib_warm": warm[0] if warm else None, "rss_mib_end": warm[-1] if warm else None,
        "rss_mib_max": max(m for _, m in rss) if rss else None,
        # RSS after each tenth of the requests: a leak grows steadily, allocator warm-up levels.
        "rss_mib_by_tenth": [next((m for n, m in rss if n >= a.requests * k // 10), None)
                             for k in range(1, 11)],
        "server_exit_code": exit_code,
    }
    print(f"| requests | concurrency | workers x threads | ok | failed | p50 ms | p95 ms | max ms "
          f"| req/s | RSS warm -> end (max) MiB | exit |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    print(f"| {a.requests} | {a.concurrency} | {a.workers} x {a.threads} | {len(latencies)} | "
          f"{len(failures)} | {result['p50_ms']:.0f} | {result['p95_ms']:.0f} | "
          f"{result['max_ms']:.0f} | {result['throughput_rps']:.2f} | "
          f"{result['rss_mib_warm']:.0f} -> {result['rss_mib_end']:.0f} "
          f"({result['rss_mib_max']:.0f}) | {exit_code} |")
    if a.out:
        with open(a.out + ".tmp", "w") as f:
            json.dump(result, f, indent=1)
        os.replace(a.out + ".tmp", a.out)
    return 0 if not failures and exit_code == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
