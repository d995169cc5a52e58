// HOGraspNet per-frame JSON, sequence names and the official splits, on fixtures in the real
// layout written here (BOM-prefixed, as the dataset ships them).
#include "data/hograspnet.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <utility>

#include "core/error.hpp"
#include "support/errors.hpp"

namespace hgf::data {
namespace {

nlohmann::json frame_json() {
  using nlohmann::json;
  json j;
  j["actor"] = {{"id", 12}, {"sex", "F"}, {"age", 30}, {"height", 165}, {"handsize", 17}};
  j["images"] = {{"width", 1920}, {"height", 1080}, {"file_name", "mas_12.jpg"}, {"frame_num", 12}};
  j["object"] = {{"id", 7}, {"name", "mug"}};
  j["calibration"] = {{"error", 0.8},
                      {"intrinsic", {{900.0, 0.0, 960.0}, {0.0, 901.0, 540.0}, {0.0, 0.0, 1.0}}},
                      {"extrinsic", {{1, 0, 0, 0.1}, {0, 1, 0, 0.2}, {0, 0, 1, 0.3}}}};
  json pts = json::array();
  for (int k = 0; k < 21; ++k) pts.push_back({100.0 + k, 200.0 - k});
  j["annotations"] = {{{"class_id", 9}, {"class_name", "Palmar Pinch"}, {"data", pts}}};
  json pose = json::array(), betas = json::array(), j3 = json::array(), contact = json::array();
  for (int k = 0; k < 45; ++k) pose.push_back(0.01 * k);
  for (int k = 0; k < 10; ++k) betas.push_back(-0.1 * k);
  for (int k = 0; k < 21; ++k) j3.push_back({1.0 * k, 2.0, 3.0});
  for (int k = 0; k < 778; ++k) contact.push_back(k % 2 ? 0.0 : 0.75);
  j["Mesh"] = {{{"class_id", 9},
                {"class_name", "Palmar Pinch"},
                {"object_name", "mug"},
                {"object_file", "07_mug/07_mug.obj"},
                {"object_mat", {{1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, 1, 0}, {0, 0, 0, 1}}},
                {"mano_side", "right"},
                {"mano_trans", {{0.5, -0.2, 0.1}}},
                {"mano_pose", {pose}},
                {"mano_betas", {betas}}}};
  j["hand"] = {{"mano_scale", 1.1},
               {"mano_xyz_root", {{10.0, 20.0, 500.0}}},
               {"3D_pose_per_cam", j3},
               {"projected_2D_pose_per_cam", pts}};
  j["contact"] = contact;
  return j;
}

std::string write_bom(const std::string& name, const std::string& text) {
  const auto dir = std::filesystem::temp_directory_path() /
                   ("hgf_hogn_" + std::to_string(::getpid())) / "labeling_data" /
                   "20230101_S12_obj_07_grasp_09" / "trial_0" / "annotation" / "mas";
  std::filesystem::create_directories(dir);
  const auto p = (dir / name).string();
  std::ofstream(p, std::ios::binary) << "\xEF\xBB\xBF" << text;
  return p;
}

TEST(HOGraspNet, ReadsAFrameWithBom) {
  const auto path = write_bom("mas_12.json", frame_json().dump());
  const auto f = read_hograspnet_frame(path);
  EXPECT_EQ(f.actor_id, 12);
  EXPECT_EQ(f.object_id, 7);
  EXPECT_EQ(f.class_id, 9);
  EXPECT_EQ(f.class_name, "Palmar Pinch");
  EXPECT_DOUBLE_EQ(f.K(0, 2), 960.0);
  EXPECT_DOUBLE_EQ(f.extrinsic(2, 3), 0.3);
  EXPECT_DOUBLE_EQ(f.mano_trans[0], 0.5);  // the global rotation, despite the name
  EXPECT_DOUBLE_EQ(f.mano_pose[44], 0.44);
  EXPECT_DOUBLE_EQ(f.mano_betas[9], -0.9);
  EXPECT_DOUBLE_EQ(f.mano_xyz_root[2], 500.0);
  EXPECT_EQ(f.joints_2d.size(), 21u);
  ASSERT_EQ(f.projected_2d.size(), 21u);
  EXPECT_DOUBLE_EQ(f.projected_2d[20].x(), 120.0);
  EXPECT_DOUBLE_EQ(f.projected_2d[20].y(), 180.0);
  EXPECT_DOUBLE_EQ(f.joints_3d[20].x(), 20.0);
  ASSERT_EQ(f.contact.size(), 778u);
  EXPECT_DOUBLE_EQ(f.contact[0], 0.75);
  // The sequence folder (labeling_data/[seq]/trial_0/annotation/mas/) names subject, object and
  // grasp.
  const auto seq_dir =
      std::filesystem::path(path).parent_path().parent_path().parent_path().parent_path();
  const auto seq = parse_sequence_name(seq_dir.filename().string());
  EXPECT_EQ(seq.subject, 12);
  EXPECT_EQ(seq.object, 7);
  EXPECT_EQ(seq.grasp, 9);
}

TEST(HOGraspNet, MissingOrGarbledFieldsNameTheField) {
  auto expect = [](nlohmann::json j, const std::string& frag) {
    try {
      parse_hograspnet_frame(j.dump(), "frame.json");
      FAIL() << frag;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(frag), std::string::npos) << e.what();
    }
  };
  auto j = frame_json();
  j.erase("Mesh");
  expect(j, "field 'Mesh': missing");
  j = frame_json();
  j["contact"].erase(j["contact"].begin());
  expect(j, "field 'contact': expected 778 numbers, got 777");
  j = frame_json();
  j["contact"][3] = 1.5;
  expect(j, "outside [0, 1]");
  j = frame_json();
  j["annotations"][0]["class_id"] = 34;
  expect(j, "annotations[0].class_id");
  j = frame_json();
  j["Mesh"][0]["mano_pose"][0][3] = "x";
  expect(j, "Mesh[0].mano_pose': expected a number");
  j = frame_json();
  j["hand"]["mano_scale"] = 0;
  expect(j, "hand.mano_scale");
  EXPECT_THROW(parse_hograspnet_frame("\xEF\xBB\xBF{ not json", "bad.json"), Error);
  EXPECT_THROW(read_hograspnet_frame("/nonexistent/x.json"), Error);
}

// The annotation's matrices and hand values get the checks of every pose and hand file: a
// pinhole K read whole, rotations within tolerance (then exact), the last row of a 4x4, MANO
// values of a plausible size.
TEST(HOGraspNet, PosesCamerasAndHandValuesAreChecked) {
  auto expect = [](nlohmann::json j, const std::string& frag) {
    const auto e = test::error_of([&] { parse_hograspnet_frame(j.dump(), "frame.json"); });
    EXPECT_NE(e.find(frag), std::string::npos) << frag << " | " << e;
  };
  auto j = frame_json();
  j["calibration"]["intrinsic"] = {{900.0, 0.0, 0.0}, {0.0, 901.0, 0.0}, {960.0, 540.0, 1.0}};
  expect(j, "calibration.intrinsic': is not a pinhole matrix");  // transposed K
  j = frame_json();
  j["calibration"]["intrinsic"][0][1] = 5.0;  // skew
  expect(j, "is not a pinhole matrix");
  j = frame_json();
  j["calibration"]["intrinsic"][0][2] = 1e7;
  expect(j, "the principal point (1e+07, 540) lies outside the 1920x1080 image");
  j = frame_json();
  j["calibration"]["extrinsic"][0][1] = 1e-3;  // sheared beyond the 1e-4 tolerance
  expect(j, "calibration.extrinsic's rotation block is not a rotation matrix");
  j = frame_json();
  j["calibration"]["extrinsic"] = {{1, 0, 0, 0.1}, {0, 1, 0, 0.2}, {0, 0, -1, 0.3}};  // det -1
  expect(j, "calibration.extrinsic's rotation block is not a rotation matrix");
  j = frame_json();
  j["Mesh"][0]["object_mat"][3] = {0.1, 0, 0, 1};
  expect(j, "Mesh[0].object_mat': the last row must be (0, 0, 0, 1)");
  j = frame_json();
  j["Mesh"][0]["object_mat"][0][0] = 2.0;  // scaled
  expect(j, "Mesh[0].object_mat's rotation block is not a rotation matrix");
  j = frame_json();
  j["Mesh"][0]["mano_pose"][0][7] = 30.0;
  expect(j, "Mesh[0].mano_pose': entry 7 = 30 rad is beyond 2π");
  j = frame_json();
  j["Mesh"][0]["mano_betas"][0][2] = 1e30;
  expect(j, "Mesh[0].mano_betas': entry 2 = 1e+30 is beyond ±10 standard deviations");
  j = frame_json();
  j["hand"]["mano_scale"] = 1e30;
  expect(j, "hand.mano_scale': is 1e+30");
  j = frame_json();
  j["Mesh"][0]["mano_trans"][0][1] = 30.0;  // the global rotation, despite the name
  expect(j, "Mesh[0].mano_trans': value 30 rad is beyond 2π");
  j = frame_json();
  j["hand"]["projected_2D_pose_per_cam"][3][0] = 1e30;
  expect(j,
         "hand.projected_2D_pose_per_cam': keypoint (1e+30, 197) lies more than ten image sizes");
  // Within the tolerance a rotation is made exact, as pose files are.
  j = frame_json();
  j["calibration"]["extrinsic"][0][1] = 1e-6;
  const auto f = parse_hograspnet_frame(j.dump(), "frame.json");
  const Eigen::Matrix3d R = f.extrinsic.leftCols<3>();
  EXPECT_LT((R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-14);
}

TEST(HOGraspNet, SequenceNamesAndScales) {
  EXPECT_THROW(parse_sequence_name("S12_obj_7"), Error);
  // Numbers too long for an int name the folder and field instead of a bare "stoi".
  EXPECT_EQ(test::error_of([] { parse_sequence_name("230905_S99999999999_obj_16_grasp_14"); }),
            "230905_S99999999999_obj_16_grasp_14: the subject number '99999999999' is not a "
            "number of at most 9 digits");
  const auto id = parse_sequence_name("230905_S07_obj_16_grasp_14");
  EXPECT_EQ(id.date, "230905");
  EXPECT_EQ(id.subject, 7);
  EXPECT_EQ(id.object, 16);
  EXPECT_EQ(id.grasp, 14);
  EXPECT_DOUBLE_EQ(object_scale(11), 0.1035);
  EXPECT_DOUBLE_EQ(object_scale(1), 1.0);
  EXPECT_THROW(object_scale(31), Error);
}

std::string seq_name(int subject, int object, int grasp, const std::string& date = "230101") {
  char b[64];
  std::snprintf(b, sizeof b, "%s_S%02d_obj_%02d_grasp_%02d", date.c_str(), subject, object, grasp);
  return b;
}

TEST(HOGraspNet, OfficialSplitsHaveDisjointValidationSets) {
  // s1: 80 subjects with ids 2, 4, ..., 160, listed in reverse: the split goes by position in
  // the sorted list (the first 10 = ids 2..20 val, positions 11..73 = ids 22..146 train, the
  // rest test), not by id.
  std::vector<std::string> names;
  for (int k = 80; k >= 1; --k) names.push_back(seq_name(2 * k, 1, 1));
  const OfficialSplit s1(1, names);
  for (int k = 1; k <= 80; ++k) {
    const SplitTag want = k <= 10 ? SplitTag::Val : k <= 73 ? SplitTag::Train : SplitTag::Test;
    EXPECT_EQ(s1({"230101", 2 * k, 1, 1}, 0, "mas"), want) << "subject " << 2 * k;
  }
  EXPECT_EQ(s1.val_subjects(), (std::vector<int>{2, 4, 6, 8, 10, 12, 14, 16, 18, 20}));
  EXPECT_EQ(s1.test_subjects(), (std::vector<int>{148, 150, 152, 154, 156, 158, 160}));

  // s0: trial 0 is the test split; s2: sub3 test, mas val, the other cameras train.
  const OfficialSplit s0(0, names), s2(2, names);
  const SequenceId any{"230101", 2, 1, 1};
  EXPECT_EQ(s0(any, 0, "mas"), SplitTag::Test);
  EXPECT_EQ(s0(any, 1, "sub3"), SplitTag::Train);
  EXPECT_EQ(s2(any, 0, "sub3"), SplitTag::Test);
  EXPECT_EQ(s2(any, 0, "mas"), SplitTag::Val);
  EXPECT_EQ(s2(any, 0, "sub1"), SplitTag::Train);
  EXPECT_EQ(s2(any, 0, "sub2"), SplitTag::Train);

  // s3 / s4: (object, grasp) pairs in order of first appearance in the sorted sequence list.
  // Sorted by name (same date, subject): obj 01 g 01, obj 01 g 23, obj 02 g 05, obj 03 g 02,
  // obj 05 g 07, obj 08 g 16, obj 08 g 25, obj 09 g 11, obj 10 g 01, obj 13 g 01, obj 14 g 03,
  // obj 15 g 04, obj 17 g 29; a second subject repeats (3, 2).
  const std::vector<std::pair<int, int>> pairs = {{17, 29}, {1, 1},  {2, 5},  {3, 2},  {5, 7},
                                                  {8, 16},  {8, 25}, {9, 11}, {10, 1}, {13, 1},
                                                  {14, 3},  {15, 4}, {1, 23}};
  std::vector<std::string> pn;
  for (const auto& [o, g] : pairs) pn.push_back(seq_name(1, o, g));
  pn.push_back(seq_name(2, 3, 2));
  // s3 test objects 02, 10 -> 11 train pairs in order (1,1) (1,23) (3,2) (5,7) (8,16) (8,25)
  // (9,11) (13,1) (14,3) (15,4) (17,29); val = the first 11/5 = 2.
  const OfficialSplit s3(3, pn);
  EXPECT_EQ(s3.val_pairs(), (std::vector<std::pair<int, int>>{{1, 1}, {1, 23}}));
  EXPECT_EQ(s3({"230101", 1, 2, 5}, 0, "mas"), SplitTag::Test);
  EXPECT_EQ(s3({"230101", 1, 10, 1}, 0, "mas"), SplitTag::Test);
  EXPECT_EQ(s3({"230101", 1, 1, 23}, 0, "mas"), SplitTag::Val);
  EXPECT_EQ(s3({"230101", 1, 3, 2}, 0, "mas"), SplitTag::Train);
  // s4 test grasps 16, 23, 25, 29 -> 9 train pairs (1,1) (2,5) (3,2) (5,7) (9,11) (10,1)
  // (13,1) (14,3) (15,4); val = the first 9/5 = 1.
  const OfficialSplit s4(4, pn);
  EXPECT_EQ(s4.val_pairs(), (std::vector<std::pair<int, int>>{{1, 1}}));
  EXPECT_EQ(s4({"230101", 1, 1, 23}, 0, "mas"), SplitTag::Test);
  EXPECT_EQ(s4({"230101", 1, 8, 16}, 0, "mas"), SplitTag::Test);
  EXPECT_EQ(s4({"230101", 1, 1, 1}, 0, "mas"), SplitTag::Val);
  EXPECT_EQ(s4({"230101", 1, 2, 5}, 0, "mas"), SplitTag::Train);
  EXPECT_THROW(OfficialSplit(5, names), Error);
  EXPECT_THROW(OfficialSplit(1, {"not_a_sequence"}), Error);
}

TEST(HOGraspNet, CropBoxIsCentredOnTheKeypointsAndClampedIntoTheFrame) {
  auto box = [](std::vector<Eigen::Vector2d> kp, int W = 1920, int H = 1080) {
    const auto b = hograspnet_crop(kp, W, H, "test");
    return std::array<int, 4>{b.x0, b.y0, b.width, b.height};
  };
  // Centre of min/max (not of the mean): (500, 400) -> (180, 160); fractional corners truncate.
  EXPECT_EQ(box({{400, 300}, {600, 500}, {420, 310}, {430, 320}}),
            (std::array<int, 4>{180, 160, 640, 480}));
  EXPECT_EQ(box({{400.9, 300.6}, {600.9, 500.6}}), (std::array<int, 4>{180, 160, 640, 480}));
  EXPECT_EQ(box({{10, 20}, {50, 60}}), (std::array<int, 4>{0, 0, 640, 480}));  // top-left
  EXPECT_EQ(box({{1900, 1070}, {1910, 1075}}), (std::array<int, 4>{1280, 600, 640, 480}));
  EXPECT_EQ(box({{100, 100}}, 640, 480), (std::array<int, 4>{0, 0, 640, 480}));  // exact fit
  EXPECT_THROW(box({{100, 100}}, 600, 480), Error);
  EXPECT_THROW(box({}), Error);
}

}  // namespace
}  // namespace hgf::data
