// The GRASP taxonomy (Feix, Romero, Schmiedmayer, Dollar, Kragic, "The GRASP Taxonomy of Human
// Grasp Types", IEEE THMS 2016): the 33 grasp types by their published ids 1..33. This is the one
// place the id -> name table lives; HOGraspNet's class_id and the model's 33-way taxonomy head
// use these ids (head index = id - 1).
#pragma once

#include <nlohmann/json.hpp>

#include <string>
#include <vector>

namespace hgf::data {

inline constexpr int kNumGraspTypes = 33;

// Name of GRASP id 1..33 ("Large Diameter", ..., "Inferior Pincer"); throws outside the range.
const std::string& grasp_type_name(int id);
// Inverse lookup (exact, case-sensitive); throws naming the unknown name.
int grasp_type_id(const std::string& name);

// The k most probable types of a distribution over the 33 head outputs (index = id - 1), as
// [{"id", "name", "probability"}, ...] in decreasing probability (ties: lower id first). The one
// writer of taxonomy predictions (infer's grasps.json, sample's grasps.json).
nlohmann::json taxonomy_top(const std::vector<float>& probs, int k);

}  // namespace hgf::data
