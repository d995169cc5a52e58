#!/usr/bin/python3
"""Data-parallel training throughput (issue #20): one process x 2 threads against 2 ranks x 1
thread (torchrun, Gloo over loopback) on the same config, data and global batch, the 2 ranks
with the gradient all-reduce overlapping the backward pass (the default) and after it
(--allreduce after).

Each configuration trains --steps steps from scratch into a fresh folder; its throughput is the
last train_log.jsonl line's samples_per_s (hands per second over the session, after start-up and
model construction) and, for 2 ranks, allreduce_s_per_step (the gradient all-reduce the
backward pass did not hide). Runs are
interleaved (a, b, a, b, ...) so that the shared machine's drift hits both; medians and their
ratio are printed as a Markdown table and written as JSON.

    bench/train_scaling.py --data build/bundled/data [--steps 40] [--repeats 3] [--bucket-mb MB]
                           [--out FILE]

Python standard library only; torchrun is Debian's python3-torch (scripts/setup installs it).
"""
import argparse
import json
import os
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def last_step(log):
    line = None
    with open(log) as f:
        for ln in f:
            j = json.loads(ln)
            if j.get("event") == "step":
                line = j
    if line is None:
        raise SystemExit(f"{log}: no step lines")
    return line


def run(kind, args, out):
    base = [args.cli, "train", "--data", args.data, "--out", out, "--steps", str(args.steps)]
    if args.config:
        base += ["--config", args.config]
    env = dict(os.environ)
    if kind == "1x2":
        env["HGF_THREADS"] = "2"
        cmd = base
    else:
        env["HGF_THREADS"] = "1"
        cmd = ["/usr/bin/python3", "-m", "torch.distributed.run", "--no_python",
               # Debian's torchrun (1.13 on Python 3.11) cannot parse the default 0 here
               "--redirects", "2", "--tee", "2", "--nnodes", "1",
               "--nproc_per_node", "2", "--master_addr", "127.0.0.1",
               "--master_port", str(free_port())] + base
        if kind == "2x1-after":
            cmd += ["--allreduce", "after"]
        if args.bucket_mb:
            cmd += ["--bucket-mb", str(args.bucket_mb)]
    t0 = time.monotonic()
    p = subprocess.run(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if p.returncode != 0:
        raise SystemExit(f"{kind} failed ({p.returncode}):\n{p.stdout[-4000:]}")
    j = last_step(os.path.join(out, "train_log.jsonl"))
    return {"samples_per_s": j["samples_per_s"], "wall_s": time.monotonic() - t0,
            "allreduce_ms_per_step": 1000 * j.get("allreduce_s_per_step", 0.0)}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cli", default="build/src/hograspflow")
    ap.add_argument("--data", required=True)
    ap.add_argument("--config", default="", help="training config (default: the built-in one)")
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--bucket-mb", type=float, default=0,
                    help="the ranks' gradient bucket size (default: the trainer's)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default="", help="write the results as JSON here")
    args = ap.parse_args()
    if args.steps < 2 or args.repeats < 1:
        raise SystemExit("--steps must be >= 2 and --repeats >= 1")
    tmp = tempfile.mkdtemp(prefix="hgf_train_scaling_")
    layouts = (("1x2", "1 process x 2 threads"),
               ("2x1", "2 ranks x 1 thread, all-reduce overlapped"),
               ("2x1-after", "2 ranks x 1 thread, all-reduce after backward"))
    res = {k: [] for k, _ in layouts}
    try:
        for r in range(args.repeats):
            for kind in res:
                out = os.path.join(tmp, f"{kind}_{r}")
                res[kind].append(run(kind, args, out))
                print(f"[{r + 1}/{args.repeats}] {kind}: {res[kind][-1]}", file=sys.stderr)
                shutil.rmtree(out, ignore_errors=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    med = {k: {m: statistics.median(x[m] for x in v) for m in v[0]} for k, v in res.items()}
    # steps/s from the global batch: the config's, else the trainer's default (32)
    cfg = json.load(open(args.config)) if args.config else {}
    batch = cfg.get("batch", 32)
    print("| layout | hands/s | steps/s | all-reduce ms/step |\n| --- | --- | --- | --- |")
    for k, label in layouts:
        m = med[k]
        ar = f"{m['allreduce_ms_per_step']:.1f}" if k != "1x2" else "-"
        print(f"| {label} | {m['samples_per_s']:.1f} | {m['samples_per_s'] / batch:.2f} | {ar} |")
    ratio = med["2x1"]["samples_per_s"] / med["1x2"]["samples_per_s"]
    overlap = med["2x1"]["samples_per_s"] / med["2x1-after"]["samples_per_s"]
    print(f"\n2 ranks / 1 process: {ratio:.2f}x; overlapped / after: {overlap:.2f}x "
          f"(medians of {args.repeats}, {args.steps} steps)")
    if args.out:
        doc = {"steps": args.steps, "repeats": args.repeats, "batch": batch,
               "bucket_mb": args.bucket_mb or None, "runs": res,
               "median": med, "ratio_2x1_over_1x2": ratio,
               "ratio_overlap_over_after": overlap}
        tmp_out = args.out + ".tmp"
        with open(tmp_out, "w") as f:
            json.dump(doc, f, indent=2)
        os.replace(tmp_out, args.out)


if __name__ == "__main__":
    main()
