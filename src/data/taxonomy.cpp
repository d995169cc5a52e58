#include "data/taxonomy.hpp"

#include <algorithm>

#include <array>

#include "core/error.hpp"

namespace hgf::data {
namespace {
// Feix et al. 2016, Fig. 2 / Table I order (ids 1..33).
const std::array<std::string, kNumGraspTypes> kNames = {"Large Diameter",
                                                        "Small Diameter",
                                                        "Medium Wrap",
                                                        "Adducted Thumb",
                                                        "Light Tool",
                                                        "Prismatic 4 Finger",
                                                        "Prismatic 3 Finger",
                                                        "Prismatic 2 Finger",
                                                        "Palmar Pinch",
                                                        "Power Disk",
                                                        "Power Sphere",
                                                        "Precision Disk",
                                                        "Precision Sphere",
                                                        "Tripod",
                                                        "Fixed Hook",
                                                        "Lateral",
                                                        "Index Finger Extension",
                                                        "Extension Type",
                                                        "Distal Type",
                                                        "Writing Tripod",
                                                        "Tripod Variation",
                                                        "Parallel Extension",
                                                        "Adduction Grip",
                                                        "Tip Pinch",
                                                        "Lateral Tripod",
                                                        "Sphere 4-Finger",
                                                        "Quadpod",
                                                        "Sphere 3-Finger",
                                                        "Stick",
                                                        "Palmar",
                                                        "Ring",
                                                        "Ventral",
                                                        "Inferior Pincer"};
}  // namespace

const std::string& grasp_type_name(int id) {
  check(id >= 1 && id <= kNumGraspTypes, "grasp taxonomy",
        "id " + std::to_string(id) + " is outside 1..33");
  return kNames[static_cast<size_t>(id - 1)];
}

int grasp_type_id(const std::string& name) {
  for (size_t i = 0; i < kNames.size(); ++i)
    if (kNames[i] == name) return static_cast<int>(i) + 1;
  throw Error("grasp taxonomy: unknown grasp type '" + name + "'");
}

nlohmann::json taxonomy_top(const std::vector<float>& probs, int k) {
  std::vector<int> cls(probs.size());
  for (size_t i = 0; i < cls.size(); ++i) cls[i] = static_cast<int>(i);
  std::stable_sort(cls.begin(), cls.end(), [&](int a, int b) {
    return probs[static_cast<size_t>(a)] > probs[static_cast<size_t>(b)];
  });
  nlohmann::json tax = nlohmann::json::array();
  for (int i = 0; i < std::min<int>(k, static_cast<int>(cls.size())); ++i) {
    const int c = cls[static_cast<size_t>(i)];
    tax.push_back({{"id", c + 1},
                   {"name", grasp_type_name(c + 1)},
                   {"probability", probs[static_cast<size_t>(c)]}});
  }
  return tax;
}

}  // namespace hgf::data
