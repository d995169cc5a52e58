// The limits every reader, the CLI and the server enforce, stated once (docs/robustness.md,
// "Limits", is this table in prose). An input beyond a limit is refused before the work or the
// allocation it would cause, with the number it asked for and the limit; the values sit far
// above what a frame, a dataset sample or a model of this project needs, and far below what
// would exhaust a 24 GB machine.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

namespace hgf::limits {

// Files and formats.
inline constexpr std::size_t kMaxJsonBytes = std::size_t{256} << 20;       // one JSON document
inline constexpr int kMaxJsonDepth = 64;                                   // our deepest format: 5
inline constexpr std::size_t kMaxImageFileBytes = std::size_t{512} << 20;  // PNG / JPEG file
inline constexpr int64_t kMaxImagePixels = int64_t{1} << 26;  // 67 M: 8192 × 8192 (decoded RGB
                                                              // 200 MB); 16 k × 16 k is refused
inline constexpr int kMaxImageSide = 32768;
inline constexpr std::size_t kMaxArrayBytes = std::size_t{1} << 30;  // one .npy / .npz member
// A safetensors file: the largest model's weights (kMaxModelParameters float32) with a training
// checkpoint's two optimiser moments and EMA copy.
inline constexpr std::size_t kMaxWeightsFileBytes = std::size_t{4} << 30;
// deflate cannot expand more than 1032:1; a member declaring more than this times its
// compressed size is corrupt (or a zip bomb) and is refused before its buffer is allocated.
inline constexpr double kMaxDeflateRatio = 1100.0;

// Plausibility of values in metres: a pose translation or a depth beyond this is taken as
// millimetres given where metres were expected.
inline constexpr double kMaxTranslation = 20.0;
// A rotation block read from a file may deviate from SO(3) by at most this (max |RᵀR - I|); it
// is then projected onto SO(3), so every rotation used downstream is exact.
inline constexpr double kRotationTolerance = 1e-4;

// Hands read from files (hands.json, HOGraspNet annotations): MANO shape coefficients are
// standard normal, so ±10 is far outside any hand; an axis-angle joint rotation beyond 2π is
// degrees (or garbage) given as radians.
inline constexpr double kMaxShapeCoefficient = 10.0;
inline constexpr double kMaxJointAngle = 6.283185307179586;

// A frame and its work.
inline constexpr int64_t kMaxHandsPerFrame = 64;
inline constexpr int64_t kMaxGrasps = 100000;  // generated per hand (sampler, CLI, server)
inline constexpr int64_t kMaxSteps = 10000;    // ODE / SDE steps
inline constexpr int kMaxThreads = 256;        // HGF_THREADS, server workers × threads
inline constexpr int kMaxThreadsPerCore = 8;   // HGF_THREADS per hardware thread
// Sampler weights: classifier-free guidance uses w of 1-10 in the literature and approach
// guidance a few units; beyond these the velocity field overflows float32 within a step.
inline constexpr double kMaxCfgWeight = 100.0;       // |w|
inline constexpr double kMaxGuidanceWeight = 100.0;  // guidance.weight
// Antipodal labelling of one object (`grasps`, label-hograspnet): the gripper poses it may
// collision-check, surface points x rays per point x approaches (the default is 400 x 2 x 24 =
// 19 200; about 1 ms each on a scanned mesh here), and the faces of one object mesh (its BVH
// and ray-casting structure).
inline constexpr int64_t kMaxAntipodalPoses = 2000000;
inline constexpr int64_t kMaxMeshFaces = 4000000;
// Grasp-set sizes of one EMD: the transport problem has |A|·|B| arcs (cost matrix, network
// simplex arcs ~ 48 bytes each and super-linear time); 4096 × 4096 is the largest allowed.
inline constexpr int64_t kMaxEmdPairs = int64_t{16} << 20;

// Memory one computation may ask for at once (ranking's grasp-pair matrix, a model's weights,
// the EMD's arcs). Checked with check_memory before allocating.
inline constexpr std::size_t kMemoryBudget = std::size_t{4} << 30;  // 4 GiB
// Parameters a model config may describe (float32: 1 GiB); each DiT size is bounded on its own,
// but their product must be bounded too.
inline constexpr int64_t kMaxModelParameters = int64_t{1} << 28;

// "12.3 GiB"-style text of a byte count.
std::string format_bytes(double bytes);

// Throws hgf::Error "<where>: <what> needs <bytes>, above the <budget> memory budget (…)"
// unless bytes ≤ kMemoryBudget. `bytes` is a double so products cannot overflow on the way.
void check_memory(double bytes, const std::string& where, const std::string& what);

}  // namespace hgf::limits
