// Deployment inputs: the WiLoR-convention hands JSON in all its pose layouts, intrinsics and
// extrinsics, and one test per malformed input checking the message names file, field and index.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <fstream>

#include "core/error.hpp"
#include "deploy/infer.hpp"
#include "deploy/inputs.hpp"
#include "support/errors.hpp"
#include "support/scratch.hpp"

namespace hgf {
namespace {

nlohmann::json mat(const Eigen::Matrix3d& R) {
  return {{R(0, 0), R(0, 1), R(0, 2)}, {R(1, 0), R(1, 1), R(1, 2)}, {R(2, 0), R(2, 1), R(2, 2)}};
}

nlohmann::json valid_hand() {
  nlohmann::json pose = nlohmann::json::array();
  for (int k = 0; k < 15; ++k)
    pose.push_back(mat(Eigen::AngleAxisd(0.05 * k, Eigen::Vector3d(0, 0, 1)).toRotationMatrix()));
  return {
      {"is_right", true},
      {"box", {100, 120, 300, 330}},
      {"score", 0.9},
      {"global_orient", {mat(Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, 0, 0)).toRotationMatrix())}},
      {"hand_pose", pose},
      {"betas", {0.1, -0.2, 0, 0, 0, 0, 0, 0, 0, 0.3}},
      {"cam_t", {0.05, -0.02, 0.6}}};
}

TEST(DeployInputs, HandsAllPoseLayoutsAgree) {
  nlohmann::json j = {
      {"image_size", {640, 480}}, {"focal_length", 12500.0}, {"hands", {valid_hand()}}};
  const auto a = deploy::parse_hands(j, "hands.json");
  ASSERT_EQ(a.hands.size(), 1u);
  EXPECT_EQ((*a.image_size)[0], 640);
  EXPECT_DOUBLE_EQ(*a.focal_length, 12500.0);
  const auto& h = a.hands[0];
  EXPECT_TRUE(h.right);
  EXPECT_NEAR(Eigen::AngleAxisd(h.global_orient).angle(), 0.4, 1e-12);
  const auto aa = h.pose_axis_angle();
  EXPECT_NEAR(aa[3 * 7 + 2], 0.35, 1e-12);  // joint 7: 0.35 rad about z
  // The same hand with axis-angle layouts (45 flat, 15x3) and a bare 3x3 / axis-angle orient.
  auto flat = valid_hand(), rows = valid_hand();
  flat["hand_pose"] = std::vector<double>(aa.begin(), aa.end());
  flat["global_orient"] = {0.4, 0, 0};
  nlohmann::json r15 = nlohmann::json::array();
  for (int k = 0; k < 15; ++k) r15.push_back({aa[3 * k], aa[3 * k + 1], aa[3 * k + 2]});
  rows["hand_pose"] = r15;
  rows["global_orient"] = valid_hand()["global_orient"][0];
  for (const auto& v : {flat, rows}) {
    const auto b = deploy::parse_hands({{"hands", {v}}}, "x");
    EXPECT_TRUE(b.hands[0].global_orient.isApprox(h.global_orient, 1e-12));
    for (int k = 0; k < 15; ++k)
      EXPECT_TRUE(b.hands[0].hand_pose[k].isApprox(h.hand_pose[k], 1e-12));
  }
  auto left = valid_hand();
  left["is_right"] = 0;
  EXPECT_FALSE(deploy::parse_hands({{"hands", {left}}}, "x").hands[0].right);
}

void expect_error(const nlohmann::json& hand, const std::string& what, bool with_size = false) {
  nlohmann::json j = {{"hands", {valid_hand(), hand}}};
  if (with_size) j["image_size"] = {640, 480};
  try {
    deploy::parse_hands(j, "hands.json");
    ADD_FAILURE() << "no error for " << what;
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
  }
}

TEST(DeployInputs, MalformedHandsNameFieldAndIndex) {
  auto h = valid_hand();
  h.erase("betas");
  expect_error(h, "hands.json: hands[1]: missing field 'betas'");
  h = valid_hand();
  h["betas"] = {1, 2, 3};
  expect_error(h, "hands[1].betas: expected 10 numbers, got 3");
  h = valid_hand();
  h["hand_pose"] = std::vector<double>(44, 0.0);
  expect_error(h,
               "hands[1].hand_pose: expected 15x3x3 rotation matrices, 15x3 or 45 axis-angle "
               "values, got 44");
  h = valid_hand();
  h["hand_pose"][3][1][1] = 2.0;
  expect_error(h, "hands[1].hand_pose[3]: is not a rotation matrix");
  h = valid_hand();
  h["cam_t"] = {0.0, 0.0, std::nan("")};
  expect_error(h, "hands[1].cam_t: entry 2 is NaN");
  h = valid_hand();
  h["cam_t"] = {50, -20, 600};
  expect_error(h, "millimetres given?");
  h = valid_hand();
  h["cam_t"] = {0, 0, -0.5};
  expect_error(h, "z must be positive");
  h = valid_hand();
  h["global_orient"] = {90, 0, 0};
  expect_error(h, "hands[1].global_orient: axis-angle of norm 90");
  h = valid_hand();
  h["betas"][4] = 40;
  expect_error(h, "beyond ±10 standard deviations");
  h = valid_hand();
  h["box"] = {300, 120, 100, 330};
  expect_error(h, "hands[1].box: must be [x0, y0, x1, y1]");
  h = valid_hand();
  h["box"] = {700, 500, 800, 600};
  expect_error(h, "lies outside the 640x480 image", true);
  h = valid_hand();
  h["is_right"] = "left";
  expect_error(h, "hands[1].is_right: must be true/false");
  h = valid_hand();
  h["handedness"] = 1;
  expect_error(h, "unknown field 'handedness'");
  EXPECT_THROW(deploy::parse_hands(nlohmann::json::array(), "x"), Error);
  EXPECT_THROW(deploy::parse_hands({{"hand", {}}}, "x"), Error);
}

TEST(DeployInputs, IntrinsicsAndExtrinsicsFiles) {
  const auto dir = test::scratch_dir("deploy", "inputs");
  auto write = [&](const std::string& name, const std::string& text) {
    std::ofstream(dir + "/" + name) << text;
    return dir + "/" + name;
  };
  const auto c = deploy::load_intrinsics(write(
      "k.json", R"({"fx": 600, "fy": 601, "cx": 320, "cy": 240, "width": 640, "height": 480})"));
  EXPECT_DOUBLE_EQ(c.fy, 601);
  EXPECT_EQ(c.height, 480);
  auto expect = [&](const std::string& path, const std::string& what, auto fn) {
    try {
      fn(path);
      ADD_FAILURE() << path;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  auto K = [](const std::string& p) { deploy::load_intrinsics(p); };
  expect(dir + "/none.json", "none.json: the file does not exist", K);
  expect(write("k1.json", R"({"fx": 600, "fy": 600, "cx": 320, "cy": 240, "width": 640})"),
         "k1.json: missing field 'height'", K);
  expect(write("k2.json",
               R"({"fx": -600, "fy": 600, "cx": 320, "cy": 240, "width": 640, "height": 480})"),
         "focal lengths fx, fy must be positive", K);
  expect(write("k3.json",
               R"({"fx": 600, "fy": 600, "cx": 3200, "cy": 240, "width": 640, "height": 480})"),
         "principal point", K);
  expect(write("k4.json",
               R"({"fx": 600, "fy": 600, "cx": 320, "cy": 240, "width": 640.5, "height": 480})"),
         "positive integers", K);
  expect(write("k5.json", "{\"fx\": 600,"), "k5.json: not valid JSON", K);
  // Finite and positive but no camera: the field of view, 2 atan(W / 2 f), is bounded. By hand:
  // 640 px over 175 degrees needs f >= 320 / tan(87.5°) = 13.97 px; over 0.1 degrees, f <= 320 /
  // tan(0.05°) = 366693 px.
  expect(write("k6.json",
               R"({"fx": 1e300, "fy": 600, "cx": 320, "cy": 240, "width": 640, "height": 480})"),
         "k6.json: fx = 1e+300 pixels gives a field of view of 3.67e-296 degrees", K);
  expect(write("k7.json",
               R"({"fx": 600, "fy": 1e-300, "cx": 320, "cy": 240, "width": 640, "height": 480})"),
         "k7.json: fy = 1e-300 pixels gives a field of view of 180 degrees over 480 pixels", K);
  expect(write("k8.json",
               R"({"fx": 13.9, "fy": 600, "cx": 320, "cy": 240, "width": 640, "height": 480})"),
         "(fx in [14, 3.67e+05] pixels)", K);
  EXPECT_NO_THROW(
      K(write("k9.json",
              R"({"fx": 14.0, "fy": 270000, "cx": 320, "cy": 240, "width": 640, "height": 480})")));
  const auto T = deploy::load_extrinsics(
      write("e.json", R"({"T_base_cam": [[1,0,0,0.1],[0,1,0,0.2],[0,0,1,0.3],[0,0,0,1]]})"));
  EXPECT_DOUBLE_EQ(T(2, 3), 0.3);
  auto E = [](const std::string& p) { deploy::load_extrinsics(p); };
  expect(write("e1.json", R"({"T_cam_base": []})"), "missing field 'T_base_cam'", E);
  expect(write("e2.json", R"({"T_base_cam": [[2,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]})"),
         "e2.json: T_base_cam: the rotation block is not a rotation", E);
}

}  // namespace
}  // namespace hgf

namespace hgf {
namespace {

// A model folder's ranking.json (sweep-ranking --write-ranking): absent, the defaults; present,
// every field it names and the defaults for the rest; an unknown field or a bad value is refused
// naming the file and the field.
TEST(DeployInputs, ModelRankingOptionsAreTheFolderFileOrTheDefaults) {
  const auto dir = test::scratch_dir("inputs", "model_ranking");
  const eval::RankOptions def;
  const auto none = deploy::model_rank_options(dir);
  EXPECT_EQ(none.to_json(), def.to_json());
  std::ofstream(dir + "/ranking.json")
      << R"({"contact_sigma": 0.02, "density_power": 2, "collision_at_max_opening": true,
             "box_inflation": 0.01, "hand_clearance": 0.02, "max_collision_points": 0})";
  const auto r = deploy::model_rank_options(dir);
  EXPECT_EQ(r.contact_sigma, 0.02);
  EXPECT_EQ(r.density_power, 2.0);
  EXPECT_TRUE(r.collision_at_max_opening);
  EXPECT_EQ(r.box_inflation, 0.01);
  EXPECT_EQ(r.hand_clearance, 0.02);
  EXPECT_EQ(r.max_collision_points, 0);
  EXPECT_EQ(r.contact_threshold, def.contact_threshold);
  EXPECT_EQ(r.top_k, def.top_k);
  // to_json and from_json are inverses (every field).
  eval::RankOptions all;
  all.contact_sigma = 0.03, all.contact_threshold = 0.4, all.density_power = 0.5;
  all.max_collision_points = 7, all.collision_check = false, all.collision_at_max_opening = true;
  all.box_inflation = 0.002, all.keep_infeasible = true, all.hand_clearance = 0.0, all.top_k = 5;
  all.contact_obstacles = true;
  EXPECT_EQ(eval::RankOptions::from_json(all.to_json(), "x").to_json(), all.to_json());
  EXPECT_TRUE(eval::RankOptions::from_json(all.to_json(), "x").contact_obstacles);
  std::ofstream(dir + "/ranking.json") << R"({"contact_sigma": 0.02, "box_inflaton": 0.01})";
  auto e = test::error_of([&] { deploy::model_rank_options(dir); });
  EXPECT_NE(e.find("ranking.json"), std::string::npos) << e;
  EXPECT_NE(e.find("unknown field 'box_inflaton'"), std::string::npos) << e;
  std::ofstream(dir + "/ranking.json") << R"({"hand_clearance": 0.5})";
  e = test::error_of([&] { deploy::model_rank_options(dir); });
  EXPECT_NE(e.find("ranking.json:hand_clearance"), std::string::npos) << e;
  std::ofstream(dir + "/ranking.json") << R"({"density_power": "two"})";
  e = test::error_of([&] { deploy::model_rank_options(dir); });
  EXPECT_NE(e.find("density_power"), std::string::npos) << e;
}

}  // namespace
}  // namespace hgf
