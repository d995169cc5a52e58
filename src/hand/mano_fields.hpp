// The MANO model file's fields (MANO_RIGHT.npz from tools/mano_pkl_to_npz.py), checked without
// torch so the checks can be fuzzed alone: every field present with its exact shape, numeric,
// finite; faces index the 778 vertices; the kinematic tree lists parents before children.
// Errors name the file and the field ("MANO_RIGHT.npz:shapedirs: expected shape ...").
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "core/npy.hpp"

namespace hgf::hand {

struct ManoFields {
  std::map<std::string, npy::Array> arrays;  // v_template, shapedirs, posedirs, J_regressor,
                                             // weights, f, hands_components, hands_mean
  std::vector<int64_t> parents;              // [16], parents[0] = -1
};

ManoFields validate_mano_fields(const std::map<std::string, npy::Array>& z,
                                const std::string& path);
ManoFields read_mano_npz(const std::string& path);

}  // namespace hgf::hand
