#!/usr/bin/env python3
"""Checks an `hograspflow infer` output folder independently of the C++ code:
grasps.json against docs/schemas/infer.schema.json (jsonschema, Draft 7), widths within the
gripper's range, proper rigid transforms, T_base_grasp = T_base_cam T_cam_grasp and
T_cam_grasp = T_cam_wrist T_wrist_grasp (right hands), and the PLY / PNG files' structure.
Usage: validate_infer.py OUT_DIR SCHEMA [--min-grasps N]"""
import json
import sys

import jsonschema
import numpy as np


def fail(msg):
    print("invalid: " + msg)
    sys.exit(1)


def main():
    out, schema_path = sys.argv[1], sys.argv[2]
    min_grasps = int(sys.argv[4]) if len(sys.argv) > 4 and sys.argv[3] == "--min-grasps" else 1
    with open(schema_path) as f:
        schema = json.load(f)
    with open(out + "/grasps.json") as f:
        doc = json.load(f)
    jsonschema.Draft7Validator.check_schema(schema)
    errors = sorted(jsonschema.Draft7Validator(schema).iter_errors(doc), key=lambda e: list(e.path))
    if errors:
        fail("; ".join("/".join(map(str, e.path)) + ": " + e.message for e in errors[:5]))
    wmax = doc["gripper"]["max_opening"]
    T_base_cam = None if doc["T_base_cam"] is None else np.array(doc["T_base_cam"])
    total = 0
    for h, hand in enumerate(doc["hands"]):
        T_cw = np.array(hand["T_cam_wrist"])
        # Written since the hand's depth points stopped being obstacles (optional in /1).
        if "hand_points" in hand:
            if not hand["hand_points"] <= hand["scene_points"]:
                fail(f"hand {h}: hand_points {hand['hand_points']} > scene_points {hand['scene_points']}")
            if doc["ranking"].get("hand_clearance") == 0 and hand["hand_points"] != 0:
                fail(f"hand {h}: hand_clearance 0 but {hand['hand_points']} hand points removed")
        # The registration's parts compose to the wrist it reports: T_cam_wrist =
        # palm.T · rigid.T · Translate(shift · ray) · T_cam_wrist_input (each the identity where
        # not applied; docs/deployment.md).
        icp = hand["icp"]
        T_fix = np.eye(4)
        if icp["applied"]:
            T_fix[:3, 3] = icp["shift"] * np.array(icp["ray"])
        for stage in ("rigid", "palm"):
            if stage in icp:
                T_s = np.array(icp[stage]["T"])
                if not icp[stage]["applied"] and np.abs(T_s - np.eye(4)).max() > 0:
                    fail(f"hand {h}: icp.{stage} not applied but its T is not the identity")
                T_fix = T_s @ T_fix
        if np.abs(T_fix @ np.array(hand["T_cam_wrist_input"]) - T_cw).max() > 1e-9:
            fail(f"hand {h}: T_cam_wrist is not the ICP's stages applied to T_cam_wrist_input")
        if ("palm" in icp) and "rigid" not in icp:
            fail(f"hand {h}: icp.palm without icp.rigid")
        if len(hand["grasps"]) != hand["kept"]:
            fail(f"hand {h}: kept = {hand['kept']} but {len(hand['grasps'])} grasps listed")
        for k, g in enumerate(hand["grasps"]):
            where = f"hand {h} grasp {k}"
            if g["rank"] != k:
                fail(f"{where}: rank {g['rank']}")
            if not (0 < g["width"] <= wmax + 1e-12):
                fail(f"{where}: width {g['width']} outside (0, {wmax}]")
            # Three tiers (eval::ranked_order): feasible grasps clear of the predicted contacts,
            # feasible ones that hit them (contact_obstacles: demoted, not dropped; the field is
            # optional in /1), then the infeasible ones --keep-infeasible keeps; each tier best
            # score first.
            def tier(x):
                if x["colliding"] or x["too_wide"]:
                    return 2
                return 1 if x.get("contact_colliding", False) else 0
            if k:
                prev = hand["grasps"][k - 1]
                if tier(g) < tier(prev):
                    fail(f"{where}: tier {tier(g)} after tier {tier(prev)}")
                if tier(g) == tier(prev) and g["score"] > prev["score"] + 1e-12:
                    fail(f"{where}: scores not in decreasing order")
            if "contact_points" in g and g["contact_colliding"] and g["contact_points"] < 0:
                fail(f"{where}: contact_colliding without a contact count")
            T = np.array(g["T_cam_grasp"])
            R = T[:3, :3]
            if np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0.999:
                fail(f"{where}: T_cam_grasp is not a rigid transform")
            if np.abs(T[3] - [0, 0, 0, 1]).max() > 0:
                fail(f"{where}: last row of T_cam_grasp")
            if hand["is_right"]:
                W = T_cw @ np.array(g["T_wrist_grasp"])
                if np.abs(W - T).max() > 1e-6:
                    fail(f"{where}: T_cam_grasp != T_cam_wrist T_wrist_grasp")
            if T_base_cam is not None:
                if np.abs(T_base_cam @ T - np.array(g["T_base_grasp"])).max() > 1e-6:
                    fail(f"{where}: T_base_grasp != T_base_cam T_cam_grasp")
        total += len(hand["grasps"])
    if total < min_grasps:
        fail(f"{total} grasps kept, expected at least {min_grasps}")
    with open(out + "/overlay.png", "rb") as f:
        if f.read(8) != b"\x89PNG\r\n\x1a\n":
            fail("overlay.png is not a PNG")
    with open(out + "/scene.ply") as f:
        lines = f.read().splitlines()
    end = lines.index("end_header")
    nv = int(next(l for l in lines if l.startswith("element vertex")).split()[2])
    nf = int(next(l for l in lines if l.startswith("element face")).split()[2])
    body = lines[end + 1:]
    if len(body) != nv + nf:
        fail(f"scene.ply: {len(body)} body lines for {nv} vertices + {nf} faces")
    v = np.array([list(map(float, l.split()[:3])) for l in body[:nv]])
    f_idx = np.array([list(map(int, l.split()[1:])) for l in body[nv:]]) if nf else np.zeros((0, 3))
    if nf and (f_idx.min() < 0 or f_idx.max() >= nv):
        fail("scene.ply: face index out of range")
    if not np.isfinite(v).all():
        fail("scene.ply: non-finite vertex")
    print(f"valid: {len(doc['hands'])} hands, {total} grasps, widths within (0, {wmax}] m, "
          f"scene.ply {nv} vertices / {nf} faces")


if __name__ == "__main__":
    main()
