// HOGraspNet per-frame JSON, sequence names and the official splits, on fixtures in the real
// layout written here (BOM-prefixed, as the dataset ships them).
#include "data/hograspnet.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "core/error.hpp"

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
                   ("hgf_hogn_" + std::to_string(::getpid())) / "20230101_S12_obj_07_grasp_09" /
                   "trial_0" / "labeling_data" / "annotation" / "mas";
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
  EXPECT_DOUBLE_EQ(f.joints_3d[20].x(), 20.0);
  ASSERT_EQ(f.contact.size(), 778u);
  EXPECT_DOUBLE_EQ(f.contact[0], 0.75);
  // The sequence folder two levels up names subject, object and grasp.
  const auto seq_dir = std::filesystem::path(path)
                           .parent_path()
                           .parent_path()
                           .parent_path()
                           .parent_path()
                           .parent_path();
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

TEST(HOGraspNet, SequenceNamesScalesAndSplits) {
  EXPECT_THROW(parse_sequence_name("S12_obj_7"), Error);
  EXPECT_DOUBLE_EQ(object_scale(11), 0.1035);
  EXPECT_DOUBLE_EQ(object_scale(1), 1.0);
  EXPECT_THROW(object_scale(31), Error);
  const SequenceId a{"20230101", 74, 10, 23};
  const SequenceId b{"20230101", 3, 1, 1};
  EXPECT_EQ(official_split(0, a, 0, "mas"), Split::Test);
  EXPECT_EQ(official_split(0, a, 1, "mas"), Split::Train);
  EXPECT_EQ(official_split(1, a, 1, "mas"), Split::Test);
  EXPECT_EQ(official_split(1, b, 1, "mas"), Split::Train);
  EXPECT_EQ(official_split(2, b, 1, "sub3"), Split::Test);
  EXPECT_EQ(official_split(3, a, 1, "mas"), Split::Test);
  EXPECT_EQ(official_split(3, b, 1, "mas"), Split::Train);
  EXPECT_EQ(official_split(4, a, 1, "mas"), Split::Test);
  EXPECT_EQ(official_split(4, b, 1, "mas"), Split::Train);
  EXPECT_THROW(official_split(5, a, 0, "mas"), Error);
}

}  // namespace
}  // namespace hgf::data
