// The synthetic benchmark and the HOGraspNet labeller. Labels are checked against the analytic
// object (primitive SDFs, themselves tested against brute force in test_dataset.cpp), rendering
// against back-projection onto that object, determinism by comparing whole samples and files.
#include <gtest/gtest.h>

#include <ATen/ATen.h>
#include <stb/stb_image_write.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>

#include "core/error.hpp"
#include "data/hograspnet_label.hpp"
#include "data/sample_checks.hpp"
#include "data/shard.hpp"
#include "data/synth.hpp"
#include "hand/mano.hpp"
#include "hand/procedural.hpp"
#include "render/camera.hpp"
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

  // A damaged leftover shard is regenerated; the intact one is kept; the result is unchanged.
  const std::string good1 = bytes(a + "/shard-00001.h5");
  std::ofstream(a + "/shard-00001.h5", std::ios::binary) << good1.substr(0, good1.size() / 3);
  run_synth(a, small_options(), run);
  EXPECT_EQ(bytes(a + "/shard-00001.h5"), good1);
}

// --- HOGraspNet: a fixture in the official layout built from synthetic samples -------------

// Writes sample `s` as one HOGraspNet frame (world frame != wrist frame, lengths in mm).
void write_frame(const std::string& root, const std::string& seq, int trial, const std::string& cam,
                 const Sample& s, const std::string& side, const std::string& drop_field = "") {
  using nlohmann::json;
  // World frame: an arbitrary rigid transform of the wrist frame.
  const Vector3d w(0.3, -0.2, 0.5);
  Eigen::Isometry3d T_world_wrist = Eigen::Isometry3d::Identity();
  T_world_wrist.linear() = Eigen::AngleAxisd(w.norm(), w.normalized()).toRotationMatrix();
  T_world_wrist.translation() = Vector3d(0.1, -0.05, 0.3);
  const Matrix4d T_world_obj = T_world_wrist.matrix() * s.T_wrist_obj;
  const Matrix4d T_cam_world = s.T_cam_wrist * T_world_wrist.inverse().matrix();
  const auto t = sfs::path(root) / seq / ("trial_" + std::to_string(trial));
  const std::string frame = cam + "_0";
  json j;
  j["actor"] = {{"id", 1}, {"sex", "F"}, {"age", 30}, {"height", 165}, {"handsize", 17}};
  j["images"] = {{"width", s.image_size[0]},
                 {"height", s.image_size[1]},
                 {"file_name", frame + ".jpg"},
                 {"frame_num", 0}};
  j["object"] = {{"id", 7}, {"name", "mug"}};
  json K = json::array(), E = json::array(), M = json::array();
  for (int r = 0; r < 3; ++r) K.push_back({s.K(r, 0), s.K(r, 1), s.K(r, 2)});
  for (int r = 0; r < 3; ++r)
    E.push_back(
        {T_cam_world(r, 0), T_cam_world(r, 1), T_cam_world(r, 2), 1000 * T_cam_world(r, 3)});
  for (int r = 0; r < 4; ++r)
    M.push_back({T_world_obj(r, 0), T_world_obj(r, 1), T_world_obj(r, 2),
                 (r < 3 ? 1000.0 : 1.0) * T_world_obj(r, 3)});
  j["calibration"] = {{"error", 0.5}, {"intrinsic", K}, {"extrinsic", E}};
  json pts = json::array(), j3 = json::array();
  for (int k = 0; k < 21; ++k) pts.push_back({100.0, 100.0}), j3.push_back({0.0, 0.0, 0.0});
  j["annotations"] = {{{"class_id", s.class_id}, {"class_name", "Medium Wrap"}, {"data", pts}}};
  const Eigen::AngleAxisd aa(T_world_wrist.linear());
  const Vector3d rot = aa.angle() * aa.axis();
  j["Mesh"] = {{{"class_id", s.class_id},
                {"class_name", "Medium Wrap"},
                {"object_name", "mug"},
                {"object_file", "07_mug.obj"},
                {"object_mat", M},
                {"mano_side", side},
                {"mano_trans", {{rot.x(), rot.y(), rot.z()}}},
                {"mano_pose", {std::vector<double>(s.hand_pose.begin(), s.hand_pose.end())}},
                {"mano_betas", {std::vector<double>(s.hand_shape.begin(), s.hand_shape.end())}}}};
  const Vector3d root_mm = 1000 * T_world_wrist.translation();
  j["hand"] = {{"mano_scale", 1.0},
               {"mano_xyz_root", {{root_mm.x(), root_mm.y(), root_mm.z()}}},
               {"3D_pose_per_cam", j3},
               {"projected_2D_pose_per_cam", pts}};
  j["contact"] = std::vector<double>(s.contact.begin(), s.contact.end());
  if (!drop_field.empty()) j.erase(drop_field);
  const auto ann = t / "labeling_data" / "annotation" / cam;
  sfs::create_directories(ann);
  std::ofstream(ann / (frame + ".json"), std::ios::binary) << "\xEF\xBB\xBF" << j.dump();
  const int W = s.image_size[0], H = s.image_size[1];
  const auto rgbd = t / "source_data" / "rgb" / cam;
  sfs::create_directories(rgbd);
  std::vector<uint8_t> rgb(static_cast<size_t>(W * H * 3));
  for (size_t i = 0; i < rgb.size(); ++i) rgb[i] = static_cast<uint8_t>((i / 3) % 251);
  ASSERT_NE(stbi_write_jpg((rgbd / (frame + ".jpg")).string().c_str(), W, H, 3, rgb.data(), 90), 0);
  const auto dd = t / "source_data" / "depth" / cam;
  sfs::create_directories(dd);
  test::write_png16((dd / (frame + ".png")).string(), W, H,
                    std::vector<uint16_t>(static_cast<size_t>(W * H), 432));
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
  write_frame(root, "20230101_S01_obj_07_grasp_03", 0, "mas", s, "right");
  write_frame(root, "20230101_S01_obj_07_grasp_03", 0, "sub3", s2, "right");
  write_frame(root, "20230102_S02_obj_07_grasp_03", 1, "mas", s, "right");
  write_frame(root, "20230102_S02_obj_07_grasp_03", 1, "sub1", s, "left");
  sfs::create_directories(root + "/not_a_sequence/trial_0");

  EXPECT_EQ(walk_hograspnet(root).size(), 4u);
  const hand::ProceduralHand model;
  HOGraspNetLabelOptions o;
  o.split_setup = 2;  // unseen camera: sub3 is the test split
  o.crop_size = 32;
  o.antipodal.num_points = 200;
  const auto rep = label_hograspnet(root, model, out, o);
  EXPECT_EQ(rep.frames, 4);
  EXPECT_EQ(rep.skipped_left, 1);
  EXPECT_EQ(rep.skipped_few_grasps, 0);
  ASSERT_EQ(rep.written, 3);

  const Dataset ds(out);
  ASSERT_EQ(ds.size(), rep.written);
  int tests = 0;
  for (int64_t i = 0; i < ds.size(); ++i) {
    const Sample h = ds.get(i);
    tests += h.split == SplitTag::Test;
    EXPECT_EQ(h.class_id, 3);
    // Frames recovered through world, camera, mm and the hand model.
    EXPECT_TRUE(h.T_wrist_obj.isApprox(s.T_wrist_obj, 1e-9));
    for (size_t v = 0; v < h.hand_vertices.size(); ++v)
      EXPECT_NEAR(h.hand_vertices[v], s.hand_vertices[v], 2e-6);
    for (size_t g = 0; g < h.T_wrist_grasp.size(); ++g) {
      EXPECT_NE(h.grasp_regions[g][0], h.grasp_regions[g][1]);
      for (const auto& p : jaw_points(h, g)) EXPECT_LT(std::abs(prim.sdf(p)), 1.5e-3);
    }
    // Depth came from the 16-bit PNG in millimetres.
    const auto nz = std::count_if(h.depth.begin(), h.depth.end(), [](float d) { return d > 0; });
    EXPECT_GT(nz, 0);
    for (float d : h.depth) {
      if (d > 0) {
        EXPECT_FLOAT_EQ(d, 0.432f);
      }
    }
  }
  EXPECT_EQ(tests, 1);  // the sub3 frame

  // A garbled frame is an error naming the file and the field.
  const auto bad = tmpdir("hogn_bad/data");
  write_object(bad, prim);
  write_frame(bad, "20230101_S01_obj_07_grasp_03", 0, "mas", s, "right", "contact");
  try {
    label_hograspnet(bad, model, tmpdir("hogn_bad_out"), o);
    ADD_FAILURE() << "a frame without 'contact' was accepted";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("mas_0.json"), std::string::npos) << m;
    EXPECT_NE(m.find("contact"), std::string::npos) << m;
  }
}

}  // namespace
}  // namespace hgf::data
