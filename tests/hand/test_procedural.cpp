// ProceduralHand: the mesh is a closed, outward, non-self-intersecting 778-vertex hand whose
// regions and skinning behave like MANO's.
#include "hand/procedural.hpp"

#include "core/error.hpp"
#include "geometry/so3.hpp"
#include "hand/mesh_checks.hpp"
#include "support/helpers.hpp"

namespace hgf::test {
namespace {

using hand::HandInput;
using hand::ProceduralHand;

const auto f64 = at::TensorOptions().dtype(at::kDouble);

TEST(ProceduralHand, SizesMatchMano) {
  ProceduralHand h;
  const auto& d = h.data();
  EXPECT_EQ(d.v_template.size(0), 778);
  EXPECT_EQ(d.shapedirs.sizes(), (std::vector<int64_t>{778, 3, 10}));
  EXPECT_EQ(d.J_regressor.sizes(), (std::vector<int64_t>{16, 778}));
  EXPECT_EQ(d.weights.sizes(), (std::vector<int64_t>{778, 16}));
  HGF_EXPECT_CLOSE(d.weights.sum(1), at::ones({778}, f64), 1e-12);
  HGF_EXPECT_CLOSE(d.J_regressor.sum(1), at::ones({16}, f64), 1e-12);
  // Genus 0 closed surface: F = 2V - 4.
  EXPECT_EQ(d.faces.size(0), 2 * 778 - 4);
}

TEST(ProceduralHand, WatertightOutwardAndWithoutSelfIntersection) {
  ProceduralHand h;
  const auto f = face_list(h.data().faces);
  EXPECT_TRUE(closed_and_oriented(f));
  const double vol = signed_volume(h.data().v_template, f);
  EXPECT_GT(vol, 0) << "faces point inwards";
  // A hand is roughly 200-500 cm³.
  EXPECT_GT(vol, 1.5e-4);
  EXPECT_LT(vol, 6e-4);
  EXPECT_EQ(self_intersections(h.data().v_template, f), 0);
}

TEST(MeshChecks, DetectCrossingTrianglesAndOpenMeshes) {
  // The checks above must be able to fail: two triangles piercing each other, and a lone face.
  const auto v = at::tensor(std::vector<double>{0, 0, 0, 1, 0, 0, 0, 1, 0, 0.2, 0.2, -0.5, 0.2, 0.2,
                                                0.5, 0.9, 0.9, 0.5})
                     .view({6, 3});
  const std::vector<std::array<int64_t, 3>> f = {{0, 1, 2}, {3, 4, 5}};
  EXPECT_EQ(self_intersections(v, f), 1);
  EXPECT_FALSE(closed_and_oriented({{0, 1, 2}}));
}

TEST(ProceduralHand, EveryVertexInARegionAndRegionsConnected) {
  ProceduralHand h;
  const auto& d = h.data();
  EXPECT_GE(d.regions.min().item<int64_t>(), 0);
  EXPECT_LT(d.regions.max().item<int64_t>(), 17);
  const auto f = face_list(d.faces);
  for (int64_t r = 0; r < 17; ++r) {
    EXPECT_GT((d.regions == r).sum().item<int64_t>(), 0) << "region " << r << " is empty";
    EXPECT_EQ(components(f, d.regions, r), 1) << "region " << r << " is not connected";
  }
}

TEST(ProceduralHand, CanonicalFrameAndAnatomy) {
  ProceduralHand h;
  const auto out = h.forward({at::zeros({1, 45}, f64), at::zeros({1, 10}, f64), {}, {}});
  const auto J = out.joints[0];
  HGF_EXPECT_CLOSE(J[0], at::zeros({3}, f64), 1e-12);  // wrist at the origin
  // Middle fingertip far along +x, thumb tip on the +z side, index (joint 1) on +z of little (7).
  const auto tips = out.keypoints[0];
  EXPECT_GT(tips[12][0].item<double>(), 0.17);  // middle TIP: hand length ~ 18-20 cm
  EXPECT_LT(tips[12][0].item<double>(), 0.21);
  EXPECT_GT(tips[4][2].item<double>(), 0.06);  // thumb TIP
  EXPECT_GT(J[1][2].item<double>(), J[7][2].item<double>());
  // Fist: all four fingertips come back towards the palm and to its palmar side (+y).
  const auto fist =
      h.forward({ProceduralHand::named_pose("fist").unsqueeze(0), at::zeros({1, 10}, f64), {}, {}});
  for (int64_t k : {8, 12, 16, 20}) {
    EXPECT_LT(fist.keypoints[0][k][0].item<double>(), 0.12) << "keypoint " << k;
    EXPECT_GT(fist.keypoints[0][k][1].item<double>(), 0.0) << "keypoint " << k;
  }
  // Pinch: thumb and index tips close together (< 3 cm).
  const auto pinch = h.forward(
      {ProceduralHand::named_pose("pinch").unsqueeze(0), at::zeros({1, 10}, f64), {}, {}});
  const double gap = (pinch.keypoints[0][4] - pinch.keypoints[0][8]).norm().item<double>();
  EXPECT_LT(gap, 0.03);
  EXPECT_THROW(ProceduralHand::named_pose("wave"), Error);
}

TEST(ProceduralHand, ShapeComponentsHaveTheirMeaning) {
  ProceduralHand h;
  auto hand_with = [&](int k, double v) {
    auto b = at::zeros({1, 10}, f64);
    b[0][k] = v;
    return h.forward({at::zeros({1, 45}, f64), b, {}, {}});
  };
  const auto base = hand_with(0, 0.0);
  const double len0 = base.keypoints[0][12][0].item<double>();
  EXPECT_NEAR(hand_with(0, 1.0).keypoints[0][12][0].item<double>(), len0 * 1.06, 1e-9);  // scale
  const auto wide = hand_with(1, 2.0);  // palm width: index and little MCPs move apart
  EXPECT_GT((wide.joints[0][1] - wide.joints[0][7]).norm().item<double>(),
            (base.joints[0][1] - base.joints[0][7]).norm().item<double>());
  const auto longer_index = hand_with(4, 2.0);
  EXPECT_GT((longer_index.keypoints[0][8] - longer_index.joints[0][1]).norm().item<double>(),
            (base.keypoints[0][8] - base.joints[0][1]).norm().item<double>() * 1.1);
  // Shape blend shapes equal the generator exactly (it is linear in each β).
  std::array<double, 10> b{};
  b[8] = 1.5;
  auto bt = at::zeros({1, 10}, f64);
  bt[0][8] = 1.5;
  HGF_EXPECT_CLOSE(h.shaped_vertices(bt)[0], hand::procedural_rest_vertices(b), 1e-12);
}

TEST(ProceduralHand, RandomPosesInsideLimitsAreFiniteAndClosed) {
  ProceduralHand h;
  auto gen = at::make_generator<at::CPUGeneratorImpl>(5);
  const auto pose = ProceduralHand::random_pose(64, gen);
  const auto lim = ProceduralHand::pose_limits();
  EXPECT_TRUE((pose >= lim.select(1, 0)).all().item<bool>());
  EXPECT_TRUE((pose <= lim.select(1, 1)).all().item<bool>());
  const auto out = h.forward({pose, 0.5 * at::randn({64, 10}, gen, f64),
                              so3::random({64}, f64, gen), at::randn({64, 3}, gen, f64)});
  EXPECT_TRUE(at::isfinite(out.vertices).all().item<bool>());
  const auto f = face_list(h.data().faces);
  for (int64_t i = 0; i < 4; ++i) EXPECT_GT(signed_volume(out.vertices[i], f), 0);
}

}  // namespace
}  // namespace hgf::test
