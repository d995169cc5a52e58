// The synthetic benchmark and the HOGraspNet labeller. Labels are checked against the analytic
// object (primitive SDFs, themselves tested against brute force in labels/test_primitive.cpp),
// rendering against back-projection onto that object, determinism by comparing whole samples and
// files.
#include <gtest/gtest.h>

#include <ATen/ATen.h>
#include <stb/stb_image_write.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include <sys/stat.h>

#include "core/error.hpp"
#include "data/hograspnet_label.hpp"
#include "data/rank_parts.hpp"
#include "data/sample_checks.hpp"
#include "data/shard.hpp"
#include "data/synth.hpp"
#include "hand/mano.hpp"
#include "hand/procedural.hpp"
#include "render/camera.hpp"
#include "support/errors.hpp"
#include "support/png16.hpp"
#include "support/scratch.hpp"

namespace hgf::data {
namespace {

namespace sfs = std::filesystem;
using Eigen::Matrix4d;
using Eigen::Vector3d;

std::string tmpdir(const std::string& name) {
  return test::scratch_dir("synth", name);
}

SynthOptions small_options() {
  SynthOptions o;
  o.crop_size = 64;
  o.antipodal.num_points = 150;
  o.antipodal.approaches = 12;
  return o;
}

const std::vector<Sample>& samples() {
  static const std::vector<Sample> s = [] {
    const SynthWorld w(small_options(), 3);
    std::vector<Sample> v;
    for (int64_t i = 0; i < 16; ++i) v.push_back(w.generate(i));
    return v;
  }();
  return s;
}

const SynthWorld& world() {
  static const SynthWorld w(small_options(), 3);
  return w;
}

// The jaw contact points of a stored grasp, in the object frame.
std::array<Vector3d, 2> jaw_points(const Sample& s, size_t g) {
  const Matrix4d T = s.T_wrist_obj.inverse() * s.T_wrist_grasp[g];
  const Vector3d x = T.block<3, 1>(0, 0), o = T.block<3, 1>(0, 3);
  const double h = 0.5 * s.grasp_width[g];
  return {o - h * x, o + h * x};
}

TEST(Synth, ClassesAreBalancedAndEverySampleHasEnoughGrasps) {
  std::map<int, int> count;
  for (const auto& s : samples()) {
    ++count[s.class_id];
    EXPECT_GE(s.num_grasps(), small_options().min_grasps);
    EXPECT_LE(s.num_grasps(), small_options().max_grasps);
    EXPECT_EQ(s.class_id, synth_classes()[static_cast<size_t>(s.index % 8)].grasp_id);
    EXPECT_EQ(world().instances()[static_cast<size_t>(s.object_instance)].split, s.split);
  }
  ASSERT_EQ(count.size(), 8u);
  for (auto [id, n] : count) EXPECT_EQ(n, 2) << "GRASP id " << id;
}

TEST(Synth, GraspsTouchTheObjectWithTwoDifferentInContactRegions) {
  const auto gripper = labels::default_gripper();
  for (const auto& s : samples()) {
    const auto& prim = world().instances()[static_cast<size_t>(s.object_instance)].shape;
    SCOPED_TRACE("sample " + std::to_string(s.index) + " " + prim.describe());
    for (size_t g = 0; g < s.T_wrist_grasp.size(); ++g) {
      const Matrix4d& T = s.T_wrist_grasp[g];
      const Eigen::Matrix3d R = T.topLeftCorner<3, 3>();
      EXPECT_NEAR(R.determinant(), 1.0, 1e-9);
      EXPECT_LE(s.grasp_width[g], gripper.max_opening);
      EXPECT_NE(s.grasp_regions[g][0], s.grasp_regions[g][1]);
      for (const auto& p : jaw_points(s, g)) EXPECT_LT(std::abs(prim.sdf(p)), 1.5e-3);
      // Each jaw has in-contact hand vertices of its region within the matching radius.
      for (int j = 0; j < 2; ++j) {
        const Vector3d pw =
            (s.T_wrist_obj * jaw_points(s, g)[static_cast<size_t>(j)].homogeneous()).head<3>();
        bool found = false;
        for (int v = 0; v < 778 && !found; ++v) {
          const Vector3d hv(s.hand_vertices[3 * v], s.hand_vertices[3 * v + 1],
                            s.hand_vertices[3 * v + 2]);
          found = s.contact[static_cast<size_t>(v)] > 0.5 && (hv - pw).norm() < 0.015 + 1e-6;
        }
        EXPECT_TRUE(found);
      }
    }
  }
}

TEST(Synth, DroppingHandCollisionsLeavesNoLabelInsideTheHand) {
  auto o = small_options();
  o.drop_hand_collisions = true;
  o.min_grasps = 1;  // the filter removes many labels; keep samples to check
  const SynthWorld w(o, 11);
  const auto gripper = labels::default_gripper();
  int64_t checked = 0;
  for (int64_t i = 0; i < 4; ++i) {
    const auto s = w.generate(i);
    EXPECT_EQ(w.hand_collisions(s), 0);
    // Written out: no hand vertex inside a finger or the palm box of any stored grasp.
    for (size_t g = 0; g < s.T_wrist_grasp.size(); ++g) {
      const Matrix4d Tinv = s.T_wrist_grasp[g].inverse();
      for (const auto& b : gripper.boxes(s.grasp_width[g]))
        for (int v = 0; v < 778; ++v) {
          const Vector3d hv(s.hand_vertices[3 * v], s.hand_vertices[3 * v + 1],
                            s.hand_vertices[3 * v + 2]);
          const Vector3d q = b.pose.inverse() * (Tinv * hv.homogeneous()).head<3>();
          EXPECT_FALSE((q.array().abs() <= (b.size / 2).array()).all()) << g << " " << v;
        }
      ++checked;
    }
  }
  EXPECT_GT(checked, 0);
  // Without the filter the same rule counts (and keeps) colliding labels: the jaws sit within
  // 15 mm of the human's contacts, so some fingers of the gripper meet the hand.
  int64_t colliding = 0;
  for (const auto& s : samples()) colliding += world().hand_collisions(s);
  EXPECT_GT(colliding, 0);
}

// The per-label count of hand vertices inside the open gripper, written out box by box; a
// tolerance keeps exactly the labels at or below it, and a negative one is refused.
TEST(Synth, HandPointsInGrippersCountTheVerticesInsideEveryBox) {
  const auto gripper = labels::default_gripper();
  int64_t labels = 0;
  for (const auto& s : samples()) {
    const auto counts = world().hand_points_in_grippers(s);
    ASSERT_EQ(static_cast<int64_t>(counts.size()), s.num_grasps());
    int64_t colliding = 0;
    for (size_t g = 0; g < s.T_wrist_grasp.size(); ++g) {
      const Matrix4d Tinv = s.T_wrist_grasp[g].inverse();
      int64_t inside = 0;
      for (const auto& b : gripper.boxes(s.grasp_width[g]))
        for (int v = 0; v < 778; ++v) {
          const Vector3d hv(s.hand_vertices[3 * v], s.hand_vertices[3 * v + 1],
                            s.hand_vertices[3 * v + 2]);
          const Vector3d q = b.pose.inverse() * (Tinv * hv.homogeneous()).head<3>();
          inside += (q.array().abs() <= (b.size / 2).array()).all();
        }
      EXPECT_EQ(counts[g], inside) << g;
      colliding += inside > 0;  // the default tolerance, 0
      ++labels;
    }
    EXPECT_EQ(world().hand_collisions(s), colliding);
  }
  EXPECT_GT(labels, 0);
  // A tolerance of 20: counted (not dropped) labels are those above it, and some labels lie
  // between 0 and 20, so the tolerance changes the count.
  auto o = small_options();
  o.hand_collision_points = 20;
  int64_t between = 0;
  {
    const SynthWorld w20(o, 11);
    for (int64_t i = 0; i < 3; ++i) {
      const auto s = w20.generate(i);
      const auto counts = w20.hand_points_in_grippers(s);
      EXPECT_EQ(w20.hand_collisions(s),
                std::count_if(counts.begin(), counts.end(), [](int64_t k) { return k > 20; }));
      between +=
          std::count_if(counts.begin(), counts.end(), [](int64_t k) { return k > 0 && k <= 20; });
    }
  }
  EXPECT_GT(between, 0);
  // Dropped at that tolerance: every stored label at or below it, and some above 0 kept.
  o.drop_hand_collisions = true;
  o.min_grasps = 1;
  const SynthWorld w(o, 11);
  int64_t kept_touching = 0;
  for (int64_t i = 0; i < 3; ++i)
    for (int64_t k : w.hand_points_in_grippers(w.generate(i))) {
      EXPECT_LE(k, 20);
      kept_touching += k > 0;
    }
  EXPECT_GT(kept_touching, 0);
  o.hand_collision_points = -1;
  EXPECT_THROW(SynthWorld(o, 11), Error);
}

TEST(Synth, ContactsAndPenetrationFollowTheObjectDistance) {
  const auto opts = small_options();
  for (const auto& s : samples()) {
    const auto& prim = world().instances()[static_cast<size_t>(s.object_instance)].shape;
    const Matrix4d T_ow = s.T_wrist_obj.inverse();
    double deepest = 0;
    std::set<int> touched;
    for (int v = 0; v < 778; ++v) {
      const Vector3d hv(s.hand_vertices[3 * v], s.hand_vertices[3 * v + 1],
                        s.hand_vertices[3 * v + 2]);
      const double d = prim.sdf((T_ow * hv.homogeneous()).head<3>());
      deepest = std::max(deepest, -d);
      // float32 vertices: allow their rounding at the threshold.
      if (std::abs(d - opts.contact_threshold) > 1e-6) {
        EXPECT_EQ(s.contact[static_cast<size_t>(v)], d < opts.contact_threshold ? 1.f : 0.f);
      }
    }
    EXPECT_NEAR(s.penetration[0], deepest, 1e-5);
    EXPECT_LE(s.penetration[0], opts.max_penetration + 1e-6);
    EXPECT_GE(std::count(s.contact.begin(), s.contact.end(), 1.f), 10);
  }
}

TEST(Synth, RenderedObjectPixelsBackProjectOntoTheObject) {
  for (const auto& s : samples()) {
    const auto& prim = world().instances()[static_cast<size_t>(s.object_instance)].shape;
    render::Intrinsics full{s.K(0, 0), s.K(1, 1),       s.K(0, 2),
                            s.K(1, 2), s.image_size[0], s.image_size[1]};
    const int S = small_options().crop_size;
    const auto ci = render::crop_intrinsics(full, {s.crop_box[0], s.crop_box[1], s.crop_box[2]}, S);
    const Matrix4d T_obj_cam = (s.T_cam_wrist * s.T_wrist_obj).inverse();
    int obj = 0, hand = 0;
    for (int r = 0; r < S; ++r)
      for (int c = 0; c < S; ++c) {
        const size_t p = static_cast<size_t>(r * S + c);
        EXPECT_EQ(s.mask[p] != 0, s.depth[p] > 0);
        hand += s.mask[p] == 1;
        if (s.mask[p] != 2) continue;
        ++obj;
        const Vector3d x = s.depth[p] * ci.ray(c + 0.5, r + 0.5);
        EXPECT_LT(std::abs(prim.sdf((T_obj_cam * x.homogeneous()).head<3>())), 1e-3);
      }
    EXPECT_GT(hand, S * S / 50) << "sample " << s.index;  // the crop is around the hand
  }
}

TEST(Synth, FixedSeedGivesIdenticalSamplesAndShardFiles) {
  const SynthWorld other(small_options(), 3);
  for (int64_t i : {0, 5, 13})
    expect_same_sample(other.generate(i), samples()[static_cast<size_t>(i)]);
  const SynthWorld reseeded(small_options(), 4);
  EXPECT_NE(reseeded.generate(5).hand_pose, samples()[5].hand_pose);

  SynthRunOptions run;
  run.samples = 6;
  run.seed = 3;
  run.shard_size = 4;
  run.threads = 2;
  const auto a = tmpdir("a"), b = tmpdir("b");
  run_synth(a, small_options(), run);
  run.threads = 1;
  run_synth(b, small_options(), run);
  auto bytes = [](const std::string& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  };
  for (const char* f : {"/shard-00000.h5", "/shard-00001.h5"})
    EXPECT_EQ(bytes(a + f), bytes(b + f)) << f;
  const Dataset ds(a);
  ASSERT_EQ(ds.size(), 6);
  expect_same_sample(ds.get(5), samples()[5]);
  EXPECT_TRUE(sfs::exists(a + "/summary.md"));
  EXPECT_TRUE(sfs::exists(a + "/synth_log.jsonl"));
  {
    // The summary's distribution of hand vertices in the open grippers, from the six samples'
    // counts: the median (the smallest count with half the labels at or below it) and the share
    // of labels a tolerance of 10 and 100 keeps.
    std::vector<int64_t> counts;
    for (int i = 0; i < 6; ++i)
      for (int64_t k : world().hand_points_in_grippers(samples()[static_cast<size_t>(i)]))
        counts.push_back(k);
    std::sort(counts.begin(), counts.end());
    const auto n = static_cast<double>(counts.size());
    auto share = [&](int64_t tol) {
      return 100.0 *
             static_cast<double>(
                 std::count_if(counts.begin(), counts.end(), [&](int64_t k) { return k <= tol; })) /
             n;
    };
    std::ostringstream want;
    want.precision(3);
    want << "median " << counts[static_cast<size_t>(std::ceil(0.5 * n)) - 1];
    const auto md = bytes(a + "/summary.md");
    EXPECT_NE(md.find(want.str() + ", 75 %"), std::string::npos) << md;
    std::ostringstream keep;
    keep.precision(3);
    keep << "would keep: " << share(10) << " / ";
    EXPECT_NE(md.find(keep.str()), std::string::npos) << md;
    std::ostringstream last;
    last.precision(3);
    last << " / " << share(100) << " %";
    EXPECT_NE(md.find(last.str()), std::string::npos) << md;
  }

  // A damaged leftover shard is regenerated; the intact one is kept; the result is unchanged.
  const std::string good1 = bytes(a + "/shard-00001.h5");
  std::ofstream(a + "/shard-00001.h5", std::ios::binary) << good1.substr(0, good1.size() / 3);
  run_synth(a, small_options(), run);
  EXPECT_EQ(bytes(a + "/shard-00001.h5"), good1);
}

// Two ranks (run one after the other: they do not talk) write the shards, manifest and summary
// of one process; the manifest appears only once the last rank is done.
TEST(Synth, ParallelRanksWriteTheDatasetOfOneProcess) {
  SynthRunOptions run;
  run.samples = 5;
  run.seed = 3;
  run.shard_size = 2;  // shards 0, 1, 2 (the last of 1 sample): rank 0 writes 0 and 2
  run.threads = 1;
  const auto one = tmpdir("one_process"), par = tmpdir("two_ranks");
  run_synth(one, small_options(), run);
  run.world = 2;
  run.rank = 1;
  run_synth(par, small_options(), run);
  EXPECT_FALSE(sfs::exists(par + "/manifest.json"));
  EXPECT_TRUE(sfs::exists(par + "/synth_part.rank-1-of-2.json"));
  EXPECT_NE(test::error_of([&] { Dataset d(par); }).find("has not finished"), std::string::npos);
  EXPECT_TRUE(sfs::exists(par + "/shard-00001.h5"));
  EXPECT_FALSE(sfs::exists(par + "/shard-00000.h5"));
  run.rank = 0;
  run_synth(par, small_options(), run);
  auto bytes = [](const std::string& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  };
  for (const char* f : {"/shard-00000.h5", "/shard-00001.h5", "/shard-00002.h5"})
    EXPECT_EQ(bytes(one + f), bytes(par + f)) << f;
  EXPECT_EQ(nlohmann::json::parse(bytes(one + "/manifest.json")),
            nlohmann::json::parse(bytes(par + "/manifest.json")));
  // The summary agrees but for the line saying how the samples were made.
  const auto without_timing = [](const std::string& md) {
    std::string out;
    std::istringstream in(md);
    for (std::string line; std::getline(in, line);)
      if (line.rfind("- generated ", 0) != 0) out += line + "\n";
    return out;
  };
  EXPECT_EQ(without_timing(bytes(one + "/summary.md")), without_timing(bytes(par + "/summary.md")));
  EXPECT_NE(bytes(par + "/summary.md").find("2 ranks"), std::string::npos);
  EXPECT_EQ(Dataset(par).size(), 5);
  // A rank run again keeps its shards and merges again; the result is unchanged.
  const auto manifest = bytes(par + "/manifest.json");
  run.rank = 1;
  run_synth(par, small_options(), run);
  EXPECT_EQ(bytes(par + "/manifest.json"), manifest);
  // A part from another run (another seed) is not merged: its rank must redo it.
  run.seed = 4;
  run.rank = 0;
  run_synth(par, small_options(), run);
  EXPECT_FALSE(sfs::exists(par + "/manifest.json"));
  // Every rank killed before it finished: the folder holds shards but no finished part, and is
  // still refused, never read as the subset of shards that happen to be there.
  const auto killed = tmpdir("two_ranks_killed");
  begin_rank(killed, "synth", 0, 2, "synth", "a run");
  begin_rank(killed, "synth", 1, 2, "synth", "a run");
  sfs::copy_file(par + "/shard-00000.h5", killed + "/shard-00000.h5");
  EXPECT_NE(test::error_of([&] { Dataset d(killed); }).find("has not finished"), std::string::npos);
  std::string waiting;
  EXPECT_FALSE(read_rank_parts(killed, "synth", 2, "a run", waiting));
  EXPECT_EQ(waiting, "rank 0 has not finished");
  // Out-of-range ranks are refused by name.
  run.rank = 2;
  EXPECT_THROW(run_synth(par, small_options(), run), Error);
}

// --- HOGraspNet: a fixture in the official layout built from synthetic samples -------------
// The layout as the dataset ships it (data kind first): labeling_data/[seq]/trial_[k]/annotation,
// source_data/[seq]/trial_[k]/{rgb,depth}, source_augmented/[seq]/trial_[k]/{rgb_crop,rgb_aug,
// depth_crop}, extra_data/[seq]/trial_[k]/{hand_mask,obj_mask}.

constexpr int kFullW = 1920, kFullH = 1080;

struct FixtureFrame {
  std::string seq;
  int trial = 0;
  std::string cam = "mas", side = "right", drop_field;
  Eigen::Vector2d hand_at{960, 540};  // full-image pixel the hand's keypoint box is centred on
  bool full = true, cropped = false;  // write source_data / source_augmented
  bool hand_mask = false;
};

FixtureFrame fixture(const std::string& seq, int trial, const std::string& cam,
                     const std::string& side = "right") {
  FixtureFrame f;
  f.seq = seq;
  f.trial = trial;
  f.cam = cam;
  f.side = side;
  return f;
}

// The full frame's pixels: smooth (so JPEG re-encoding of a crop changes them little) and
// position-dependent (so a shifted crop is caught). Depth in mm, varying in steps of 4 px.
uint8_t full_rgb(int x, int y, int c) {
  return static_cast<uint8_t>(c == 0 ? x / 8 : c == 1 ? y / 5 : (x + y) / 12);
}
uint16_t full_depth_mm(int x, int y) {
  return static_cast<uint16_t>(400 + (x / 4 + y / 4) % 64);
}

// The hand of `s` in camera coordinates, and 21 of its vertices as "keypoints".
std::vector<Vector3d> hand_in_camera(const Sample& s) {
  std::vector<Vector3d> v;
  for (size_t i = 0; i < s.hand_vertices.size() / 3; ++i) {
    const Vector3d w(s.hand_vertices[3 * i], s.hand_vertices[3 * i + 1],
                     s.hand_vertices[3 * i + 2]);
    v.push_back((s.T_cam_wrist * w.homogeneous()).head<3>());
  }
  return v;
}

// Intrinsics that put the hand's keypoint box (~150 px) centred on `at` in a 1920x1080 frame.
render::Intrinsics fixture_camera(const Sample& s, const Eigen::Vector2d& at) {
  const auto v = hand_in_camera(s);
  Eigen::Vector2d lo(1e9, 1e9), hi(-1e9, -1e9);
  for (size_t k = 0; k < 21; ++k) {
    const Vector3d& x = v[k * 37];
    lo = lo.cwiseMin(x.head<2>() / x.z());
    hi = hi.cwiseMax(x.head<2>() / x.z());
  }
  render::Intrinsics c;
  c.fx = c.fy = 150.0 / (hi - lo).maxCoeff();
  const Eigen::Vector2d mid = 0.5 * (lo + hi);
  c.cx = at.x() - c.fx * mid.x();
  c.cy = at.y() - c.fy * mid.y();
  c.width = kFullW;
  c.height = kFullH;
  return c;
}

std::vector<Eigen::Vector2d> fixture_keypoints(const Sample& s, const render::Intrinsics& c) {
  const auto v = hand_in_camera(s);
  std::vector<Eigen::Vector2d> kp;
  for (size_t k = 0; k < 21; ++k) kp.push_back(c.project(v[k * 37]));
  return kp;
}

// The cropped release's box, derived here from the rule in the dataset's loader (independently
// of data::hograspnet_crop): centre of the keypoints' min/max, 640x480, shifted inside.
std::array<int, 2> expected_box(const std::vector<Eigen::Vector2d>& kp) {
  double xmin = 1e9, xmax = -1e9, ymin = 1e9, ymax = -1e9;
  for (const auto& p : kp) {
    xmin = std::min(xmin, p.x()), xmax = std::max(xmax, p.x());
    ymin = std::min(ymin, p.y()), ymax = std::max(ymax, p.y());
  }
  double x0 = (xmin + xmax) / 2 - 320, y0 = (ymin + ymax) / 2 - 240;
  x0 = x0 < 0 ? 0 : x0 + 640 > kFullW ? kFullW - 640 : x0;
  y0 = y0 < 0 ? 0 : y0 + 480 > kFullH ? kFullH - 480 : y0;
  return {static_cast<int>(std::floor(x0)), static_cast<int>(std::floor(y0))};
}

void write_jpg(const sfs::path& path, int x0, int y0, int w, int h) {
  sfs::create_directories(path.parent_path());
  std::vector<uint8_t> rgb(static_cast<size_t>(w * h * 3));
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int c = 0; c < 3; ++c)
        rgb[static_cast<size_t>((y * w + x) * 3 + c)] = full_rgb(x0 + x, y0 + y, c);
  ASSERT_NE(stbi_write_jpg(path.string().c_str(), w, h, 3, rgb.data(), 95), 0);
}

void write_depth(const sfs::path& path, int x0, int y0, int w, int h) {
  sfs::create_directories(path.parent_path());
  std::vector<uint16_t> d(static_cast<size_t>(w * h));
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) d[static_cast<size_t>(y * w + x)] = full_depth_mm(x0 + x, y0 + y);
  test::write_png16(path.string(), w, h, d);
}

// Writes sample `s` as one HOGraspNet frame (world frame != wrist frame, lengths in mm).
void write_frame(const std::string& root, const FixtureFrame& ff, const Sample& s) {
  using nlohmann::json;
  // World frame: an arbitrary rigid transform of the wrist frame.
  const Vector3d w(0.3, -0.2, 0.5);
  Eigen::Isometry3d T_world_wrist = Eigen::Isometry3d::Identity();
  T_world_wrist.linear() = Eigen::AngleAxisd(w.norm(), w.normalized()).toRotationMatrix();
  T_world_wrist.translation() = Vector3d(0.1, -0.05, 0.3);
  const Matrix4d T_world_obj = T_world_wrist.matrix() * s.T_wrist_obj;
  const Matrix4d T_cam_world = s.T_cam_wrist * T_world_wrist.inverse().matrix();
  const sfs::path rel = sfs::path(ff.seq) / ("trial_" + std::to_string(ff.trial));
  const std::string frame = ff.cam + "_0";
  const auto cam = fixture_camera(s, ff.hand_at);
  const auto kp = fixture_keypoints(s, cam);
  json j;
  j["actor"] = {{"id", 1}, {"sex", "F"}, {"age", 30}, {"height", 165}, {"handsize", 17}};
  j["images"] = {
      {"width", kFullW}, {"height", kFullH}, {"file_name", frame + ".jpg"}, {"frame_num", 0}};
  j["object"] = {{"id", 7}, {"name", "mug"}};
  json K = json::array(), E = json::array(), M = json::array();
  const Eigen::Matrix3d Km = cam.K();
  for (int r = 0; r < 3; ++r) K.push_back({Km(r, 0), Km(r, 1), Km(r, 2)});
  for (int r = 0; r < 3; ++r)
    E.push_back(
        {T_cam_world(r, 0), T_cam_world(r, 1), T_cam_world(r, 2), 1000 * T_cam_world(r, 3)});
  for (int r = 0; r < 4; ++r)
    M.push_back({T_world_obj(r, 0), T_world_obj(r, 1), T_world_obj(r, 2),
                 (r < 3 ? 1000.0 : 1.0) * T_world_obj(r, 3)});
  j["calibration"] = {{"error", 0.5}, {"intrinsic", K}, {"extrinsic", E}};
  json pts = json::array(), j3 = json::array();
  for (const auto& p : kp) pts.push_back({p.x(), p.y()}), j3.push_back({0.0, 0.0, 0.0});
  j["annotations"] = {{{"class_id", s.class_id}, {"class_name", "Medium Wrap"}, {"data", pts}}};
  const Eigen::AngleAxisd aa(T_world_wrist.linear());
  const Vector3d rot = aa.angle() * aa.axis();
  j["Mesh"] = {{{"class_id", s.class_id},
                {"class_name", "Medium Wrap"},
                {"object_name", "mug"},
                {"object_file", "07_mug.obj"},
                {"object_mat", M},
                {"mano_side", ff.side},
                {"mano_trans", {{rot.x(), rot.y(), rot.z()}}},
                {"mano_pose", {std::vector<double>(s.hand_pose.begin(), s.hand_pose.end())}},
                {"mano_betas", {std::vector<double>(s.hand_shape.begin(), s.hand_shape.end())}}}};
  const Vector3d root_mm = 1000 * T_world_wrist.translation();
  j["hand"] = {{"mano_scale", 1.0},
               {"mano_xyz_root", {{root_mm.x(), root_mm.y(), root_mm.z()}}},
               {"3D_pose_per_cam", j3},
               {"projected_2D_pose_per_cam", pts}};
  j["contact"] = std::vector<double>(s.contact.begin(), s.contact.end());
  if (!ff.drop_field.empty()) j.erase(ff.drop_field);
  const auto ann = sfs::path(root) / "labeling_data" / rel / "annotation" / ff.cam;
  sfs::create_directories(ann);
  std::ofstream(ann / (frame + ".json"), std::ios::binary) << "\xEF\xBB\xBF" << j.dump();
  if (ff.full) {
    const auto src = sfs::path(root) / "source_data" / rel;
    write_jpg(src / "rgb" / ff.cam / (frame + ".jpg"), 0, 0, kFullW, kFullH);
    write_depth(src / "depth" / ff.cam / (frame + ".png"), 0, 0, kFullW, kFullH);
  }
  if (ff.cropped) {
    const auto box = expected_box(kp);
    const auto aug = sfs::path(root) / "source_augmented" / rel;
    write_jpg(aug / "rgb_crop" / ff.cam / (frame + ".jpg"), box[0], box[1], 640, 480);
    write_jpg(aug / "rgb_aug" / ff.cam / (frame + ".jpg"), box[0], box[1], 640, 480);
    write_depth(aug / "depth_crop" / ff.cam / (frame + ".png"), box[0], box[1], 640, 480);
  }
  if (ff.hand_mask) {
    // A full-frame pseudo mask: the hand's keypoint box, 255 inside.
    const auto path =
        sfs::path(root) / "extra_data" / rel / "hand_mask" / ff.cam / (frame + ".png");
    sfs::create_directories(path.parent_path());
    std::vector<uint8_t> m(static_cast<size_t>(kFullW * kFullH), 0);
    for (int y = 0; y < kFullH; ++y)
      for (int x = 0; x < kFullW; ++x)
        if (std::abs(x - ff.hand_at.x()) < 60 && std::abs(y - ff.hand_at.y()) < 40)
          m[static_cast<size_t>(y * kFullW + x)] = 255;
    ASSERT_NE(stbi_write_png(path.string().c_str(), kFullW, kFullH, 1, m.data(), kFullW), 0);
  }
}

void write_object(const std::string& root, const labels::Primitive& prim) {
  const auto d = sfs::path(root) / "obj_scanned_models" / "07_mug";
  sfs::create_directories(d);
  const auto m = prim.mesh();
  std::ofstream f(d / "07_mug.obj");
  for (Eigen::Index i = 0; i < m.vertices.rows(); ++i)
    f << "v " << 1000 * m.vertices(i, 0) << " " << 1000 * m.vertices(i, 1) << " "
      << 1000 * m.vertices(i, 2) << "\n";
  for (Eigen::Index i = 0; i < m.faces.rows(); ++i)
    f << "f " << m.faces(i, 0) + 1 << " " << m.faces(i, 1) + 1 << " " << m.faces(i, 2) + 1 << "\n";
}

TEST(HOGraspNetLabel, FixtureInTheOfficialLayoutIsLabelledLikeSynth) {
  const auto root = tmpdir("hogn/data"), out = tmpdir("hogn_out");
  // Sample 1 is a Medium Wrap grasp; the second camera views it from sample 9's viewpoint.
  const Sample& s = samples()[1];
  const auto& prim = world().instances()[static_cast<size_t>(s.object_instance)].shape;
  Sample s2 = s;
  s2.T_cam_wrist = samples()[9].T_cam_wrist;
  write_object(root, prim);
  const std::string a = "20230101_S01_obj_07_grasp_03", b = "20230102_S02_obj_07_grasp_03";
  write_frame(root, fixture(a, 0, "mas"), s);
  write_frame(root, fixture(a, 0, "sub3"), s2);
  write_frame(root, fixture(b, 1, "mas"), s);
  write_frame(root, fixture(b, 1, "sub1", "left"), s);
  sfs::create_directories(root + "/labeling_data/not_a_sequence/trial_0");

  EXPECT_EQ(walk_hograspnet(root).size(), 4u);
  EXPECT_EQ(hograspnet_sequences(root), (std::vector<std::string>{a, b}));
  const hand::ProceduralHand model;
  HOGraspNetLabelOptions o;
  o.split_setup = 2;  // unseen camera: sub3 is the test split, mas the val split
  o.crop_size = 32;
  o.antipodal.num_points = 200;
  const auto rep = label_hograspnet(root, model, out, o);
  EXPECT_EQ(rep.frames, 4);
  EXPECT_EQ(rep.skipped_left, 1);
  EXPECT_EQ(rep.skipped_few_grasps, 0);
  ASSERT_EQ(rep.written, 3);
  EXPECT_EQ(rep.full_images, 3);  // no source_augmented: the full frames

  const Dataset ds(out);
  ASSERT_EQ(ds.size(), rep.written);
  int tests = 0, vals = 0;
  for (int64_t i = 0; i < ds.size(); ++i) {
    const Sample h = ds.get(i);
    tests += h.split == SplitTag::Test;
    vals += h.split == SplitTag::Val;
    EXPECT_EQ(h.class_id, 3);
    EXPECT_EQ(h.image_size[0], kFullW);
    EXPECT_EQ(h.image_size[1], kFullH);
    // Frames recovered through world, camera, mm and the hand model.
    EXPECT_TRUE(h.T_wrist_obj.isApprox(s.T_wrist_obj, 1e-9));
    for (size_t v = 0; v < h.hand_vertices.size(); ++v)
      EXPECT_NEAR(h.hand_vertices[v], s.hand_vertices[v], 2e-6);
    for (size_t g = 0; g < h.T_wrist_grasp.size(); ++g) {
      EXPECT_NE(h.grasp_regions[g][0], h.grasp_regions[g][1]);
      for (const auto& p : jaw_points(h, g)) EXPECT_LT(std::abs(prim.sdf(p)), 1.5e-3);
    }
    // Depth came from the 16-bit PNG in millimetres (the fixture's 400..463 mm pattern).
    const auto nz = std::count_if(h.depth.begin(), h.depth.end(), [](float d) { return d > 0; });
    EXPECT_GT(nz, 0);
    for (float d : h.depth) {
      if (d > 0) {
        EXPECT_GE(d, 0.4f - 1e-6f);
        EXPECT_LE(d, 0.463f + 1e-6f);
      }
    }
  }
  EXPECT_EQ(tests, 1);  // the sub3 frame
  EXPECT_EQ(vals, 2);   // the mas frames

  // A garbled frame is an error naming the file and the field.
  const auto bad = tmpdir("hogn_bad/data");
  write_object(bad, prim);
  FixtureFrame garbled = fixture(a, 0, "mas");
  garbled.drop_field = "contact";
  write_frame(bad, garbled, s);
  try {
    label_hograspnet(bad, model, tmpdir("hogn_bad_out"), o);
    ADD_FAILURE() << "a frame without 'contact' was accepted";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("mas_0.json"), std::string::npos) << m;
    EXPECT_NE(m.find("contact"), std::string::npos) << m;
  }
}

// Every count of two labelling reports is equal.
void expect_same_counts(const HOGraspNetLabelReport& a, const HOGraspNetLabelReport& b) {
  for (auto [x, y] :
       std::vector<std::pair<int64_t, int64_t>>{{a.frames, b.frames},
                                                {a.written, b.written},
                                                {a.skipped_left, b.skipped_left},
                                                {a.skipped_few_grasps, b.skipped_few_grasps},
                                                {a.train, b.train},
                                                {a.val, b.val},
                                                {a.test, b.test},
                                                {a.full_images, b.full_images},
                                                {a.cropped_images, b.cropped_images}})
    EXPECT_EQ(x, y);
}

// Two ranks (one after the other: they do not talk) label the blocks of frames a single process
// labels: the same shard files, manifest and counts; the manifest appears with the last rank.
TEST(HOGraspNetLabel, ParallelRanksWriteTheShardsOfOneProcess) {
  const auto root = tmpdir("hogn_par/data");
  const Sample& s = samples()[1];
  write_object(root, world().instances()[static_cast<size_t>(s.object_instance)].shape);
  const std::string a = "20230101_S01_obj_07_grasp_03", b = "20230102_S02_obj_07_grasp_03";
  write_frame(root, fixture(a, 0, "mas"), s);
  write_frame(root, fixture(a, 0, "sub3"), s);
  write_frame(root, fixture(b, 1, "mas", "left"), s);  // block 1 = {b/mas, b/sub1}: left hands
  write_frame(root, fixture(b, 1, "sub1", "left"), s);
  write_frame(root, fixture(b, 1, "sub2"), s);
  const hand::ProceduralHand model;
  HOGraspNetLabelOptions o;
  o.split_setup = 2;
  o.crop_size = 32;
  o.antipodal.num_points = 200;
  o.shard_size = 2;  // blocks {0,1} {2,3} {4}: block 1 is all left hands, so there is no shard 1
  o.hand_noise = hand_noise("wilor");
  const auto one = tmpdir("hogn_par_one"), par = tmpdir("hogn_par_two");
  const auto single = label_hograspnet(root, model, one, o);
  EXPECT_TRUE(single.manifest_written);
  EXPECT_EQ(single.shards, (std::vector<std::string>{"shard-00000.h5", "shard-00002.h5"}));
  EXPECT_EQ(single.written, 3);
  o.world = 2;
  o.rank = 1;
  const auto r1 = label_hograspnet(root, model, par, o);
  EXPECT_FALSE(r1.manifest_written);
  EXPECT_EQ(r1.frames, 2);  // block 1
  EXPECT_EQ(r1.written, 0);
  EXPECT_NE(test::error_of([&] { Dataset d(par); }).find("has not finished"), std::string::npos);
  o.rank = 0;
  const auto all = label_hograspnet(root, model, par, o);
  ASSERT_TRUE(all.manifest_written);
  expect_same_counts(single, all);
  EXPECT_EQ(all.shards, single.shards);
  auto bytes = [](const std::string& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  };
  for (const auto& f : single.shards) EXPECT_EQ(bytes(one + "/" + f), bytes(par + "/" + f)) << f;
  EXPECT_EQ(nlohmann::json::parse(bytes(one + "/manifest.json")),
            nlohmann::json::parse(bytes(par + "/manifest.json")));
  EXPECT_EQ(Dataset(par).size(), 3);
  // Ranks started with another shard size (other blocks) do not merge with these parts.
  o.shard_size = 3;
  const auto other = label_hograspnet(root, model, par, o);
  EXPECT_FALSE(other.manifest_written);
  EXPECT_FALSE(sfs::exists(par + "/manifest.json"));
}

// A run resumed in the folder of a finished (or killed) one keeps the shards of blocks whose
// frames and options are unchanged — the files themselves, not relabelled copies — relabels the
// rest, and reports the counts of the whole set, as a run from scratch does.
TEST(HOGraspNetLabel, ResumeKeepsFinishedBlocksAndRelabelsChangedOnes) {
  const auto root = tmpdir("hogn_resume/data");
  const Sample& s = samples()[1];
  write_object(root, world().instances()[static_cast<size_t>(s.object_instance)].shape);
  const std::string a = "20230101_S01_obj_07_grasp_03", b = "20230102_S02_obj_07_grasp_03";
  write_frame(root, fixture(a, 0, "mas"), s);
  write_frame(root, fixture(a, 0, "sub3"), s);
  write_frame(root, fixture(b, 1, "mas"), s);
  const hand::ProceduralHand model;
  HOGraspNetLabelOptions o;
  o.split_setup = 2;
  o.crop_size = 32;
  o.antipodal.num_points = 200;
  o.shard_size = 2;  // blocks {a/mas, a/sub3} and {b/mas}
  const auto out = tmpdir("hogn_resume_out");
  const auto first = label_hograspnet(root, model, out, o);
  ASSERT_EQ(first.shards, (std::vector<std::string>{"shard-00000.h5", "shard-00001.h5"}));
  auto bytes = [](const std::string& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  };
  // A shard rewritten by an atomic rename gets a new inode; a kept one keeps its own.
  auto inode = [](const std::string& p) {
    struct stat st {};
    EXPECT_EQ(::stat(p.c_str(), &st), 0) << p;
    return st.st_ino;
  };
  const std::string s0 = out + "/shard-00000.h5", s1 = out + "/shard-00001.h5";
  const std::string shard0 = bytes(s0);
  const auto ino1 = inode(s1);
  // Killed before block 0 was written: only that block is labelled again.
  sfs::remove(s0);
  sfs::remove(out + "/manifest.json");
  const auto resumed = label_hograspnet(root, model, out, o);
  EXPECT_TRUE(resumed.manifest_written);
  EXPECT_EQ(bytes(s0), shard0);
  EXPECT_EQ(inode(s1), ino1);
  expect_same_counts(first, resumed);
  EXPECT_EQ(resumed.shards, first.shards);
  EXPECT_EQ(Dataset(out).size(), first.written);
  // A new frame in block 1 changes its cut of the walk: block 1 is relabelled, block 0 kept.
  write_frame(root, fixture(b, 1, "sub1"), s);
  const auto ino0 = inode(s0);
  const auto grown = label_hograspnet(root, model, out, o);
  EXPECT_EQ(inode(s0), ino0);
  EXPECT_NE(inode(s1), ino1);
  EXPECT_EQ(grown.frames, first.frames + 1);
  EXPECT_EQ(ShardReader(s1).size(), 2);
  // An annotation edited in place (same path; here one byte of white space, so the labels stay
  // valid), or an image rewritten: its block is labelled again, the other kept.
  {
    const auto ann = root + "/labeling_data/" + b + "/trial_1/annotation/mas/mas_0.json";
    std::string text = bytes(ann);
    std::ofstream(ann, std::ios::binary) << text << " ";
    const auto k0 = inode(s0), k1 = inode(s1);
    label_hograspnet(root, model, out, o);
    EXPECT_EQ(inode(s0), k0);
    EXPECT_NE(inode(s1), k1);
    const auto img = root + "/source_data/" + a + "/trial_0/rgb/mas/mas_0.jpg";
    ASSERT_TRUE(sfs::exists(img));
    sfs::last_write_time(img, sfs::last_write_time(img) + std::chrono::seconds(5));
    const auto j0 = inode(s0), j1 = inode(s1);
    label_hograspnet(root, model, out, o);
    EXPECT_NE(inode(s0), j0);
    EXPECT_EQ(inode(s1), j1);
  }
  // Other settings are another dataset: every block is relabelled, whether the setting is in
  // the shards' options (the match radius) or only in the labelling (grasps per frame, crop).
  auto relabels_all = [&](const char* what) {
    const auto i0 = inode(s0), i1 = inode(s1);
    label_hograspnet(root, model, out, o);
    EXPECT_NE(inode(s0), i0) << what;
    EXPECT_NE(inode(s1), i1) << what;
  };
  o.match_radius *= 1.5;
  relabels_all("match_radius");
  o.max_grasps = 3;
  relabels_all("max_grasps");
  EXPECT_LE(ShardReader(s0).read(0).num_grasps(), 3);
  o.crop_size = 24;
  relabels_all("crop_size");
  EXPECT_EQ(Dataset(out).size(), grown.written);
}

// Wrong units and a labelling that keeps nothing are errors naming the file and the option, not
// "0 grasps" or an empty dataset with exit 0.
TEST(HOGraspNetLabel, WrongUnitsAndEmptyResultsAreErrors) {
  const auto root = tmpdir("hogn_units/data");
  const Sample& s = samples()[1];
  write_object(root, world().instances()[static_cast<size_t>(s.object_instance)].shape);
  write_frame(root, fixture("20230101_S01_obj_07_grasp_03", 0, "mas"), s);
  const hand::ProceduralHand model;
  HOGraspNetLabelOptions o;
  o.split_setup = 2;
  o.crop_size = 32;
  o.antipodal.num_points = 200;
  auto error = [&](const std::string& out) {
    return test::error_of([&] { label_hograspnet(root, model, tmpdir(out), o); });
  };
  o.length_unit_m = 1.0;  // millimetre translations read as metres: the wrist 1000x too far
  auto e = error("hogn_units_m");
  EXPECT_NE(e.find("mas_0.json: the wrist is at depth"), std::string::npos) << e;
  EXPECT_NE(e.find("--length-unit 1 m"), std::string::npos) << e;
  o.length_unit_m = 1e-6;  // the other way: the wrist at the camera
  e = error("hogn_units_um");
  EXPECT_NE(e.find("expected 0.05 to 20 m in front of the camera"), std::string::npos) << e;
  // A folder with the sequence pattern but numbers too long for an int is an error naming it
  // (neither a bare "stoi" nor a silent skip); a folder of another name is not a sequence.
  const auto seqs = tmpdir("hogn_units_seq");
  sfs::create_directories(seqs + "/labeling_data/notes");
  sfs::create_directories(seqs + "/labeling_data/20230101_S01_obj_07_grasp_03");
  EXPECT_EQ(hograspnet_sequences(seqs), (std::vector<std::string>{"20230101_S01_obj_07_grasp_03"}));
  sfs::create_directories(seqs + "/labeling_data/20230101_S99999999999_obj_07_grasp_03");
  e = test::error_of([&] { hograspnet_sequences(seqs); });
  EXPECT_EQ(e,
            "20230101_S99999999999_obj_07_grasp_03: the subject number '99999999999' is not a "
            "number of at most 9 digits");
  o.length_unit_m = 1e-3;
  o.min_grasps = 100000;  // every frame skipped
  e = error("hogn_units_empty");
  EXPECT_NE(e.find("no frame was labelled: of 1 frames, 0 are left hands and 1 had fewer"),
            std::string::npos)
      << e;
  EXPECT_FALSE(sfs::exists(tmpdir("hogn_units_empty") + "/manifest.json"));
}

// One field in other units than the rest of its frame, which the depth and reach checks let
// through: each is an error naming the fields (it was a frame skipped as "too few grasps", or
// labelled wrongly). And depth that cannot be right: a frame of 65535 counts (65.5 m at mm), a
// unit of 1e30.
TEST(HOGraspNetLabel, FieldsInOtherUnitsThanTheRestAreErrorsNamingThem) {
  const Sample& s = samples()[1];
  const hand::ProceduralHand model;
  HOGraspNetLabelOptions o;
  o.split_setup = 2;
  o.crop_size = 32;
  o.antipodal.num_points = 200;
  const std::string ann_rel =
      "/labeling_data/20230101_S01_obj_07_grasp_03/trial_0/annotation/mas/mas_0.json";
  // A fresh root with the frame, its annotation edited by `edit`.
  const auto root_with = [&](const std::string& name,
                             const std::function<void(nlohmann::json&)>& edit) {
    const auto root = tmpdir("hogn_mixed_" + name + "/data");
    write_object(root, world().instances()[static_cast<size_t>(s.object_instance)].shape);
    write_frame(root, fixture("20230101_S01_obj_07_grasp_03", 0, "mas"), s);
    std::ifstream in(root + ann_rel, std::ios::binary);
    std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    auto j = nlohmann::json::parse(text.substr(3));  // after the BOM
    edit(j);
    std::ofstream(root + ann_rel, std::ios::binary) << j.dump();
    return root;
  };
  const auto error = [&](const std::string& root) {
    return test::error_of([&] { label_hograspnet(root, model, root + "_out", o); });
  };
  // The unedited frame labels (so what follows fails for the edit alone).
  EXPECT_NO_THROW(label_hograspnet(root_with("none", [](nlohmann::json&) {}), model,
                                   tmpdir("hogn_mixed_none_out"), o));
  // The hand's root in metres (the rest in mm): the hand moves off its keypoints.
  auto e = error(root_with("root_m", [](nlohmann::json& j) {
    for (auto& x : j["hand"]["mano_xyz_root"][0]) x = x.get<double>() / 1000;
  }));
  EXPECT_NE(e.find("mas_0.json: the hand (Mesh[0].mano_* and hand.mano_xyz_root"),
            std::string::npos)
      << e;
  EXPECT_NE(e.find("px from its 2-D keypoints (hand.projected_2D_pose_per_cam)"), std::string::npos)
      << e;
  // The object's translation in metres: it leaves the hand's contacts.
  e = error(root_with("object_m", [](nlohmann::json& j) {
    for (int r = 0; r < 3; ++r) {
      auto& x = j["Mesh"][0]["object_mat"][r][3];
      x = x.get<double>() / 1000;
    }
  }));
  EXPECT_NE(e.find("mas_0.json: the object (Mesh[0].object_mat, 07_mug.obj) is "),
            std::string::npos)
      << e;
  EXPECT_NE(e.find("m from the nearest hand vertex the contact map puts in contact"),
            std::string::npos)
      << e;
  // A negative calibration residual, and a second mesh entry.
  e = error(root_with("calib", [](nlohmann::json& j) { j["calibration"]["error"] = -1; }));
  EXPECT_NE(e.find("field 'calibration.error': is -1; a calibration residual is at least 0"),
            std::string::npos)
      << e;
  e = error(root_with("two_meshes", [](nlohmann::json& j) { j["Mesh"].push_back(j["Mesh"][0]); }));
  EXPECT_NE(e.find("field 'Mesh': expected an array of one entry (one hand and object per "
                   "frame), got 2 entries"),
            std::string::npos)
      << e;
  // Depth of 65535 counts everywhere: 65.5 m at millimetres.
  const auto saturated = root_with("depth_65535", [](nlohmann::json&) {});
  const auto depth_png =
      saturated + "/source_data/20230101_S01_obj_07_grasp_03/trial_0/depth/mas/mas_0.png";
  ASSERT_TRUE(sfs::exists(depth_png));
  test::write_png16(depth_png, kFullW, kFullH,
                    std::vector<uint16_t>(static_cast<size_t>(kFullW * kFullH), 65535));
  e = error(saturated);
  EXPECT_NE(e.find("mas_0.png (with --depth-unit 0.001 m): depth 65.535"), std::string::npos) << e;
  EXPECT_NE(e.find("wrong units?"), std::string::npos) << e;
  // A depth unit that is no length unit.
  o.depth_unit_m = 1e30;
  e = error(root_with("unit", [](nlohmann::json&) {}));
  EXPECT_NE(e.find("label-hograspnet --depth-unit: must be in [1e-06, 1] metres per unit"),
            std::string::npos)
      << e;
}

// Expects `f` to throw an hgf::Error whose message contains every one of `parts`.
void expect_error(const std::function<void()>& f, const std::vector<std::string>& parts) {
  const std::string m = test::error_of(f);
  EXPECT_FALSE(m.empty()) << "no error";
  for (const auto& p : parts) EXPECT_NE(m.find(p), std::string::npos) << m;
}

TEST(HOGraspNetLabel, MissingKindsAndTheSequenceFirstLayoutAreNamed) {
  const Sample& s = samples()[1];
  // Annotations only: no image source at all.
  const auto only_ann = tmpdir("hogn_noimg/data");
  FixtureFrame ff = fixture("20230101_S01_obj_07_grasp_03", 0, "mas");
  ff.full = false;
  write_frame(only_ann, ff, s);
  expect_error([&] { walk_hograspnet(only_ann); }, {"source_data", "source_augmented"});
  // Full frames only, but the crops asked for.
  const auto full_only = tmpdir("hogn_fullonly/data");
  write_frame(full_only, fixture("20230101_S01_obj_07_grasp_03", 0, "mas"), s);
  EXPECT_EQ(walk_hograspnet(full_only, ImageSource::Full).size(), 1u);
  expect_error([&] { walk_hograspnet(full_only, ImageSource::Crop); },
               {"source_augmented", "--images crop"});
  // The sequence-first tree of earlier descriptions: labeling_data is missing, and we say why.
  const auto old = tmpdir("hogn_old/data");
  sfs::create_directories(old + "/20230101_S01_obj_07_grasp_03/trial_0/labeling_data/annotation");
  expect_error([&] { walk_hograspnet(old); }, {"labeling_data", "sequence first"});
  EXPECT_THROW(parse_image_source("crops"), Error);
}

// The cropped release: the same frames read from source_augmented's 640x480 crops give the same
// camera (principal point shifted by the box corner), the same pixels and the same labels as the
// full frames, including boxes clamped at the image border.
TEST(HOGraspNetLabel, CroppedReleaseAgreesWithTheFullFrames) {
  const auto root = tmpdir("hogn_crop/data");
  const Sample& s = samples()[1];
  const auto& prim = world().instances()[static_cast<size_t>(s.object_instance)].shape;
  write_object(root, prim);
  const std::string seq = "20230101_S01_obj_07_grasp_03";
  struct Case {
    std::string cam;
    Eigen::Vector2d at;
    std::array<int, 2> box;  // expected corner; -1 = unclamped (check the formula only)
  };
  const std::vector<Case> cases = {{"mas", {900.3, 500.7}, {-1, -1}},
                                   {"sub1", {120, 90}, {0, 0}},  // clamped left and top
                                   {"sub2", {1820, 1000}, {kFullW - 640, kFullH - 480}}};
  for (const auto& c : cases) {
    FixtureFrame ff = fixture(seq, 0, c.cam);
    ff.hand_at = c.at;
    ff.cropped = true;
    ff.hand_mask = true;
    write_frame(root, ff, s);
  }
  const hand::ProceduralHand model;
  HOGraspNetLabelOptions o;
  o.crop_size = 48;
  o.antipodal.num_points = 200;
  auto label = [&](ImageSource images, const std::string& name) {
    o.images = images;
    const auto out = tmpdir(name);
    const auto rep = label_hograspnet(root, model, out, o);
    EXPECT_EQ(rep.written, 3);
    EXPECT_EQ(rep.cropped_images, images == ImageSource::Full ? 0 : 3);
    const Dataset ds(out);
    std::vector<Sample> v;
    for (int64_t i = 0; i < ds.size(); ++i) v.push_back(ds.get(i));
    return v;
  };
  const auto full = label(ImageSource::Full, "hogn_crop_full");
  const auto crop = label(ImageSource::Auto, "hogn_crop_auto");  // the official preference
  const auto aug = label(ImageSource::Aug, "hogn_crop_aug");
  ASSERT_EQ(full.size(), 3u);
  ASSERT_EQ(crop.size(), 3u);
  for (size_t i = 0; i < full.size(); ++i) {
    const Sample &F = full[i], &C = crop[i];
    const auto& c = cases[i];  // the walk is sorted by path: mas, sub1, sub2
    const auto box = expected_box(fixture_keypoints(s, fixture_camera(s, c.at)));
    if (c.box[0] >= 0) {
      EXPECT_EQ(box, c.box) << c.cam;
    }
    EXPECT_EQ(C.image_size[0], 640);
    EXPECT_EQ(C.image_size[1], 480);
    // A hand vertex projected with the shifted intrinsics lands where the full-image projection
    // minus the box offset lands.
    double worst = 0;
    for (const auto& x : hand_in_camera(s)) {
      const Eigen::Vector3d pf = F.K * x, pc = C.K * x;
      const Eigen::Vector2d uf = pf.head<2>() / pf.z(), uc = pc.head<2>() / pc.z();
      worst = std::max(worst, (uf - Eigen::Vector2d(box[0], box[1]) - uc).norm());
    }
    EXPECT_LT(worst, 0.5) << c.cam;
    EXPECT_NEAR(C.crop_box[0] + box[0], F.crop_box[0], 1e-9) << c.cam;
    EXPECT_NEAR(C.crop_box[1] + box[1], F.crop_box[1], 1e-9) << c.cam;
    EXPECT_NEAR(C.crop_box[2], F.crop_box[2], 1e-9) << c.cam;
    // Same pixels: depth exactly (lossless PNG, nearest neighbour), RGB up to JPEG re-encoding,
    // the full-frame mask cropped through the shifted box.
    EXPECT_EQ(C.depth, F.depth) << c.cam;
    EXPECT_EQ(C.mask, F.mask) << c.cam;
    EXPECT_GT(std::count(C.mask.begin(), C.mask.end(), uint8_t{1}), 0) << c.cam;
    double diff = 0;
    for (size_t k = 0; k < C.rgb.size(); ++k) diff += std::abs(int(C.rgb[k]) - int(F.rgb[k]));
    EXPECT_LT(diff / static_cast<double>(C.rgb.size()), 3.0) << c.cam;
    EXPECT_EQ(aug[i].rgb.size(), C.rgb.size());
    // Same labels.
    EXPECT_EQ(C.T_wrist_grasp.size(), F.T_wrist_grasp.size());
    EXPECT_TRUE(C.T_cam_wrist.isApprox(F.T_cam_wrist, 1e-12));
  }
  // A crop of the wrong size names the file.
  const auto bad = tmpdir("hogn_crop_bad/data");
  write_object(bad, prim);
  FixtureFrame ff = fixture(seq, 0, "mas");
  ff.cropped = true;
  write_frame(bad, ff, s);
  const auto crop_path =
      sfs::path(bad) / "source_augmented" / seq / "trial_0" / "rgb_crop" / "mas" / "mas_0.jpg";
  write_jpg(crop_path, 0, 0, 320, 240);
  o.images = ImageSource::Crop;
  expect_error([&] { label_hograspnet(bad, model, tmpdir("hogn_crop_bad_out"), o); },
               {"mas_0.jpg", "320x240", "640x480"});
}

// Why eval counts the training objects of a split (data/objects.hpp): two catalogues of one seed
// and different sizes share the first family's first instances, since that family's draws
// start the catalogue's random stream whatever the size, and no other object. Brute force over
// every pair of instances of --instances 12 and 48 (the bundled model's two datasets).
TEST(Synth, CataloguesOfOneSeedShareOnlyTheFirstFamilysFirstInstances) {
  auto o12 = small_options(), o48 = small_options();
  o12.instances_per_family = 12;
  o48.instances_per_family = 48;
  const SynthWorld w12(o12, 7), w48(o48, 7);
  ASSERT_EQ(w12.instances().size(), 8u * 12u);
  ASSERT_EQ(w48.instances().size(), 8u * 48u);
  auto same = [](const ObjectInstance& a, const ObjectInstance& b) {
    return a.family == b.family && a.shape.kind == b.shape.kind && a.shape.dims == b.shape.dims;
  };
  std::vector<std::pair<int, int>> shared;  // (k in 12, k in 48)
  for (const auto& a : w12.instances())
    for (const auto& b : w48.instances())
      if (same(a, b)) shared.emplace_back(a.id, b.id);
  ASSERT_EQ(shared.size(), 12u);
  for (int k = 0; k < 12; ++k) {
    EXPECT_EQ(shared[static_cast<size_t>(k)], std::make_pair(k, k));  // family 0, k = k
    const auto& b = w48.instances()[static_cast<size_t>(k)];
    EXPECT_EQ(b.split, SplitTag::Train);  // the 12-catalogue's val (9) and test (10, 11) too
  }
  EXPECT_EQ(w12.instances()[10].split, SplitTag::Test);
  // A sample's ObjectId is its instance's family and solid (what eval compares across datasets).
  const auto x = w48.generate(8);  // class = index mod 8: a handle
  const auto& inst = w48.instances()[static_cast<size_t>(x.object_instance)];
  const ObjectId want{inst.family,
                      {static_cast<double>(inst.shape.kind), inst.shape.dims.x(),
                       inst.shape.dims.y(), inst.shape.dims.z()}};
  EXPECT_EQ(x.object_id(), want);
  EXPECT_EQ(x.object_family, 0);
  // Another seed shares nothing.
  const SynthWorld w8(o12, 8);
  for (const auto& a : w8.instances())
    for (const auto& b : w48.instances()) EXPECT_FALSE(same(a, b)) << a.id << " " << b.id;
}

}  // namespace
}  // namespace hgf::data
