#!/usr/bin/env python3
"""Convert the official MANO pickle (MANO_RIGHT.pkl / MANO_LEFT.pkl) to the .npz that
hograspflow's ManoModel reads.

    python3 tools/mano_pkl_to_npz.py MANO_RIGHT.pkl MANO_RIGHT.npz

Needs numpy (and scipy only if the pickle's J_regressor is a scipy sparse matrix, which it is
in the official release). chumpy is NOT needed: its classes are replaced by stubs that keep
the wrapped array, so the Python-2-era pickle loads in Python 3.

Written fields (float64 unless noted): v_template (778,3), shapedirs (778,3,10),
posedirs (778,3,135), J_regressor (16,778) dense, weights (778,16), kintree_table (2,16) int64,
f (1538,3) int64, hands_components (45,45), hands_mean (45,).
"""
import pickle
import sys
import types

import numpy as np


class _ChumpyStub:
    """Stands in for any chumpy class; exposes the array chumpy would have produced."""

    def __new__(cls, *args, **kwargs):
        return object.__new__(cls)

    def __setstate__(self, state):
        self.__dict__.update(state if isinstance(state, dict) else {"x": state})

    def to_array(self):
        d = self.__dict__
        # chumpy.Ch keeps its value in 'x'; reordering.Select keeps 'a' and an index 'idxs';
        # other reordering ops keep 'a' too.
        if "x" in d:
            return np.asarray(d["x"])
        if "a" in d:
            base = d["a"].to_array() if isinstance(d["a"], _ChumpyStub) else np.asarray(d["a"])
            if "idxs" in d:
                out = base.ravel()[np.asarray(d["idxs"]).ravel()]
                return out.reshape(d.get("preferred_shape", out.shape))
            return base
        raise ValueError("cannot recover an array from chumpy object with keys %s" % list(d))


class _Unpickler(pickle.Unpickler):
    def find_class(self, module, name):
        if module.startswith("chumpy"):
            return type(name, (_ChumpyStub,), {})
        return super().find_class(module, name)


def _array(v):
    if isinstance(v, _ChumpyStub):
        return v.to_array()
    if hasattr(v, "toarray"):  # scipy.sparse
        return v.toarray()
    return np.asarray(v)


EXPECTED = {
    "v_template": (778, 3),
    "shapedirs": (778, 3, 10),
    "posedirs": (778, 3, 135),
    "J_regressor": (16, 778),
    "weights": (778, 16),
    "kintree_table": (2, 16),
    "f": (1538, 3),
    "hands_components": (45, 45),
    "hands_mean": (45,),
}


def main(argv):
    if len(argv) != 3:
        sys.exit(__doc__)
    sys.modules.setdefault("chumpy", types.ModuleType("chumpy"))
    with open(argv[1], "rb") as fh:
        data = _Unpickler(fh, encoding="latin1").load()
    out = {}
    for key, shape in EXPECTED.items():
        if key not in data:
            sys.exit("%s: missing field '%s'" % (argv[1], key))
        a = _array(data[key])
        if a.shape != shape:
            sys.exit("%s: field '%s' has shape %s, expected %s" % (argv[1], key, a.shape, shape))
        out[key] = a.astype(np.int64 if key in ("f", "kintree_table") else np.float64)
    np.savez(argv[2], **out)
    print("wrote %s" % argv[2])


if __name__ == "__main__":
    main(sys.argv)
