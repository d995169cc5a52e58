// The parts of a dataset written by several independent processes (synth, label-hograspnet
// with --rank R --world W or a launcher's environment). The ranks never talk to each other: the
// output folder, on a file system they all see, is the meeting point. Each rank writes its own
// shards, then DIR/<tool>_part.rank-R-of-W.json (its shards and counts); the rank that finds
// every part present, of the same run, writes the manifest. Until then the folder is refused as
// a dataset (Dataset, data/shard.hpp), so no one trains on a silent subset.
#pragma once

#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

namespace hgf::data {

// DIR/<tool>_part.rank-R-of-W.json.
std::string rank_part_path(const std::string& dir, const std::string& tool, int rank, int world);

// Whether a file name is a rank's part ("synth_part.rank-0-of-4.json").
bool is_rank_part_name(const std::string& file_name);

// Checks rank and world (rank in [0, world), world in [1, kMaxWorld]; `what` names the command)
// and, for world > 1, removes any manifest (it must never describe a set being redone) and
// writes this rank's part as unfinished: a folder whose ranks were all killed is still refused
// as a dataset, never read as the subset of shards that happen to be there.
void begin_rank(const std::string& dir, const std::string& tool, int rank, int world,
                const std::string& what, const std::string& provenance);

// Writes this rank's part, finished (atomically): `provenance` is the run's identity (a part of
// another run is never merged), `body` the tool's fields (shards, counts).
void write_rank_part(const std::string& dir, const std::string& tool, int rank, int world,
                     const std::string& provenance, const nlohmann::json& body);

// Every rank's part body in rank order when all `world` parts are present and of `provenance`;
// otherwise nullopt, with `waiting` set to why ("rank 2 has not finished", "rank 1's part is of
// another run"). A present part that is malformed is an error naming the file.
std::optional<std::vector<nlohmann::json>> read_rank_parts(const std::string& dir,
                                                           const std::string& tool, int world,
                                                           const std::string& provenance,
                                                           std::string& waiting);

}  // namespace hgf::data
