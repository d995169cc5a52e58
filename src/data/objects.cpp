#include "data/objects.hpp"

#include <algorithm>
#include <cmath>
#include <set>

#include "core/error.hpp"
#include "core/fs.hpp"
#include "core/json_io.hpp"

namespace hgf::data {

std::vector<ObjectId> distinct_objects(const Dataset& ds) {
  std::set<ObjectId> s;
  for (int64_t i = 0; i < ds.size(); ++i) s.insert(ds.object_id(i));
  return {s.begin(), s.end()};
}

void write_training_objects(const std::string& path, const TrainingObjects& t) {
  auto objects = nlohmann::json::array();
  for (const auto& o : t.objects) objects.push_back({{"family", o.family}, {"shape", o.shape}});
  const nlohmann::json j = {{"schema", kTrainingObjectsSchema},
                            {"version", 1},
                            {"dataset", t.dataset},
                            {"split", t.split},
                            {"objects", objects}};
  fs::write_file_atomic(path, j.dump(1) + "\n");
}

TrainingObjects read_training_objects(const std::string& path) {
  const auto j = read_json_file(
      path,
      "the model's record of its training objects (train's export writes it; for an older "
      "model: hograspflow objects --data ITS_DATA --out " +
          std::string(kTrainingObjectsFile) + ")");
  JsonFields top(j, path, "the training-objects record");
  std::string schema;
  int version = 0;
  TrainingObjects t;
  top.get("schema", schema).get("version", version).get("dataset", t.dataset);
  top.get("split", t.split);
  check(schema == kTrainingObjectsSchema, path,
        "schema is '" + schema + "', expected '" + kTrainingObjectsSchema + "'");
  check(version == 1, path, "version " + std::to_string(version) + " is not 1");
  check(top.has("objects") && top.raw("objects").is_array(), path, "missing the 'objects' list");
  top.finish();
  std::set<ObjectId> seen;
  const auto& list = j.at("objects");
  for (size_t k = 0; k < list.size(); ++k) {
    const auto where = path + ": objects[" + std::to_string(k) + "]";
    JsonFields e(list[k], where, "an object entry");
    ObjectId o;
    std::vector<double> shape;
    check(e.has("family") && e.has("shape"), where, "needs 'family' and 'shape'");
    e.get("family", o.family).get("shape", shape);
    e.finish();
    check(shape.size() == 4, where, "field 'shape' must hold 4 numbers (kind and 3 dimensions)");
    check(shape[0] == std::floor(shape[0]) && shape[0] >= ObjectId::kNoShape && shape[0] <= 4,
          where, "shape[0] must be -1 or a primitive kind 0..4 (-2: no shape recorded)");
    for (size_t d = 1; d < 4; ++d)
      check(std::isfinite(shape[d]) && shape[d] >= 0, where,
            "shape dimensions must be finite and non-negative");
    std::copy(shape.begin(), shape.end(), o.shape.begin());
    check(seen.insert(o).second, where, "the object is listed twice");
  }
  t.objects.assign(seen.begin(), seen.end());
  return t;
}

nlohmann::json ObjectOverlap::to_json() const {
  auto list = nlohmann::json::array();
  for (const auto& o : seen) list.push_back({{"family", o.family}, {"shape", o.shape}});
  return {{"objects", objects},
          {"objects_seen", objects_seen},
          {"samples", samples},
          {"samples_seen", samples_seen},
          {"seen", list}};
}

std::string ObjectOverlap::describe() const {
  if (objects_seen == 0) return "none of the " + std::to_string(objects) + " objects";
  return std::to_string(objects_seen) + " of the " + std::to_string(objects) + " objects (" +
         std::to_string(samples_seen) + " of the " + std::to_string(samples) + " samples)";
}

ObjectOverlap object_overlap(const Dataset& ds, const std::vector<int64_t>& indices,
                             const std::vector<ObjectId>& training) {
  const std::set<ObjectId> train(training.begin(), training.end());
  std::set<ObjectId> all, seen;
  ObjectOverlap r;
  for (const int64_t i : indices) {
    const auto o = ds.object_id(i);
    all.insert(o);
    ++r.samples;
    if (train.count(o)) {
      seen.insert(o);
      ++r.samples_seen;
    }
  }
  r.objects = static_cast<int64_t>(all.size());
  r.objects_seen = static_cast<int64_t>(seen.size());
  r.seen.assign(seen.begin(), seen.end());
  return r;
}

}  // namespace hgf::data
