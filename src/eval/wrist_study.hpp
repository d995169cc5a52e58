// The estimated wrist's registration alone (`hograspflow eval-wrist`): for every sample of a
// split, the reconstructed hand (Sample::estimate) registered to the sample's depth crop exactly
// as `eval --wrist estimated` and `infer` do (estimated_wrist → render::register_hand), and its
// wrist error against the true wrist before and after. No network runs and nothing is simulated,
// so a registration option (solver, Welsch widths, restarts, vertices, a depth camera's noise)
// is screened on a whole split in seconds; the simulated success it buys is `eval
// --simulate --wrist estimated`'s to measure.
// Frames: T_a_b maps b into a; metres, radians (the report prints degrees and millimetres).
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "data/shard.hpp"
#include "render/depth_noise.hpp"
#include "render/icp.hpp"

namespace hgf::eval {

struct WristStudyOptions {
  std::string split = "val";
  int64_t max_samples = 0;                // evenly spaced (eval_indices); 0: every sample
  std::string hand_model = "procedural";  // or MANO_RIGHT.npz (label-hograspnet data)
  std::string hand_regions;               // CPF regions of a MANO hand (palm vertices)
  render::ZIcpOptions icp;                // infer's defaults
  bool icp_rigid = true;                  // the rigid refinement after the Z-only ICP
  render::RigidIcpOptions rigid;          // its options (infer's defaults)
  render::RigidVertices rigid_vertices = render::RigidVertices::HandThenPalm;  // infer's
  render::DepthNoise depth_noise;  // added to each depth crop first (none: exact)
  // The depth noise's seed: eval draws it from the sampler's seed (the bundled sampler.json's
  // is 0), per sample, so equal seeds give both commands the same noisy crops.
  uint64_t seed = 0;
  nlohmann::json to_json() const;
};

// One sample's registration. Errors of T_W_W′ (the estimate's wrist in the true wrist's frame):
// rotation angle (rad) and translation (m), as reconstructed and after the depth correction.
struct WristRecord {
  int64_t index = 0;
  int object = 0;  // object instance
  double rotation_error = 0, translation_error = 0;
  double rotation_error_icp = 0, translation_error_icp = 0;
  bool icp_applied = false, rigid_applied = false;
  bool palm_applied = false;  // RigidVertices::HandThenPalm's palm registration
  int start = 0;              // the rigid refinement's kept run (RigidIcpReport::start)
  int64_t votes_before = 0, votes = 0;
  double seconds = 0;  // the registration's wall time (depth points, Z-only ICP, rigid)
};

struct WristStudy {
  std::vector<WristRecord> samples;
  nlohmann::json options;  // WristStudyOptions::to_json() and the dataset
  // Aggregates: medians (deg, mm, ms), the samples whose rotation error after the correction
  // exceeds 4, 6, 8, 10 and 15°, the rates applied (ICP, rigid, palm), the kept runs' starts.
  nlohmann::json summary() const;
};

// Throws (naming the dataset) on an empty split or samples without a depth crop and mask.
WristStudy study_wrist(const data::Dataset& ds, const WristStudyOptions& o, bool quiet = false);

// OUT/wrist.jsonl (one record per sample), summary.json, report.md and wrist_cdf.png (the
// fraction of samples within each rotation error, as reconstructed and after the correction),
// written together (core/fs.hpp: a killed run leaves the previous files).
void write_wrist_study(const WristStudy& s, const std::string& out_dir);

}  // namespace hgf::eval
