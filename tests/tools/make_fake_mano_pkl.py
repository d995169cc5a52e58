#!/usr/bin/env python3
"""Writes a MANO-format pickle the way the official release does (chumpy objects for
shapedirs/v_template, a scipy.sparse J_regressor, uint32 kintree_table) without chumpy:
a throwaway 'chumpy' module with look-alike classes is registered only while pickling.
Random values; shapes as in the release. Usage: make_fake_mano_pkl.py OUT.pkl OUT_ref.npz"""
import pickle
import sys
import types

import numpy as np
import scipy.sparse as sp

ch = types.ModuleType("chumpy")
ch_ch = types.ModuleType("chumpy.ch")
ch_re = types.ModuleType("chumpy.reordering")


class Ch:
    def __init__(self, x):
        self.x = x

    def __reduce__(self):
        return (Ch, (), {"x": self.x})


class Select:
    def __init__(self, a, idxs, shape):
        self.a, self.idxs, self.preferred_shape = a, idxs, shape

    def __reduce__(self):
        return (Select, (), {"a": self.a, "idxs": self.idxs, "preferred_shape": self.preferred_shape})


Ch.__module__ = "chumpy.ch"
Select.__module__ = "chumpy.reordering"
ch_ch.Ch = Ch
ch_re.Select = Select
sys.modules.update({"chumpy": ch, "chumpy.ch": ch_ch, "chumpy.reordering": ch_re})

rng = np.random.default_rng(0)
shapedirs = rng.normal(0, 0.002, (778, 3, 10))
J = rng.random((16, 778))
J[J < 0.9] = 0
J /= J.sum(1, keepdims=True)
W = rng.random((778, 16))
W /= W.sum(1, keepdims=True)
kt = np.array([[4294967295, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14], list(range(16))], dtype=np.uint32)
data = {
    "v_template": Ch(rng.normal(0, 0.05, (778, 3))),
    "shapedirs": Select(Ch(shapedirs), np.arange(shapedirs.size), shapedirs.shape),
    "posedirs": rng.normal(0, 0.001, (778, 3, 135)),
    "J_regressor": sp.csc_matrix(J),
    "weights": W,
    "kintree_table": kt,
    "f": rng.integers(0, 778, (1538, 3)).astype(np.uint32),
    "hands_components": np.linalg.qr(rng.normal(size=(45, 45)))[0],
    "hands_mean": rng.normal(0, 0.1, 45),
    "bs_style": "lbs",
}
with open(sys.argv[1], "wb") as fh:
    pickle.dump(data, fh, protocol=2)
np.savez(sys.argv[2], v_template=data["v_template"].x, shapedirs=shapedirs, J_regressor=J)
