#!/usr/bin/env python3
"""Seed corpora for the fuzz targets: small valid files of every format plus typical broken ones
(truncated, wrong dtype or shape, NaN, wrong units, foreign files). Deterministic.
Usage: make_corpus.py OUT_DIR   (writes OUT_DIR/<target>/<name>)"""
import io
import json
import os
import struct
import sys
import zipfile
import zlib

import numpy as np


def put(root, target, name, data):
    d = os.path.join(root, target)
    os.makedirs(d, exist_ok=True)
    if isinstance(data, str):
        data = data.encode()
    with open(os.path.join(d, name), "wb") as f:
        f.write(data)


def npy_bytes(a):
    b = io.BytesIO()
    np.save(b, a, allow_pickle=False)
    return b.getvalue()


def npz_bytes(arrays, compress):
    b = io.BytesIO()
    (np.savez_compressed if compress else np.savez)(b, **arrays)
    return b.getvalue()


def safetensors_bytes(tensors, metadata=None):
    header, blobs, off = {}, [], 0
    for name, a in tensors.items():
        raw = a.tobytes()
        header[name] = {"dtype": {"float32": "F32", "float64": "F64", "int64": "I64"}[str(a.dtype)],
                        "shape": list(a.shape), "data_offsets": [off, off + len(raw)]}
        blobs.append(raw)
        off += len(raw)
    if metadata:
        header["__metadata__"] = metadata
    h = json.dumps(header).encode()
    h += b" " * (-len(h) % 8)
    return struct.pack("<Q", len(h)) + h + b"".join(blobs)


def png16(w, h, values):
    raw = b"".join(b"\x00" + b"".join(struct.pack(">H", v) for v in values[y * w:(y + 1) * w])
                   for y in range(h))
    def chunk(t, d):
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 16, 0, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


def png8(w, h):
    raw = b"".join(b"\x00" + bytes((x * 40 + y * 7) % 256 for x in range(w * 3)) for y in range(h))
    def chunk(t, d):
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


def rot(a):
    c, s = np.cos(a), np.sin(a)
    return [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]


def main(root):
    rng = np.random.default_rng(0)
    # npy: every dtype family, both orders, versions, and broken headers.
    for name, a in {"f8": rng.normal(size=(3, 4)), "f4": rng.normal(size=5).astype("<f4"),
                    "i4_be": np.arange(6, dtype=">i4").reshape(2, 3), "u1": np.arange(4, dtype="u1"),
                    "b1": np.array([True, False]), "scalar": np.array(2.5),
                    "empty": np.zeros((0, 3))}.items():
        put(root, "npy", name + ".npy", npy_bytes(a))
    good = npy_bytes(rng.normal(size=(2, 2)))
    put(root, "npy", "truncated.npy", good[:-5])
    put(root, "npy", "bad_magic.npy", b"\x93NUMPZ" + good[6:])
    put(root, "npy", "object.npy", good.replace(b"'<f8'", b"'|O' "))
    put(root, "npy", "fortran.npy", good.replace(b"False", b"True "))
    put(root, "npy", "huge_shape.npy", good.replace(b"(2, 2)", b"(2**62,)"[:6]))
    # npz: the MANO field set (small), stored and deflated, plus a broken archive.
    mano = {"v_template": rng.normal(size=(778, 3)) * 0.05, "f": rng.integers(0, 778, (20, 3)),
            "J_regressor": np.full((16, 778), 1 / 778), "kintree_table": np.array(
                [[-1] + [0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14], list(range(16))]),
            "weights": np.full((778, 16), 1 / 16), "posedirs": np.zeros((778, 3, 135)),
            "shapedirs": np.zeros((778, 3, 10)), "hands_components": np.eye(45),
            "hands_mean": np.zeros(45)}
    mano["kintree_table"][0][0] = 2 ** 32 - 1
    for target in ("npz", "mano_fields"):
        put(root, target, "mano_stored.npz", npz_bytes(mano, False))
        put(root, target, "mano_deflated.npz", npz_bytes(mano, True))
        short = dict(mano)
        short["shapedirs"] = np.zeros((778, 3, 9))
        put(root, target, "mano_short_betas.npz", npz_bytes(short, False))
        nan = dict(mano)
        nan["v_template"] = mano["v_template"].copy()
        nan["v_template"][3, 1] = np.nan
        put(root, target, "mano_nan.npz", npz_bytes(nan, False))
        put(root, target, "truncated.npz", npz_bytes(mano, True)[:200])
    put(root, "npz", "not_zip.npz", b"PK\x05\x06" + b"\x00" * 18)
    # safetensors.
    st = {"a.weight": rng.normal(size=(2, 3)).astype("float32"), "b": np.arange(4, dtype="int64")}
    put(root, "safetensors", "ok.safetensors", safetensors_bytes(st, {"crc32": "0"}))
    put(root, "safetensors", "empty.safetensors", safetensors_bytes({}))
    good = safetensors_bytes(st)
    put(root, "safetensors", "truncated.safetensors", good[:-3])
    put(root, "safetensors", "huge_header.safetensors", struct.pack("<Q", 2 ** 60) + good[8:])
    put(root, "safetensors", "overlap.safetensors",
        good.replace(b'"data_offsets": [24, 56]', b'"data_offsets": [0, 32]  '))
    # HOGraspNet frame JSON (UTF-8 with BOM, as upstream).
    frame = {"actor": {"id": "S1", "sex": "F", "age": 25, "height": 170, "handsize": 18},
             "images": {"width": 640, "height": 480, "file_name": ["mas_1.jpg"], "frame_num": 1},
             "object": {"id": 3, "name": "banana"},
             "calibration": {"error": 0.1, "intrinsic": [[600, 0, 320], [0, 600, 240], [0, 0, 1]],
                             "extrinsic": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 500]]},
             "annotations": [{"class_id": 2, "class_name": "Small Diameter",
                              "data": [[0.0, 0.0, 0.0]] * 21}],
             "Mesh": [{"class_id": 2, "class_name": "Small Diameter", "object_name": "banana",
                       "object_file": "03_banana.obj", "object_mat": np.eye(4).tolist(),
                       "mano_side": "right", "mano_trans": [[0.1, 0.2, 0.3]],
                       "mano_pose": [[0.0] * 45], "mano_betas": [[0.0] * 10]}],
             "hand": {"mano_scale": 1.0, "mano_xyz_root": [[0.0, 0.0, 500.0]],
                      "3D_pose_per_cam": [[0.0, 0.0, 0.0]] * 21,
                      "projected_2D_pose_per_cam": [[320.0, 240.0]] * 21}}
    put(root, "hograspnet_frame", "ok.json", "\ufeff" + json.dumps(frame))
    bad = json.loads(json.dumps(frame))
    bad["Mesh"][0]["mano_pose"] = [[0.0] * 44]
    put(root, "hograspnet_frame", "short_pose.json", json.dumps(bad))
    bad = json.loads(json.dumps(frame))
    bad["annotations"][0]["class_id"] = 34
    put(root, "hograspnet_frame", "class_34.json", json.dumps(bad))
    put(root, "hograspnet_frame", "truncated.json", json.dumps(frame)[:300])
    # infer JSON: selector byte 0 hands, 1 boxes, 2 intrinsics, 3 extrinsics.
    hand = {"is_right": True, "box": [100, 120, 220, 260], "score": 0.9,
            "global_orient": [rot(0.3)], "hand_pose": [rot(0.1)] * 15,
            "betas": [0.1] * 10, "cam_t": [0.02, -0.01, 0.55]}
    put(root, "infer_json", "hands.json", b"\x00" + json.dumps(
        {"image_size": [640, 480], "focal_length": 12500.0, "hands": [hand]}).encode())
    aa = dict(hand, global_orient=[0.1, 0.2, 0.3], hand_pose=[0.05] * 45)
    put(root, "infer_json", "hands_axis_angle.json", b"\x00" + json.dumps({"hands": [aa]}).encode())
    for name, change in {"nan": {"cam_t": [0.0, 0.0, float("nan")]}, "mm": {"cam_t": [20, 10, 550]},
                         "degrees": {"global_orient": [30.0, 0.0, 0.0]},
                         "shape": {"hand_pose": [rot(0.1)] * 14},
                         "not_rotation": {"global_orient": [[1, 0, 0], [0, 2, 0], [0, 0, 1]]}}.items():
        put(root, "infer_json", "hands_" + name + ".json",
            b"\x00" + json.dumps({"hands": [dict(hand, **change)]}).encode())
    put(root, "infer_json", "boxes.json", b"\x01" + json.dumps(
        {"hands": [{"is_right": False, "box": [1, 2, 30, 40]}]}).encode())
    put(root, "infer_json", "intrinsics.json", b"\x02" + json.dumps(
        {"fx": 600, "fy": 600, "cx": 320, "cy": 240, "width": 640, "height": 480}).encode())
    put(root, "infer_json", "intrinsics_outside.json", b"\x02" + json.dumps(
        {"fx": 600, "fy": 600, "cx": 900, "cy": 240, "width": 640, "height": 480}).encode())
    put(root, "infer_json", "extrinsics.json", b"\x03" + json.dumps(
        {"T_base_cam": [[0, -1, 0, 0.45], [-1, 0, 0, 0], [0, 0, -1, 0.7], [0, 0, 0, 1]]}).encode())
    put(root, "infer_json", "extrinsics_scaled.json", b"\x03" + json.dumps(
        {"T_base_cam": [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}).encode())
    # Gripper JSON.
    gripper = {"name": "g", "max_opening": 0.085,
               "finger": {"thickness": 0.008, "width": 0.022, "length": 0.045, "tip_depth": 0.012},
               "palm": {"size": [0.11, 0.06, 0.05]}, "collision_margin": 0.005}
    put(root, "gripper_json", "ok.json", json.dumps(gripper))
    put(root, "gripper_json", "mm.json", json.dumps(dict(gripper, max_opening=85)))
    put(root, "gripper_json", "missing.json", json.dumps({"name": "g"}))
    put(root, "gripper_json", "palm_short.json", json.dumps(dict(gripper, palm={"size": [1, 2]})))
    # simulate's JSON: selector byte 0 trial options, 1 primitive description.
    put(root, "sim_json", "options_ok.json", b"\x00" + json.dumps({"grip_force": 80, "seed": 3}).encode())
    put(root, "sim_json", "options_unknown.json", b"\x00" + b'{"grip_forse": 80}')
    put(root, "sim_json", "options_range.json", b"\x00" + b'{"timestep": 1e-9, "close_time": 10}')
    put(root, "sim_json", "options_seed.json", b"\x00" + b'{"seed": -1}')
    put(root, "sim_json", "box.json", b"\x01" + b'{"type": "box", "size": [0.04, 0.06, 0.1]}')
    put(root, "sim_json", "torus.json", b"\x01" + b'{"type": "torus", "major": 0.05, "minor": 0.01}')
    put(root, "sim_json", "cone.json", b"\x01" + b'{"type": "cone", "radius": 0.1}')
    put(root, "sim_json", "negative.json", b"\x01" + b'{"type": "sphere", "radius": -1}')
    put(root, "sim_json", "nested.json", b"\x01" + b'{"type": "box", "size": [[[0.1]]]}')
    # Meshes: selector byte 0 OBJ, 1 PLY.
    obj = ("v -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\nv 0 0 1\n"
           "f 1 3 2\nf 1 4 3\nf 1 2 5\nf 2 3 5\nf 3 4 5\nf 4 1 5\n")
    put(root, "mesh", "pyramid.obj", b"\x00" + obj.encode())
    put(root, "mesh", "bad_index.obj", b"\x00" + (obj + "f 1 2 9\n").encode())
    put(root, "mesh", "quads.obj", b"\x00" + b"v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n")
    ply = ("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
           "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
           "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")
    put(root, "mesh", "tri.ply", b"\x01" + ply.encode())
    put(root, "mesh", "tri_bad_index.ply", b"\x01" + ply.replace("3 0 1 2", "3 0 1 7").encode())
    put(root, "mesh", "tri_truncated.ply", b"\x01" + ply[:-6].encode())
    binply = (b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
              b"property float y\nproperty float z\nelement face 1\n"
              b"property list uchar int vertex_indices\nend_header\n"
              + struct.pack("<9f", 0, 0, 0, 1, 0, 0, 0, 1, 0) + struct.pack("<B3i", 3, 0, 1, 2))
    put(root, "mesh", "tri_binary.ply", b"\x01" + binply)
    # Images: selector 0 depth PNG, 1 RGB, 2 depth .npy.
    put(root, "image", "depth_mm.png", b"\x00" + png16(4, 3, [0, 500, 501, 502, 600, 0, 0, 700, 800, 900, 1000, 0]))
    put(root, "image", "depth_zero.png", b"\x00" + png16(2, 2, [0, 0, 0, 0]))
    put(root, "image", "depth_truncated.png", b"\x00" + png16(4, 3, [500] * 12)[:40])
    put(root, "image", "rgb.png", b"\x01" + png8(5, 4))
    put(root, "image", "rgb_as_depth.png", b"\x00" + png8(5, 4))
    put(root, "image", "rgb_truncated.png", b"\x01" + png8(5, 4)[:50])
    put(root, "image", "depth.npy", b"\x02" + npy_bytes(np.full((3, 4), 0.5, "<f4")))
    put(root, "image", "depth_mm.npy", b"\x02" + npy_bytes(np.full((3, 4), 500.0, "<f4")))
    put(root, "image", "depth_int.npy", b"\x02" + npy_bytes(np.full((3, 4), 500, "<i2")))
    # Selector 3: a PNG built around the bytes (w-1, h-1, depth index, colour index, interlace,
    # then the scanlines): 5x4 RGB8 rows of each filter type; 4x3 grey16; 3x2 RGBA16 filtered.
    rgb8 = b"".join(bytes([y % 5]) + bytes((7 * y + x) % 256 for x in range(15)) for y in range(4))
    put(root, "image", "built_rgb8.png", b"\x03" + bytes([4, 3, 3, 1, 0]) + rgb8)
    grey16 = b"".join(b"\x00" + struct.pack(">4H", *(500 + 10 * x for x in range(4))) for _ in range(3))
    put(root, "image", "built_grey16.png", b"\x03" + bytes([3, 2, 4, 0, 0]) + grey16)
    rgba16 = b"".join(bytes([4 - y]) + bytes((3 * x + y) % 256 for x in range(24)) for y in range(2))
    put(root, "image", "built_rgba16.png", b"\x03" + bytes([2, 1, 4, 4, 0]) + rgba16)
    put(root, "image", "built_interlaced.png", b"\x03" + bytes([4, 3, 3, 1, 1]) + rgb8)
    # Model config.json (model/config.hpp).
    cfg = {"method": "flow", "variant": "image+codebook", "dim": 64, "fusion_heads": 4,
           "backbone": {"kind": "small-cnn", "image_size": 32, "channels": [8, 16]},
           "dit": {"dim": 32, "depth": 1, "heads": 2, "mlp_ratio": 4},
           "prior": {"sigma_p": 1.0, "rot_eps": 0.0}, "t_schedule": "uniform",
           "score": {"alpha_p": 1.0, "alpha_q": 2.0, "t_min": 0.001}}
    put(root, "model_config", "ok.json", json.dumps(cfg))
    put(root, "model_config", "preset.json", json.dumps({"dit": {"preset": "small"}}))
    put(root, "model_config", "bad_variant.json", json.dumps(dict(cfg, variant="mystery")))
    put(root, "model_config", "bad_type.json", json.dumps(dict(cfg, dim="64")))
    put(root, "model_config", "negative.json", json.dumps(dict(cfg, dim=-3)))
    # Shards: structure-aware (fuzz_shard.cpp builds the HDF5 file from these bytes).
    for k in range(4):
        put(root, "shard", f"ops_{k}.bin", bytes(rng.integers(0, 256, 64, dtype=np.uint8)))
    put(root, "shard", "valid.bin", b"")
    hostile_json(root)


def hostile_json(root):
    """The JSON classes of issue #17 for every JSON-reading target: nesting far past the limit
    (arrays, objects, and both inside a valid document), duplicate keys at the top level and in a
    nested object, a huge number, and a long string. Each JSON target gets them behind its own
    selector byte (None: the target reads the whole input)."""
    deep_arr = "[" * 100000 + "]" * 100000
    deep_obj = '{"a":' * 100000 + "1" + "}" * 100000
    docs = {
        "deep_array": deep_arr,
        "deep_object": deep_obj,
        "deep_unclosed": "[" * 200000,
        "long_string": '{"name": "' + "x" * 100000 + '"}',
        "huge_number": '{"dim": 1' + "0" * 400 + "}",
    }
    dup = {
        "hograspnet_frame": [None],
        "infer_json": [b"\x00", b"\x01", b"\x02", b"\x03"],
        "gripper_json": [None],
        "model_config": [None],
        "sim_json": [b"\x00", b"\x01"],
    }
    # A duplicate key whose second value differs (and is worse): the reader must refuse it rather
    # than let the last one win.
    dup_docs = {
        ("infer_json", 0): '{"hands": [{"betas": [0,0,0,0,0,0,0,0,0,0], "betas": [1]}], "hands": []}',
        ("infer_json", 1): '{"boxes": [{"box": [1, 2, 3, 4], "box": [5, 6, 7, 8]}]}',
        ("infer_json", 2): '{"fx": 600, "fy": 600, "cx": 320, "cy": 240, "width": 640, '
                           '"height": 480, "fx": 6000}',
        ("infer_json", 3): '{"T_base_camera": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]], '
                           '"T_base_camera": 1}',
        ("sim_json", 0): '{"grip_force": 80, "grip_force": -80}',
        ("sim_json", 1): '{"type": "sphere", "radius": 0.03, "radius": 30}',
        ("gripper_json", None): '{"name": "g", "name": "h", "max_opening": 0.08}',
        ("hograspnet_frame", None): '{"images": {"width": 640}, "images": {"width": 1}}',
        ("model_config", None): '{"dim": 64, "dim": 65, "dit": {"depth": 1, "depth": 2}}',
    }
    for target, selectors in dup.items():
        for sel in selectors:
            tag = "" if sel is None else "_%d" % sel[0]
            prefix = b"" if sel is None else sel
            for name, doc in docs.items():
                put(root, target, "hostile_" + name + tag + ".json", prefix + doc.encode())
            key = (target, None if sel is None else sel[0])
            put(root, target, "hostile_duplicate_key" + tag + ".json",
                prefix + dup_docs[key].encode())
    # The safetensors header is JSON too: a deeply nested one and one with a duplicate tensor.
    for name, h in {"deep": deep_arr, "duplicate": '{"a": {"dtype": "F32", "shape": [1], '
                    '"data_offsets": [0, 4]}, "a": {"dtype": "F32", "shape": [2], '
                    '"data_offsets": [0, 8]}}'}.items():
        hb = h.encode()
        hb += b" " * (-len(hb) % 8)
        put(root, "safetensors", "hostile_" + name + ".safetensors",
            struct.pack("<Q", len(hb)) + hb + b"\x00" * 8)


if __name__ == "__main__":
    main(sys.argv[1])
