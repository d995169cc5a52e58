// Which objects a model was trained on, and how many of an evaluated split's are among them.
// A test split is meant to measure objects the model never saw (synth splits by object
// instance), but two datasets can share objects without saying so: synth catalogues of one seed
// and different sizes share the first family's first instances (data/sample.hpp, ObjectId). So
// train's export writes the training split's objects into the model folder
// (training_objects.json) and eval counts the evaluated samples whose object is in it.
#pragma once

#include <nlohmann/json.hpp>

#include <cstdint>
#include <string>
#include <vector>

#include "data/sample.hpp"
#include "data/shard.hpp"

namespace hgf::data {

inline constexpr const char* kTrainingObjectsFile = "training_objects.json";
inline constexpr const char* kTrainingObjectsSchema = "hograspflow-training-objects";

// The distinct objects of the samples of `ds` (all of its split), sorted.
std::vector<ObjectId> distinct_objects(const Dataset& ds);

// A model folder's record of its training objects: the dataset folder and split they came from
// (as given to train, for a person to read) and the objects.
struct TrainingObjects {
  std::string dataset, split = "train";
  std::vector<ObjectId> objects;  // sorted, distinct
};
// Writes {"schema", "version": 1, "dataset", "split", "objects": [{"family", "shape": [kind,
// d0, d1, d2]}]} atomically (doubles round-trip exactly, so equality survives the file).
void write_training_objects(const std::string& path, const TrainingObjects& t);
// Reads and checks one; errors name the file and the field (objects[3].shape, ...).
TrainingObjects read_training_objects(const std::string& path);

struct ObjectOverlap {
  int64_t objects = 0, objects_seen = 0;  // distinct objects of the samples; of them in training
  int64_t samples = 0, samples_seen = 0;  // samples; of them whose object is in training
  std::vector<ObjectId> seen;             // the objects in training, sorted
  nlohmann::json to_json() const;
  // "none of the 16 objects" / "2 of the 16 objects (30 of the 240 samples)".
  std::string describe() const;
};
// The samples `indices` of `ds` against `training` (any order).
ObjectOverlap object_overlap(const Dataset& ds, const std::vector<int64_t>& indices,
                             const std::vector<ObjectId>& training);

}  // namespace hgf::data
