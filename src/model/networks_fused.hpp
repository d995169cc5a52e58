// How DiTImpl::forward_fused (networks_fused.cpp) splits a pass over threads. Torch-free.
#pragma once

#include <cstdint>

namespace hgf::model {

// The row chunks (one per thread, run in parallel) forward_fused splits a pass of `rows` rows
// into at the current thread count: 1 inside an OpenMP region, in a build without OpenMP, or
// when a chunk would hold fewer than kFusedMinChunkRows rows.
int64_t fused_row_chunks(int64_t rows);

// Rows per chunk below which the threads' meeting costs more than the split saves (measured at
// B = 100 on 2 cores, docs/deployment.md).
inline constexpr int64_t kFusedMinChunkRows = 32;

}  // namespace hgf::model
