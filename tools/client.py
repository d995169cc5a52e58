#!/usr/bin/env python3
"""Client of `hograspflow serve` (Python standard library only).

    tools/client.py --url http://127.0.0.1:8080 --rgb rgb.png --depth depth.png \
        --intrinsics intrinsics.json --hands hands.json [--extrinsics extrinsics.json] \
        [--options '{"grasps": 100, "top_k": 10, "seed": 1}'] [--token-file T] [--out grasps.json]

Posts one frame to POST /v1/infer as a multipart form (the fields of docs/deployment.md,
"Grasp server") and prints, per hand, the best grasps in the camera frame: position (metres),
approach axis and jaw width. The reply is the hograspflow.infer/1 document `hograspflow infer`
writes as grasps.json; --out saves it. Exit status 1 with the server's message on an error reply.

As a library: `infer(url, files, options=None, token=None) -> dict` where `files` maps form field
names (rgb, depth, intrinsics, hands, boxes, extrinsics) to paths.
"""
import argparse
import json
import os
import sys
import urllib.error
import urllib.request
import uuid


def multipart(fields):
    """fields: [(name, filename, bytes)] -> (body, content type)."""
    boundary = "hgf-" + uuid.uuid4().hex
    out = bytearray()
    for name, filename, data in fields:
        out += f"--{boundary}\r\n".encode()
        disposition = f'form-data; name="{name}"'
        if filename:
            disposition += f'; filename="{filename}"'
        out += f"Content-Disposition: {disposition}\r\n".encode()
        out += b"Content-Type: application/octet-stream\r\n\r\n"
        out += data + b"\r\n"
    out += f"--{boundary}--\r\n".encode()
    return bytes(out), f"multipart/form-data; boundary={boundary}"


def request(url, method="GET", body=None, content_type=None, token=None, timeout=300):
    """(status, headers, body bytes) of one request; HTTP error statuses are returned, not raised."""
    req = urllib.request.Request(url, data=body, method=method)
    if content_type:
        req.add_header("Content-Type", content_type)
    if token:
        req.add_header("Authorization", "Bearer " + token)
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            return r.status, dict(r.headers), r.read()
    except urllib.error.HTTPError as e:
        return e.code, dict(e.headers), e.read()


def infer(url, files, options=None, token=None, timeout=300):
    """The infer document for one frame; raises RuntimeError with the server's message."""
    fields = []
    for name, path in files.items():
        if path:
            with open(path, "rb") as f:
                fields.append((name, os.path.basename(path), f.read()))
    if options:
        fields.append(("options", "", json.dumps(options).encode()))
    body, ctype = multipart(fields)
    status, _, data = request(url.rstrip("/") + "/v1/infer", "POST", body, ctype, token, timeout)
    if status != 200:
        try:
            message = json.loads(data)["error"]
        except (ValueError, KeyError):
            message = data.decode(errors="replace")
        raise RuntimeError(f"HTTP {status}: {message}")
    return json.loads(data)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--url", default="http://127.0.0.1:8080")
    for name in ("rgb", "depth", "intrinsics", "hands", "boxes", "extrinsics"):
        p.add_argument("--" + name)
    p.add_argument("--options", help="JSON of per-request options (grasps, top_k, steps, seed, cfg, ...)")
    p.add_argument("--token-file")
    p.add_argument("--out", help="write the reply document here")
    p.add_argument("--show", type=int, default=5, help="grasps printed per hand")
    a = p.parse_args()
    token = open(a.token_file).read().strip() if a.token_file else None
    files = {k: getattr(a, k) for k in ("rgb", "depth", "intrinsics", "hands", "boxes", "extrinsics")}
    try:
        doc = infer(a.url, files, json.loads(a.options) if a.options else None, token)
    except (RuntimeError, OSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    if a.out:
        tmp = a.out + ".tmp"
        with open(tmp, "w") as f:
            json.dump(doc, f, indent=1)
        os.replace(tmp, a.out)
    for k, hand in enumerate(doc["hands"]):
        top = hand["taxonomy_top"][0]
        print(f"hand {k} ({'right' if hand['is_right'] else 'left'}): {top['name']} "
              f"(p {top['probability']:.2f}), {hand['kept']} of {hand['generated']} grasps kept")
        for g in hand["grasps"][: a.show]:
            T = g["T_cam_grasp"]
            pos = [T[i][3] for i in range(3)]
            approach = [T[i][2] for i in range(3)]
            print(f"  #{g['rank']}: score {g['score']:.3f}  p_cam [{pos[0]:+.3f} {pos[1]:+.3f} "
                  f"{pos[2]:+.3f}] m  approach [{approach[0]:+.2f} {approach[1]:+.2f} "
                  f"{approach[2]:+.2f}]  width {g['width'] * 1000:.1f} mm ({g['width_source']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
