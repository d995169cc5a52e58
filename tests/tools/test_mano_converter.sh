#!/usr/bin/env bash
# tools/mano_pkl_to_npz.py end to end: a fake official-format pickle (chumpy objects, sparse
# J_regressor, uint32 kintree) -> .npz -> loaded and posed by the C++ ManoModel.
set -euo pipefail
bin=$1
src=$(cd "$(dirname "$0")/../.." && pwd)
py=/usr/bin/python3
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$py" "$src/tests/tools/make_fake_mano_pkl.py" "$work/MANO_RIGHT.pkl" "$work/ref.npz"
"$py" "$src/tools/mano_pkl_to_npz.py" "$work/MANO_RIGHT.pkl" "$work/MANO_RIGHT.npz"
"$py" - "$work" <<'PY'
import sys, numpy as np
w = sys.argv[1]
a, r = np.load(w + "/MANO_RIGHT.npz"), np.load(w + "/ref.npz")
for k in r:
    assert np.array_equal(a[k], r[k]), k
assert a["kintree_table"].dtype == np.int64 and a["f"].shape == (1538, 3)
PY
"$bin" hand --model "$work/MANO_RIGHT.npz" --pose fist --out "$work/hand.obj" | grep -q "778 vertices"
test "$(grep -c '^f ' "$work/hand.obj")" = 1538
echo "converter round trip ok"
