#!/usr/bin/python3
"""PyTorch-Python reference of HOGraspFlow's sampling loop (issue #18), for speed comparisons.

What it is
    An idiomatic, fast-as-reasonable PyTorch (Python) port of the C++ flow-matching sampler of
    this repository: the DiT denoiser of src/model/networks.{hpp,cpp} (two pose tokens, type
    embeddings, adaLN-Zero blocks, c = TimeEmbed(t) + Proj(y) + Proj(gamma)) and the Euler loop of
    src/sampling/grasp_sampler.cpp + src/generative/ (classifier-free guidance, approach guidance,
    p += dt v, R <- R Exp(dt w) with w in the body frame). It is the reference of issue #18's first
    goal: the C++ loop must be >= 2x faster than the fastest reasonable PyTorch-Python version.
    "Reasonable" here means: torch.inference_mode, nn.Linear / F.layer_norm / F.gelu / F.silu
    (fused ATen kernels), all 2B pose tokens of a pass in one tensor [2, hands, grasps, d] (token
    major, so every linear layer is one matrix product and the per-hand adaLN modulation
    broadcasts without a repeat), the 2-token attention in closed form (softmax over two scores =
    sigmoid of their difference; `--attention matmul` uses batched matmul + softmax instead), and
    optionally the DiT compiled with torch.jit.script (the bench's "jit" variant). It needs only
    Debian's python3-torch 1.13 and numpy: the model (models/hograspflow-small/config.json +
    model.safetensors) is read with a hand-written safetensors parser, and the sampler defaults
    come from the model folder's sampler.json (else SamplerOptions' defaults).

How to run
    /usr/bin/python3 bench/torch_sampler.py --check      # agreement with the C++ (see below)
    /usr/bin/python3 bench/torch_sampler.py --bench [--out torch_sampler.json]
    Options: --model DIR, --threads N (default 2), --steps 20 40, --grasps 100, --hands 1,
    --repeats 30, --warmup 5, --cfg W (default: sampler.json's cfg_weight), --variants eager jit
    (both by default, interleaved in random order; the fastest is printed per step count),
    --attention closed|matmul; --check takes --jit / --attention, --build-dir, --driver.
    Time it on a quiet machine, side by side with build/bench/bench_sample (BM_Sample
    flow_euler40: 1 hand x 100 grasps, 40 steps) and build/bench/bench_infer (its "sampling"
    counter, 20 and 40 steps), in the same minutes: this machine's speed drifts by 30 % and more
    between runs (docs/deployment.md), so compare ratios measured together. A first short run
    (2026-12-18, 2 cores, load ~1.6, 20 runs each, alternated with bench_sample twice): 40 steps
    eager 226 / 238 ms, jit 200 / 215 ms; BM_Sample flow_euler40 (fused, perception included)
    196 / 216 ms, flow_euler40_modules 338 / 399 ms. 20 steps: eager 114 / 119, jit 103 / 108.

What the timed loop includes (per hand x grasps, as sample_grasps after perception)
    the prior draw (p ~ N(0, sigma_p^2 I) normalised, R Haar-uniform from normalised 4D Gaussians,
    one seeded generator as the C++), every Euler step (the condition c for the step's t, one DiT
    pass over all grasps with CFG's [cond; uncond] rows batched when cfg_weight != 1, the CFG
    combination, approach guidance on w, the finiteness check the C++ makes each step, the update),
    and the output: SVD re-orthonormalisation in float64, de-normalisation p * p_std + p_mean and
    the [hands, grasps, 4, 4] float64 poses.
    Not included: perception (y, gamma are computed once per hand before the loop: for the bench
    they are random tensors of the right shape, y ~ N(0, I) and gamma = softmax(N(0, I)) @ the
    model's codebook, since the loop's cost does not depend on their values), model loading,
    ranking / ICP. Note that bench_sample's BM_Sample also runs the (small-CNN) perception inside
    its loop (about 4 ms of the total), bench_infer's "sampling" counter does not.

How it was verified (`--check`)
    --check compiles a small LibTorch C++ driver (embedded below as DRIVER_CPP) against this
    working tree's headers and build/src/libhgf_*.a (about 30 s; cached in --work), and feeds both
    sides the same .npy inputs:
      * the condition: y and gamma from our C++ perception on random hands and images (so they
        have a trained model's scale and structure);
      * one DiT pass (p, R, t, y, gamma, CFG drop mask, 3 hands x 50 grasps, and 64 rows with one
        condition each): Python vs DiT::forward (the autograd modules) and DiT::forward_fused;
      * whole Euler loops from the same initial state (sampling::model_field +
        generative::integrate_flow): sampler.json's settings (20 steps, cfg 1, approach guidance
        on), with both DiT kernels, and 40 steps with CFG w = 1.5;
      * the public entry point sampling::sample_grasps from the same seed (the prior included: the
        seed derivation Rng::derive(seed, "sampler ", 0) is replicated, and both sides share the
        same libtorch, hence the same mt19937 normal stream).
    It prints max |python - c++| / max |c++| per output and fails above 1e-5 (DiT) / 2e-5
    (loops, poses). Measured 2026-12-18 (eager, jit and --attention matmul alike): DiT passes
    1.6e-7 .. 3.3e-7 against both C++ kernels (the C++ fused vs modules differ by 3.2e-7 too);
    20-step loops 1.5e-7 .. 1.1e-6; the 40-step CFG loop 6e-7; sample_grasps' 4x4 poses 3e-7 to
    4e-7 (float32 rounding only). The check is sensitive: dropping approach guidance on the Python
    side alone gives 2.6e-3 on the loops' R and fails.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import random
import shutil
import statistics
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Dict, List, Optional, Tuple

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
from torch import Tensor

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_MODEL = ROOT / "models" / "hograspflow-small"

# --------------------------------------------------------------------------------------------
# Model folder: config.json + model.safetensors (parsed by hand) + sampler.json

_ST_DTYPES = {"F32": "<f4", "F64": "<f8", "F16": "<f2", "I64": "<i8", "I32": "<i4",
              "I16": "<i2", "I8": "i1", "U8": "u1", "BOOL": "?"}


def load_safetensors(path: Path) -> Tuple[Dict[str, Tensor], Dict[str, str]]:
    """safetensors: u64 little-endian header length, a JSON header {name: {dtype, shape,
    data_offsets: [begin, end)} (offsets into the data after the header), then the raw
    little-endian data."""
    raw = Path(path).read_bytes()
    (n,) = struct.unpack("<Q", raw[:8])
    header = json.loads(raw[8:8 + n].decode("utf-8"))
    meta = header.pop("__metadata__", {}) or {}
    data = memoryview(raw)[8 + n:]
    out: Dict[str, Tensor] = {}
    for name, e in header.items():
        if e["dtype"] not in _ST_DTYPES:
            raise ValueError(f"{path}: tensor {name}: unsupported dtype {e['dtype']}")
        b, end = e["data_offsets"]
        arr = np.frombuffer(data[b:end], dtype=np.dtype(_ST_DTYPES[e["dtype"]]))
        out[name] = torch.from_numpy(arr.reshape(e["shape"]).copy())
    return out, meta


class ModelConfig:
    """The fields of config.json the sampling loop needs, with model::ModelConfig's defaults."""

    def __init__(self, j: dict):
        self.method = j.get("method", "flow")
        self.variant = j.get("variant", "image+codebook")
        self.cond_dim = int(j.get("dim", 128))
        dit = j.get("dit", {})
        base = dit.get("preset") == "base"
        self.dim = int(dit.get("dim", 384 if base else 128))
        self.depth = int(dit.get("depth", 8 if base else 4))
        self.heads = int(dit.get("heads", 6 if base else 4))
        self.mlp_ratio = int(dit.get("mlp_ratio", 4))
        prior = j.get("prior", {})
        self.sigma_p = float(prior.get("sigma_p", 1.0))
        self.rot_eps = float(prior.get("rot_eps", 0.0))
        self.coupling = j.get("flow", {}).get("coupling", "decoupled")
        self.use_gamma = self.variant in ("image+codebook", "contact-oracle")
        if self.method != "flow":
            raise SystemExit(f"method '{self.method}': only the flow (HOGraspFlow) loop is ported")
        if self.coupling != "decoupled":
            raise SystemExit("flow.coupling 'se3' is not ported (decoupled R^3 x SO(3) only)")
        if self.rot_eps > 0:
            raise SystemExit("prior.rot_eps > 0 (IGSO(3) prior) is not ported (Haar-uniform only)")


class SamplerOptions:
    """sampling::SamplerOptions (flow part) with its C++ defaults, overridden by sampler.json."""

    def __init__(self, j: Optional[dict] = None):
        j = j or {}
        self.grasps = int(j.get("grasps", 100))
        self.solver = j.get("solver", "euler")
        self.steps = int(j.get("flow_steps", 40))
        self.time_grid = [float(t) for t in j.get("time_grid", [])]
        self.cfg_weight = float(j.get("cfg_weight", 1.0))
        self.seed = int(j.get("seed", 0))
        g = j.get("guidance", {})
        self.guidance = bool(g.get("enabled", True))
        self.threshold = float(g.get("threshold", 0.8))
        self.guidance_weight = float(g.get("weight", 1e-3))
        self.palm_axis = [float(a) for a in g.get("palm_axis", [0.0, 1.0, 0.0])]
        self.approach_axis = [float(a) for a in g.get("approach_axis", [0.0, 0.0, 1.0])]
        if self.solver != "euler":
            raise SystemExit(f"solver '{self.solver}': only Euler is ported")

    def replace(self, **kw) -> "SamplerOptions":
        o = copy.copy(self)
        for k, v in kw.items():
            if not hasattr(o, k):
                raise AttributeError(k)
            setattr(o, k, v)
        return o

    def grid(self) -> List[float]:
        if self.time_grid:
            return self.time_grid
        return [k / self.steps for k in range(self.steps + 1)]


# --------------------------------------------------------------------------------------------
# The DiT (src/model/networks.cpp), parameter names as in model.safetensors under "dit."


def timestep_embedding(t: Tensor, dim: int) -> Tensor:
    """[U] -> [U, dim]: cos | sin of 1000 t times frequencies exp(-ln(1000) i / half)."""
    half = dim // 2
    freqs = torch.exp(-math.log(1000.0) * torch.arange(half, dtype=t.dtype) / half)
    a = (1000.0 * t).unsqueeze(1) * freqs.unsqueeze(0)
    e = torch.cat([torch.cos(a), torch.sin(a)], 1)
    if dim % 2:
        e = torch.cat([e, torch.zeros(t.shape[0], 1, dtype=t.dtype)], 1)
    return e


class Attention(nn.Module):
    """SelfAttentionImpl over the two tokens of every pose, x [2, U, M, d] (token major).
    Linear layers get the 2D view [2 U M, d] (F.linear on 2D is one fused addmm; on 4D it is
    matmul + a separate bias add)."""

    def __init__(self, dim: int, heads: int, closed_form: bool = True):
        super().__init__()
        self.heads = heads
        self.closed_form = closed_form
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x: Tensor) -> Tensor:
        T, U, M, d = x.shape
        H = self.heads
        hd = d // H
        qkv = self.qkv(x.view(-1, d)).view(T, U, M, 3, H, hd)
        if self.closed_form:
            # softmax(s_i0, s_i1)_0 = sigmoid(s_i0 - s_i1), s_ij = <q_i, k_j> / sqrt(hd)
            q, k, v = qkv.unbind(3)  # [2, U, M, H, hd] each
            a0 = torch.sigmoid((q * (k[0] - k[1])).sum(-1, keepdim=True) / math.sqrt(hd))
            o = torch.addcmul(v[1], a0, v[0] - v[1])  # a0 v0 + (1 - a0) v1, [2, U, M, H, hd]
            return self.proj(o.reshape(-1, d)).view(T, U, M, d)
        q, k, v = qkv.permute(3, 1, 2, 4, 0, 5).unbind(0)  # [U, M, H, 2, hd]
        a = torch.softmax(q @ k.transpose(-2, -1) / math.sqrt(hd), -1)
        o = (a @ v).permute(3, 0, 1, 2, 4)  # [2, U, M, H, hd]
        return self.proj(o.reshape(-1, d)).view(T, U, M, d)


def _ln(x: Tensor) -> Tensor:  # LayerNorm without affine, eps 1e-6 (n1, n2, final_norm)
    return F.layer_norm(x, (x.shape[-1],), None, None, 1e-6)


def _modulate(x: Tensor, shift: Tensor, scale: Tensor) -> Tensor:
    # x * (1 + scale) + shift with per-hand shift/scale [U, d] broadcast over [2, U, M, d]
    return torch.addcmul(shift.unsqueeze(1), x, 1 + scale.unsqueeze(1))


class DiTBlock(nn.Module):
    def __init__(self, dim: int, heads: int, mlp_ratio: int, closed_form: bool):
        super().__init__()
        self.attn = Attention(dim, heads, closed_form)
        self.mlp = nn.Sequential(nn.Linear(dim, mlp_ratio * dim), nn.GELU(),
                                 nn.Linear(mlp_ratio * dim, dim))
        self.ada = nn.Sequential(nn.SiLU(), nn.Linear(dim, 6 * dim))

    def forward(self, x: Tensor, c: Tensor) -> Tensor:
        T, U, M, d = x.shape
        m = self.ada(c).chunk(6, 1)  # shift1 scale1 gate1 shift2 scale2 gate2, [U, d] each
        x = torch.addcmul(x, m[2].unsqueeze(1), self.attn(_modulate(_ln(x), m[0], m[1])))
        h = self.mlp(_modulate(_ln(x), m[3], m[4]).view(-1, d)).view(T, U, M, d)
        return torch.addcmul(x, m[5].unsqueeze(1), h)


class DiT(nn.Module):
    """DiTImpl: forward(p [U*M, 3], R [U*M, 3, 3], c [U, d]) -> (v, w) [U*M, 3] each; rows
    u*M .. u*M + M - 1 share condition row u (group = M)."""

    def __init__(self, cfg: ModelConfig, closed_form: bool = True):
        super().__init__()
        d = cfg.dim
        self.dim = d
        self.use_gamma = cfg.use_gamma
        self.in_p = nn.Linear(3, d)
        self.in_r = nn.Linear(9, d)
        self.type_emb = nn.Parameter(torch.zeros(1, 2, d))
        self.time_mlp = nn.Sequential(nn.Linear(d, d), nn.SiLU(), nn.Linear(d, d))
        self.proj_y = nn.Linear(cfg.cond_dim, d)
        self.null_y = nn.Parameter(torch.zeros(1, cfg.cond_dim))
        self.proj_g = nn.Linear(cfg.cond_dim, d)  # unused (and not loaded) without gamma
        self.null_g = nn.Parameter(torch.zeros(1, cfg.cond_dim))
        self.blocks = nn.ModuleList(
            [DiTBlock(d, cfg.heads, cfg.mlp_ratio, closed_form) for _ in range(cfg.depth)])
        self.final_ada = nn.Sequential(nn.SiLU(), nn.Linear(d, 2 * d))
        self.out = nn.Linear(d, 3)

    @torch.jit.export
    def condition(self, t: Tensor, y: Tensor, gamma: Optional[Tensor],
                  drop: Optional[Tensor]) -> Tensor:
        """c = TimeEmbed(t) + Proj(y) + Proj(gamma); `drop` rows take the null condition."""
        yy = y
        gg = gamma
        if drop is not None:
            m = drop.to(y.dtype).unsqueeze(1)
            yy = y * (1 - m) + self.null_y * m
            if gg is not None:
                gg = gg * (1 - m) + self.null_g * m
        c = self.time_mlp(timestep_embedding(t, self.dim)) + self.proj_y(yy)
        if self.use_gamma:
            assert gg is not None
            c = c + self.proj_g(gg)
        return c

    def forward(self, p: Tensor, R: Tensor, c: Tensor) -> Tuple[Tensor, Tensor]:
        B = p.shape[0]
        U = c.shape[0]
        M = B // U
        x = torch.stack([self.in_p(p), self.in_r(R.reshape(B, 9))], 0)  # [2, B, d]
        x = (x + self.type_emb.view(2, 1, self.dim)).view(2, U, M, self.dim)
        for blk in self.blocks:
            x = blk(x, c)
        shift, scale = self.final_ada(c).chunk(2, 1)
        o = self.out(_modulate(_ln(x), shift, scale).view(2 * B, self.dim))  # [2B, 3]
        return o[:B], o[B:]


class Model:
    def __init__(self, folder: Path, closed_form: bool = True, jit: bool = False):
        folder = Path(folder)
        self.cfg = ModelConfig(json.loads((folder / "config.json").read_text()))
        tensors, _ = load_safetensors(folder / "model.safetensors")
        self.dit = DiT(self.cfg, closed_form)
        sd = {k[4:]: v for k, v in tensors.items() if k.startswith("dit.")}
        missing, unexpected = self.dit.load_state_dict(sd, strict=False)
        allowed = set() if self.cfg.use_gamma else {"proj_g.weight", "proj_g.bias", "null_g"}
        if set(missing) - allowed or unexpected:
            raise SystemExit(f"weights do not fit the DiT: missing {missing}, extra {unexpected}")
        self.dit.eval().requires_grad_(False)
        if jit:
            self.dit = torch.jit.script(self.dit)
        self.p_mean = tensors["norm_p_mean"]  # [3]
        self.p_std = tensors["norm_p_std"]  # [1]
        self.codebook = tensors.get("perception.codebook")  # [K, D] or None
        sj = folder / "sampler.json"
        self.sampler = SamplerOptions(json.loads(sj.read_text()) if sj.exists() else None)

    def random_condition(self, hands: int, gen: torch.Generator) -> Tuple[Tensor, Optional[Tensor]]:
        """Stand-ins for perception's y, gamma (the loop's cost does not depend on them)."""
        y = torch.randn(hands, self.cfg.cond_dim, generator=gen)
        gamma = None
        if self.cfg.use_gamma:
            if self.codebook is not None:
                k = self.codebook.shape[0]
                gamma = torch.softmax(torch.randn(hands, k, generator=gen), 1) @ self.codebook
            else:
                gamma = torch.randn(hands, self.cfg.cond_dim, generator=gen)
        return y, gamma


# --------------------------------------------------------------------------------------------
# SO(3) and the sampler (src/geometry/so3.cpp, src/generative/, src/sampling/grasp_sampler.cpp)


def quat_to_matrix(q: Tensor) -> Tensor:
    """(w, x, y, z), not necessarily unit -> [..., 3, 3] (quat::to_matrix)."""
    w, x, y, z = q.unbind(-1)
    s = 2 / (q * q).sum(-1)
    return torch.stack([1 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w),
                        s * (x * y + z * w), 1 - s * (x * x + z * z), s * (y * z - x * w),
                        s * (x * z - y * w), s * (y * z + x * w), 1 - s * (x * x + y * y)],
                       -1).view(q.shape[:-1] + (3, 3))


def so3_exp(phi: Tensor) -> Tensor:
    """Rodrigues, R = I + a hat(phi) + b hat(phi)^2, hat^2 = phi phi^T - |phi|^2 I, with the
    Taylor branches of so3::exp below theta^2 = 0.36 (float32)."""
    t2 = (phi * phi).sum(-1)
    small = t2 < (1e-2 if phi.dtype == torch.float64 else 0.36)
    th = torch.sqrt(torch.where(small, torch.ones_like(t2), t2))
    a = torch.where(small, 1 - t2 / 6 * (1 - t2 / 20 * (1 - t2 / 42 * (1 - t2 / 72))),
                    torch.sin(th) / th)
    sh = torch.sin(th / 2)
    b = torch.where(small, 0.5 * (1 - t2 / 12 * (1 - t2 / 30 * (1 - t2 / 56 * (1 - t2 / 90)))),
                    2 * sh * sh / (th * th))
    x, y, z = phi.unbind(-1)
    o = torch.zeros_like(x)
    hat = torch.stack([o, -z, y, z, o, -x, -y, x, o], -1).view(phi.shape[:-1] + (3, 3))
    a, b, t2 = a[..., None, None], b[..., None, None], t2[..., None, None]
    eye = torch.eye(3, dtype=phi.dtype)
    return eye * (1 - b * t2) + a * hat + b * (phi.unsqueeze(-1) * phi.unsqueeze(-2))


def orthonormalize(M: Tensor) -> Tensor:
    """Nearest rotation (SVD with the det fix), so3::orthonormalize."""
    U, S, Vh = torch.linalg.svd(M, full_matrices=False)
    det = torch.linalg.det(U @ Vh)
    D = torch.ones_like(S)
    D[..., 2] = torch.where(det < 0, -torch.ones_like(det), torch.ones_like(det))
    return (U * D.unsqueeze(-2)) @ Vh


_MASK = (1 << 64) - 1
_SAMPLER_STREAM = 0x73616D706C657220  # "sampler " (src/core/rng.hpp)


def _mix(z: int) -> int:
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK
    return z ^ (z >> 31)


def sampler_generator(seed: int) -> torch.Generator:
    """The CPU generator of sample_grasps: seeded with Rng::derive(seed, "sampler ", 0)."""
    state = _mix(((seed ^ _SAMPLER_STREAM) & _MASK) ^ _mix((0 + 0x632BE59BD9B4E019) & _MASK))
    g = torch.Generator()
    g.manual_seed(_mix((state + 0x9E3779B97F4A7C15) & _MASK))
    return g


class Sampler:
    """The flow sampling loop for fixed conditions y, gamma [U, D] and M grasps per hand."""

    def __init__(self, model: Model, opts: SamplerOptions):
        self.m = model
        self.o = opts
        self.e_palm = torch.tensor(opts.palm_axis, dtype=torch.float64).float()
        self.e_app = torch.tensor(opts.approach_axis, dtype=torch.float64).float()

    def prior(self, n: int, gen: torch.Generator) -> Tuple[Tensor, Tensor]:
        p = torch.randn(n, 3, generator=gen) * self.m.cfg.sigma_p
        return p, quat_to_matrix(torch.randn(n, 4, generator=gen))

    def field(self, p: Tensor, R: Tensor, t: float, y: Tensor,
              gamma: Optional[Tensor]) -> Tuple[Tensor, Tensor]:
        dit, o = self.m.dit, self.o
        U, N = y.shape[0], p.shape[0]
        tt = torch.full((U,), t)
        if o.cfg_weight == 1.0:
            v, w = dit(p, R, dit.condition(tt, y, gamma, None))
        else:  # [cond; uncond] in one pass, the null condition in the second half
            drop = torch.cat([torch.zeros(U, dtype=torch.bool), torch.ones(U, dtype=torch.bool)])
            c = dit.condition(torch.cat([tt, tt]), torch.cat([y, y]),
                              None if gamma is None else torch.cat([gamma, gamma]), drop)
            v2, w2 = dit(torch.cat([p, p]), torch.cat([R, R]), c)
            cw = o.cfg_weight
            v = (1 - cw) * v2[N:] + cw * v2[:N]
            w = (1 - cw) * w2[N:] + cw * w2[:N]
        if o.guidance and o.guidance_weight != 0:
            # c_t = <R e_a, e_app>; body-frame gradient e_a x (R^T e_app), where c_t < threshold
            local = self.e_palm @ R  # [N, 3] = R^T e_app
            active = ((local @ self.e_app) < o.threshold).to(w.dtype).unsqueeze(1)
            grad = torch.cross(self.e_app.expand_as(local), local, dim=1)
            w = w + o.guidance_weight * active * grad
        if not (bool(torch.isfinite(v).all()) and bool(torch.isfinite(w).all())):
            raise FloatingPointError(f"the velocity field is not finite at t = {t}")
        return v, w

    def integrate(self, p: Tensor, R: Tensor, y: Tensor,
                  gamma: Optional[Tensor]) -> Tuple[Tensor, Tensor]:
        grid = self.o.grid()
        for k in range(len(grid) - 1):
            t, h = grid[k], grid[k + 1] - grid[k]
            v, w = self.field(p, R, t, y, gamma)
            p = p + h * v
            R = R @ so3_exp(h * w)
        return p, R

    def sample(self, y: Tensor, gamma: Optional[Tensor], gen: torch.Generator) -> Tensor:
        """[U, M, 4, 4] float64 T_wrist_grasp, metres (sample_grasps after perception)."""
        U, M = y.shape[0], self.o.grasps
        p, R = self.integrate(*self.prior(U * M, gen), y, gamma)
        R = orthonormalize(R.double())
        p = (p * self.m.p_std + self.m.p_mean).double()
        T = torch.zeros(U * M, 4, 4, dtype=torch.float64)
        T[:, :3, :3] = R
        T[:, :3, 3] = p
        T[:, 3, 3] = 1
        return T.view(U, M, 4, 4)


# --------------------------------------------------------------------------------------------
# --check: the same inputs through our C++ (a small driver compiled against build/src)

DRIVER_CPP = r'''
// C++ side of bench/torch_sampler.py --check (generated by it): runs our perception, DiT and
// sampler on .npy inputs.   driver MODEL_DIR IO_DIR  (reads IO_DIR/jobs.json)
#include <torch/torch.h>
#include <filesystem>
#include <fstream>
#include <iostream>
#include "core/json_io.hpp"
#include "core/npy.hpp"
#include "core/runtime.hpp"
#include "generative/solvers.hpp"
#include "model/grasp_model.hpp"
#include "sampling/grasp_sampler.hpp"
namespace {
std::string io;
torch::Tensor load(const std::string& name) {
  const auto a = hgf::npy::read_npy(io + "/" + name + ".npy");
  auto t = torch::tensor(a.data, torch::kDouble).reshape(a.shape);
  return a.dtype == "b1" ? t.to(torch::kBool) : t.to(torch::kFloat);
}
bool has(const std::string& name) { return std::filesystem::exists(io + "/" + name + ".npy"); }
void save(const std::string& name, const torch::Tensor& t) {
  const auto d = t.detach().to(torch::kDouble).contiguous();
  hgf::npy::Array a;
  a.dtype = "f8";
  a.shape = d.sizes().vec();
  a.data.assign(d.data_ptr<double>(), d.data_ptr<double>() + d.numel());
  std::ofstream(io + "/" + name + ".npy", std::ios::binary) << hgf::npy::to_npy_bytes(a);
}
}  // namespace
int main(int argc, char** argv) {
  if (argc != 3) { std::cerr << "usage: driver MODEL_DIR IO_DIR\n"; return 2; }
  hgf::init_runtime();
  const std::string model_dir = argv[1];
  io = argv[2];
  auto m = hgf::model::load_model(model_dir);
  torch::NoGradGuard no_grad;
  hgf::sampling::SamplerOptions base;
  if (std::filesystem::exists(model_dir + "/sampler.json"))
    base = hgf::sampling::SamplerOptions::from_json(
        hgf::read_json_file(model_dir + "/sampler.json", "sampler options"), "sampler.json");
  for (const auto& j : hgf::read_json_file(io + "/jobs.json", "jobs")) {
    const std::string kind = j.at("kind"), in = j.at("in"), out = j.at("out");
    if (kind == "perceive") {
      const auto per = m->perception->forward(load(in + "_hand"), load(in + "_image"));
      save(out + "_y", per.y);
      if (per.gamma.defined()) save(out + "_gamma", per.gamma);
      continue;
    }
    const auto y = load(in + "_y");
    const auto gamma = has(in + "_gamma") ? load(in + "_gamma") : torch::Tensor();
    if (kind == "dit") {
      const int64_t group = j.at("group");
      const auto p = load(in + "_p"), R = load(in + "_R"), t = load(in + "_t");
      const auto drop = has(in + "_drop") ? load(in + "_drop") : torch::Tensor();
      const auto a = m->dit->forward(p, R, t, y, gamma, drop, group);
      hgf::model::DiTWorkspace ws;
      const auto b = m->dit->forward_fused(p, R, t, y, gamma, drop, group, ws);
      save(out + "_v_modules", a.v);
      save(out + "_w_modules", a.w);
      save(out + "_v_fused", b.v);
      save(out + "_w_fused", b.w);
      continue;
    }
    auto o = base;
    o.ode.steps = j.at("steps");
    o.ode.grid.clear();
    o.cfg_weight = j.at("cfg");
    o.grasps = j.at("grasps");
    o.dit_kernels = hgf::sampling::parse_dit_kernels(j.at("kernels"));
    if (kind == "loop") {  // the sampler's pieces from a given initial state
      const auto field = hgf::sampling::model_field(m, y, gamma, o, o.grasps);
      const auto x = hgf::generative::integrate_flow({load(in + "_p0"), load(in + "_R0")}, field,
                                                     o.ode, nullptr, m->config().flow.coupling);
      save(out + "_p", x.p);
      save(out + "_R", x.R);
    } else {  // "sample": the public entry point, its own seeded prior included
      o.seed = j.at("seed");
      hgf::model::PerceptionOutput per;
      per.y = y;
      per.gamma = gamma;
      save(out + "_T", hgf::sampling::sample_grasps(m, per, o).T_wrist_grasp);
    }
  }
  return 0;
}
'''

# Observed: <= 4e-7 (DiT), <= 1e-6 (loops). Approach guidance alone moves R by ~1e-3 over 20
# steps, so the loop tolerance still catches a missing or wrong guidance term.
TOL_DIT, TOL_LOOP = 1e-5, 2e-5

_DRIVER_LIBS = ["sampling", "model", "generative", "hand", "geometry", "core"]


def build_driver(work: Path, build_dir: Path) -> Path:
    libs = [build_dir / "src" / f"libhgf_{n}.a" for n in _DRIVER_LIBS]
    for lib in libs:
        if not lib.exists():
            raise SystemExit(f"--check needs {lib}: build the project first")
    work.mkdir(parents=True, exist_ok=True)
    src, exe = work / "driver.cpp", work / "driver"
    if not src.exists() or src.read_text() != DRIVER_CPP:
        src.write_text(DRIVER_CPP)
    newest = max(p.stat().st_mtime for p in libs + [src])
    if exe.exists() and exe.stat().st_mtime > newest:
        return exe
    cmd = ([os.environ.get("CXX", "c++"), "-O2", "-std=c++20", "-D_GLIBCXX_USE_CXX11_ABI=1",
            f"-I{ROOT / 'src'}", "-isystem", "/usr/include/torch/csrc/api/include",
            "-isystem", "/usr/include/eigen3", str(src), "-o", str(exe)] + [str(p) for p in libs]
           + ["-lzip", "-lz", "-Wl,--no-as-needed", "-ltorch", "-ltorch_cpu", "-lc10",
              # the fused DiT's row split is an OpenMP region (libgomp, as LibTorch's)
              "-Wl,--as-needed", "-lgomp", "-lpthread"])
    print(f"compiling the C++ driver ({exe}) ...", flush=True)
    subprocess.run(cmd, check=True)
    return exe


def _rel(a: Tensor, b: np.ndarray) -> Tuple[float, float]:
    a = a.double().numpy()
    err = float(np.abs(a - b).max())
    return err / max(float(np.abs(b).max()), 1e-30), err


def run_check(args) -> int:
    io = Path(tempfile.mkdtemp(prefix="torch_sampler_check_"))
    try:
        return _check(args, io)
    finally:
        shutil.rmtree(io, ignore_errors=True)


def _check(args, io: Path) -> int:
    model = Model(args.model, closed_form=args.attention == "closed", jit=args.jit)
    cfg = model.cfg
    exe = Path(args.driver) if args.driver else build_driver(Path(args.work), Path(args.build_dir))
    g = torch.Generator().manual_seed(1234)

    def save(name: str, t: Tensor) -> None:
        np.save(io / f"{name}.npy", t.numpy())

    def load(name: str) -> np.ndarray:
        return np.load(io / f"{name}.npy")

    def cpp(jobs: list) -> None:
        (io / "jobs.json").write_text(json.dumps(jobs))
        subprocess.run([str(exe), str(Path(args.model).resolve()), str(io)], check=True,
                       env=dict(os.environ, HGF_THREADS=str(args.threads)))

    # 1. Realistic conditions from our C++ perception on random hands and images.
    H = 8
    save("c_hand", torch.randn(H, 55, generator=g) * 0.2)
    save("c_image", torch.randn(H, 3, 112, 112, generator=g))
    cpp([{"kind": "perceive", "in": "c", "out": "cond"}])
    y_all = torch.from_numpy(load("cond_y")).float()
    g_all = torch.from_numpy(load("cond_gamma")).float() if cfg.use_gamma else None

    # 2. DiT passes; 3. loops from a given state; 4. sample_grasps from a seed.
    sampler0 = Sampler(model, model.sampler)
    dit_cases = [("d1", 3, 50, torch.tensor([False, True, False])), ("d2", 64, 1, None)]
    jobs = []
    for name, U, M, drop in dit_cases:
        p, R = sampler0.prior(U * M, g)
        save(f"{name}_p", p)
        save(f"{name}_R", R)
        save(f"{name}_t", torch.rand(U, generator=g))
        idx = torch.arange(U) % H
        save(f"{name}_y", y_all[idx])
        if g_all is not None:
            save(f"{name}_gamma", g_all[idx])
        if drop is not None:
            save(f"{name}_drop", drop)
        jobs.append({"kind": "dit", "in": name, "out": name, "group": M})
    loop_cases = [("l20f", 20, model.sampler.cfg_weight, "fused"),
                  ("l20m", 20, model.sampler.cfg_weight, "modules"),
                  ("l40cfg", 40, 1.5, "fused")]
    U, M = 2, 100
    p0, R0 = sampler0.prior(U * M, g)
    save("l_p0", p0)
    save("l_R0", R0)
    save("l_y", y_all[:U])
    if g_all is not None:
        save("l_gamma", g_all[:U])
    for name, steps, cw, kern in loop_cases:
        jobs.append({"kind": "loop", "in": "l", "out": name, "steps": steps, "cfg": cw,
                     "grasps": M, "kernels": kern})
    seed = 7
    jobs.append({"kind": "sample", "in": "l", "out": "s20", "steps": 20, "grasps": M,
                 "cfg": model.sampler.cfg_weight, "kernels": "fused", "seed": seed})
    cpp(jobs)

    rows, ok = [], True

    def report(what: str, a: Tensor, b: np.ndarray, tol: float) -> None:
        nonlocal ok
        rel, err = _rel(a, b)
        good = rel <= tol
        ok &= good
        rows.append((what, rel, err, "ok" if good else f"FAIL (> {tol:g})"))

    with torch.inference_mode():
        for name, U_, M_, drop in dit_cases:
            t = torch.from_numpy(load(f"{name}_t"))
            y = torch.from_numpy(load(f"{name}_y"))
            gm = torch.from_numpy(load(f"{name}_gamma")) if g_all is not None else None
            c = model.dit.condition(t, y, gm, drop)
            v, w = model.dit(torch.from_numpy(load(f"{name}_p")),
                             torch.from_numpy(load(f"{name}_R")), c)
            for kern in ("modules", "fused"):
                tag = f"DiT {U_}x{M_}{' drop' if drop is not None else ''} vs {kern}"
                report(f"{tag}: v", v, load(f"{name}_v_{kern}"), TOL_DIT)
                report(f"{tag}: w", w, load(f"{name}_w_{kern}"), TOL_DIT)
        for name, steps, cw, kern in loop_cases:
            o = model.sampler.replace(steps=steps, time_grid=[], cfg_weight=cw, grasps=M)
            p, R = Sampler(model, o).integrate(p0, R0, y_all[:U],
                                               None if g_all is None else g_all[:U])
            tag = f"loop {steps} steps cfg {cw:g} vs {kern}"
            report(f"{tag}: p", p, load(f"{name}_p"), TOL_LOOP)
            report(f"{tag}: R", R, load(f"{name}_R"), TOL_LOOP)
        o = model.sampler.replace(steps=20, time_grid=[], grasps=M)
        T = Sampler(model, o).sample(y_all[:U], None if g_all is None else g_all[:U],
                                     sampler_generator(seed))
        report(f"sample_grasps seed {seed}, 20 steps: T [2, 100, 4, 4]", T, load("s20_T"), TOL_LOOP)
    # For scale: the C++ fused kernels against the C++ modules.
    for name, U_, M_, drop in dit_cases:
        b = load(f"{name}_v_modules")
        a = load(f"{name}_v_fused")
        rows.append((f"(C++ fused vs C++ modules, DiT {U_}x{M_}: v)",
                     float(np.abs(a - b).max() / np.abs(b).max()), float(np.abs(a - b).max()), ""))
    print(f"{'comparison':64s} {'max|d|/max|ref|':>16s} {'max|d|':>10s}")
    for what, rel, err, verdict in rows:
        print(f"{what:64s} {rel:16.2e} {err:10.2e} {verdict}")
    print("check passed" if ok else "check FAILED")
    return 0 if ok else 1


# --------------------------------------------------------------------------------------------
# --bench


def run_bench(args) -> int:
    """Every variant (eager / jit) and step count, interleaved run by run in a random order so
    that the machine's drift hits them alike; median of --repeats runs after --warmup."""
    variants = {v: Model(args.model, closed_form=args.attention == "closed", jit=(v == "jit"))
                for v in args.variants}
    base = next(iter(variants.values()))
    y, gamma = base.random_condition(args.hands, torch.Generator().manual_seed(0))
    cases = []
    for steps in args.steps:
        o = base.sampler.replace(steps=steps, time_grid=[], grasps=args.grasps)
        if args.cfg is not None:
            o = o.replace(cfg_weight=args.cfg)
        for v, m in variants.items():
            cases.append({"variant": v, "steps": steps, "opts": o, "sampler": Sampler(m, o),
                          "times": []})
    order = random.Random(0)
    with torch.inference_mode():
        for i in range(args.warmup + args.repeats):
            order.shuffle(cases)
            for c in cases:
                t0 = time.perf_counter()
                c["sampler"].sample(y, gamma, sampler_generator(c["opts"].seed + i))
                if i >= args.warmup:
                    c["times"].append((time.perf_counter() - t0) * 1e3)
    results = []
    for c in sorted(cases, key=lambda c: (c["steps"], args.variants.index(c["variant"]))):
        ts_, o = c["times"], c["opts"]
        q = statistics.quantiles(ts_, n=10, method="inclusive")
        r = {"case": f"flow_euler{c['steps']}", "variant": c["variant"], "hands": args.hands,
             "grasps": args.grasps, "steps": c["steps"], "cfg_weight": o.cfg_weight,
             "guidance": o.guidance, "median_ms": statistics.median(ts_), "min_ms": min(ts_),
             "p10_ms": q[0], "p90_ms": q[-1], "runs": len(ts_)}
        results.append(r)
        print(f"{r['case']:14s} {r['variant']:5s} {args.hands} hand x {args.grasps} grasps, "
              f"cfg {o.cfg_weight:g}: median {r['median_ms']:6.1f} ms  (min {r['min_ms']:.1f}, "
              f"p10 {r['p10_ms']:.1f}, p90 {r['p90_ms']:.1f}; {len(ts_)} runs)")
    fastest = {}
    for r in results:
        if r["case"] not in fastest or r["median_ms"] < fastest[r["case"]]["median_ms"]:
            fastest[r["case"]] = r
    for case, r in fastest.items():
        print(f"fastest {case}: {r['median_ms']:.1f} ms ({r['variant']})")
    info = {"what": "bench/torch_sampler.py (issue #18 PyTorch-Python reference)",
            "torch": torch.__version__, "threads": torch.get_num_threads(),
            "attention": args.attention, "model": str(args.model), "cpus": os.cpu_count(),
            "loadavg_after": os.getloadavg(), "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "results": results,
            "fastest": {k: {"variant": r["variant"], "median_ms": r["median_ms"]}
                        for k, r in fastest.items()}}
    if args.out:
        Path(args.out).write_text(json.dumps(info, indent=1) + "\n")
        print(f"wrote {args.out}")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    mode = ap.add_mutually_exclusive_group(required=True)
    mode.add_argument("--check", action="store_true", help="verify against the C++")
    mode.add_argument("--bench", action="store_true", help="time the sampling loop")
    ap.add_argument("--model", default=str(DEFAULT_MODEL))
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--attention", choices=["closed", "matmul"], default="closed")
    ap.add_argument("--jit", action="store_true", help="--check: torch.jit.script the DiT")
    ap.add_argument("--variants", nargs="+", choices=["eager", "jit"], default=["eager", "jit"],
                    help="--bench: the DiT eager and/or torch.jit.script-ed")
    ap.add_argument("--steps", type=int, nargs="+", default=[20, 40])
    ap.add_argument("--grasps", type=int, default=100)
    ap.add_argument("--hands", type=int, default=1)
    ap.add_argument("--cfg", type=float, default=None, help="default: sampler.json's")
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--warmup", type=int, default=5)
    ap.add_argument("--out", help="--bench: write the results as JSON")
    ap.add_argument("--build-dir", default=str(ROOT / "build"), help="--check: libhgf_*.a")
    ap.add_argument("--work", default=os.path.join(tempfile.gettempdir(), "hgf_torch_sampler"),
                    help="--check: where the C++ driver is built")
    ap.add_argument("--driver", help="--check: a prebuilt driver instead of compiling one")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    return run_check(args) if args.check else run_bench(args)


if __name__ == "__main__":
    sys.exit(main())
