#include "data/rank_parts.hpp"

#include <filesystem>

#include "core/error.hpp"
#include "core/fs.hpp"
#include "core/json_io.hpp"
#include "core/launch.hpp"

namespace hgf::data {

namespace {

constexpr const char* kPartSchema = "hograspflow.rank-part/1";
constexpr const char* kPartTag = "_part.rank-";

}  // namespace

std::string rank_part_path(const std::string& dir, const std::string& tool, int rank, int world) {
  return (std::filesystem::path(dir) /
          (tool + kPartTag + std::to_string(rank) + "-of-" + std::to_string(world) + ".json"))
      .string();
}

bool is_rank_part_name(const std::string& file_name) {
  return file_name.find(kPartTag) != std::string::npos && file_name.size() > 5 &&
         file_name.compare(file_name.size() - 5, 5, ".json") == 0;
}

void begin_rank(const std::string& dir, const std::string& tool, int rank, int world,
                const std::string& what, const std::string& provenance) {
  check(world >= 1 && world <= kMaxWorld && rank >= 0 && rank < world, what,
        "--rank must be in [0, --world) and --world in [1, " + std::to_string(kMaxWorld) +
            "], got rank " + std::to_string(rank) + " of " + std::to_string(world));
  if (world == 1) return;
  std::error_code ec;
  std::filesystem::remove(std::filesystem::path(dir) / "manifest.json", ec);
  write_rank_part(dir, tool, rank, world, provenance, {{"finished", false}});
}

void write_rank_part(const std::string& dir, const std::string& tool, int rank, int world,
                     const std::string& provenance, const nlohmann::json& body) {
  nlohmann::json j = body;
  if (!j.contains("finished")) j["finished"] = true;
  j["schema"] = kPartSchema;
  j["tool"] = tool;
  j["rank"] = rank;
  j["world"] = world;
  j["provenance"] = provenance;
  fs::write_file_atomic(rank_part_path(dir, tool, rank, world), j.dump() + "\n");
}

std::optional<std::vector<nlohmann::json>> read_rank_parts(const std::string& dir,
                                                           const std::string& tool, int world,
                                                           const std::string& provenance,
                                                           std::string& waiting) {
  std::vector<nlohmann::json> parts;
  for (int r = 0; r < world; ++r) {
    const auto p = rank_part_path(dir, tool, r, world);
    if (!std::filesystem::exists(p)) {
      waiting = "rank " + std::to_string(r) + " has not finished";
      return std::nullopt;
    }
    auto j = read_json_file(p, "a rank's part of a parallel " + tool + " run");
    check(j.is_object() && j.value("schema", "") == kPartSchema, p,
          "is not a rank's part (field 'schema' must be " + std::string(kPartSchema) + ")");
    check(j.value("tool", "") == tool && j.value("rank", -1) == r && j.value("world", -1) == world,
          p,
          "fields 'tool', 'rank' and 'world' must be " + tool + ", " + std::to_string(r) + " and " +
              std::to_string(world));
    if (!j.value("finished", false)) {
      waiting = "rank " + std::to_string(r) + " has not finished";
      return std::nullopt;
    }
    // A part left by another run in this folder (another seed or options): that rank must
    // run again; it is not an error of the one merging.
    if (!j.contains("provenance") || j["provenance"] != provenance) {
      waiting = "rank " + std::to_string(r) + "'s part is of another run";
      return std::nullopt;
    }
    parts.push_back(std::move(j));
  }
  return parts;
}

}  // namespace hgf::data
