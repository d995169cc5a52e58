// The synthetic hand-object benchmark: a procedural world in which the ProceduralHand grasps
// primitive objects with 8 GRASP-taxonomy types, labelled exactly as the paper labels HOGraspNet
// (per-vertex contacts, antipodal PJ grasps kept by region-conditioned contact matching) and
// rendered to an RGB-D hand crop by Embree ray casting. docs/dataset.md describes the design.
//
// One sample:
//   1. class c = index mod 8 (exact balance); an object instance of c's family (the split key);
//   2. hand shape β ~ N(0, 0.6²) and per-class open/closed finger templates with noise;
//   3. the object placed by the class's rule in the wrist frame, pushed out of the open hand;
//   4. every finger closed from its open to its closed template until it touches the object
//      (two batched passes of the hand model, each finger independently: LBS keeps fingers apart);
//   5. contacts = vertices whose signed distance to the object is below 5 mm;
//   6. the instance's antipodal grasps (cached per instance) moved into the wrist frame and kept
//      when their jaws meet two different in-contact hand regions; fewer than min_grasps: redraw;
//   7. a random camera, lighting and background; the WiLoR crop of the hand, ray cast.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "data/hand_noise.hpp"
#include "data/sample.hpp"
#include "labels/antipodal.hpp"
#include "labels/gripper.hpp"
#include "labels/primitive.hpp"
#include "render/camera.hpp"

namespace hgf::data {

struct SynthOptions {
  int crop_size = 224;
  double crop_rescale = 2.0;         // WiLoR's demo value
  double contact_threshold = 0.005;  // m, signed distance below which a vertex is in contact
  double penetration_tol = 0.0015;   // m, a closing finger stops before penetrating deeper
  double max_penetration = 0.008;    // m, deeper hand-object overlap: the sample is redrawn
  double match_radius = 0.015;       // m, contact matching radius
  int min_grasps = 8;                // fewer accepted grasps: the sample is redrawn
  int max_grasps = 64;               // at most this many stored (a seeded subset)
  int max_attempts = 50;             // redraws before giving up with an error
  int instances_per_family = 12;     // instance k: 0..8 train, 9 val, 10..11 test
  // Labels whose open gripper (fingers and palm at the grasp's width + margin) holds more than
  // `hand_collision_points` hand vertices collide with the demonstrating hand. Dropped when
  // `drop_hand_collisions`; counted either way (summary.md), so the effect is measured first.
  bool drop_hand_collisions = false;
  int hand_collision_points = 0;
  // The rule, the one place it is written: label selection, hand_collisions and the summary
  // all ask it.
  bool collides_with_hand(int64_t hand_points_inside) const {
    return hand_points_inside > hand_collision_points;
  }
  // The hand the networks read (Sample::estimate): the true hand under this noise model
  // (data/hand_noise.hpp); labels, contacts and the rendered image stay the true hand's.
  HandNoise hand_noise;
  labels::Gripper gripper = labels::default_gripper();
  labels::AntipodalOptions antipodal = [] {
    labels::AntipodalOptions o;
    o.num_points = 300;
    o.approaches = 16;
    return o;
  }();
  std::string to_json() const;
};

// One of the benchmark's 8 grasp types.
struct SynthClass {
  int grasp_id;        // GRASP taxonomy id
  const char* family;  // object family name
};
const std::vector<SynthClass>& synth_classes();

struct ObjectInstance {
  int id = 0;      // global instance id = family * instances_per_family + k
  int family = 0;  // index into synth_classes()
  labels::Primitive shape;
  std::array<double, 3> color_a{}, color_b{};  // albedos of the texture's two colours
  int pattern = 0;                             // 0 solid, 1 stripes, 2 checker, 3 band
  double pattern_scale = 0.01;                 // m
  SplitTag split = SplitTag::Train;
};

// The whole camera image a sample's crop was cut from (what a robot's camera would see).
struct FullFrame {
  render::Intrinsics cam;
  std::vector<uint8_t> rgb;   // [H, W, 3]
  std::vector<float> depth;   // [H, W] metres, 0 = background (nothing hit)
  std::vector<uint8_t> mask;  // [H, W] 1 hand, 2 object
};

class SynthWorld {
 public:
  SynthWorld(SynthOptions opts, uint64_t seed);
  ~SynthWorld();
  // Sample `index` of the run; deterministic in (seed, index, options) and thread-safe. With
  // `frame`, also renders the full camera image of the same scene.
  Sample generate(int64_t index, FullFrame* frame = nullptr) const;
  const std::vector<ObjectInstance>& instances() const;
  const SynthOptions& options() const;

  // How far each sample's estimated hand is from its true hand, in the reconstruction papers'
  // metrics (docs/dataset.md compares them with WiLoR's): PA-MPJPE over the 21 keypoints and
  // PA-MPVPE over the 778 vertices (Procrustes-aligned, metres), the wrist rotation error
  // (radians) and the wrist translation error (metres, camera frame).
  struct EstimateError {
    double pa_mpjpe = 0, pa_mpvpe = 0, rotation = 0, translation = 0;
  };
  std::vector<EstimateError> estimate_errors(const std::vector<Sample>& samples) const;
  // Per stored grasp of a sample, the true hand's vertices inside its open gripper (the finger
  // and palm boxes at the grasp's width + margin, Gripper::points_inside), and how many grasps
  // hold more than `hand_collision_points` of them: collide with the hand (the rule above).
  std::vector<int64_t> hand_points_in_grippers(const Sample& s) const;
  int64_t hand_collisions(const Sample& s) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

struct SynthRunOptions {
  int64_t samples = 64;
  uint64_t seed = 0;
  int shard_size = 256;
  int threads = 0;  // 0: all cores
  bool quiet = false;
  // One rank of a parallel run (torchrun's / Slurm's contract, or --rank / --world): it writes
  // shards k ≡ rank (mod world) of the same set a single process writes, and the last rank to
  // finish writes the manifest and summary (no communication between ranks: the run folder on a
  // shared file system is the meeting point).
  int rank = 0, world = 1;
};

// Writes DIR/shard-NNNNN.h5, DIR/manifest.json, DIR/synth_log.jsonl and DIR/summary.md. Complete
// shards of an earlier run with the same settings are kept (a killed run resumes). A rank of a
// parallel run writes synth_log.rank-R-of-W.jsonl and synth_part.rank-R-of-W.json instead, and
// manifest.json + summary.md when it is the last to finish.
void run_synth(const std::string& dir, const SynthOptions& opts, const SynthRunOptions& run);

}  // namespace hgf::data
