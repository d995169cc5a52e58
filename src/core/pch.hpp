// Precompiled header of the hgf targets: parsing <torch/torch.h> costs ~24 s per translation
// unit, so it is parsed once here. Headers of the library include only what they need.
#pragma once
#include <torch/torch.h>

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>
