// The TorchScript reconstructor contract with modules built here with define(): the crop it
// sees (mirrored for a left hand), WiLoR's crop-to-full camera conversion with the real
// intrinsics against a hand computation, and clear errors for non-conforming modules.
#include <gtest/gtest.h>
#include <torch/script.h>

#include <fstream>

#include "core/error.hpp"
#include "deploy/infer.hpp"
#include "deploy/pipeline.hpp"
#include "deploy/reconstructor.hpp"
#include "hand/procedural.hpp"
#include "render/raster.hpp"
#include "support/errors.hpp"
#include "support/scratch.hpp"
#include "support/tiny_model.hpp"

namespace hgf {
namespace {

// forward returns constant MANO parameters, pred_cam = (s, tx, ty) and, as betas[0], the
// brightness difference of the crop's left and right halves (which side the hand's crop shows).
std::string make_module(const std::string& path, const std::string& body, bool with_size = true) {
  torch::jit::Module m("Reconstructor");
  if (with_size) m.register_attribute("image_size", c10::IntType::get(), int64_t{32});
  m.define(body);
  m.save(path);
  return path;
}

const char* kGood = R"(
def forward(self, x):
    n = x.size(0)
    eye = torch.eye(3).reshape(1, 1, 3, 3)
    w = x.size(3) // 2
    side = x[:, :, :, :w].mean(dim=[1, 2, 3]) - x[:, :, :, w:].mean(dim=[1, 2, 3])
    betas = torch.zeros(n, 10)
    betas[:, 0] = side
    cam = torch.tensor([[4.0, 0.01, -0.02]]).repeat(n, 1)
    return {"global_orient": eye.repeat(n, 1, 1, 1), "hand_pose": eye.repeat(n, 15, 1, 1),
            "betas": betas, "pred_cam": cam}
)";

render::Image half_bright(int W, int H) {
  render::Image img(W, H, {0, 0, 0});
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W / 2; ++x) img.set(x, y, {255, 255, 255});
  return img;
}

TEST(DeployReconstructor, CameraFromTheCropAndMirroredLeftHands) {
  const auto dir = test::scratch_dir("deploy", "reconstructor");
  const deploy::Reconstructor rec(make_module(dir + "/good.pt", kGood));
  EXPECT_EQ(rec.image_size(), 32);
  render::Intrinsics K;  // 640x480, f 600, c (320, 240)
  const auto img = half_bright(K.width, K.height);
  deploy::HandDetection right, left;
  right.box = {300, 200, 340, 260};  // straddles the bright/dark edge at u = 320
  left = right;
  left.right = false;
  const auto hands = rec.reconstruct(img, K, {right, left});
  ASSERT_EQ(hands.size(), 2u);
  // The right hand's crop shows bright on the left; the left hand's crop is mirrored.
  EXPECT_GT(hands[0].betas[0], 0.5);
  EXPECT_LT(hands[1].betas[0], -0.5);
  EXPECT_TRUE(hands[0].right);
  EXPECT_FALSE(hands[1].right);
  // By hand: crop side b = 2 · max(40, 60) = 120, s b = 480, box centre (320, 230).
  const double sb = 4.0 * 120;
  EXPECT_NEAR(hands[0].cam_t.z(), 2 * 600 / sb, 1e-9);
  EXPECT_NEAR(hands[0].cam_t.x(), 2 * (320 - 320) / sb + 0.01, 1e-9);
  EXPECT_NEAR(hands[0].cam_t.y(), 2 * (230 - 240) / sb - 0.02, 1e-9);
  EXPECT_NEAR(hands[1].cam_t.x(), -0.01, 1e-9);  // WiLoR flips t_x of a mirrored crop
  EXPECT_TRUE(hands[0].global_orient.isIdentity(1e-12));
}

TEST(DeployReconstructor, NonConformingModulesAreClearErrors) {
  const auto dir = test::scratch_dir("deploy", "reconstructor_bad");
  render::Intrinsics K;
  const auto img = half_bright(K.width, K.height);
  deploy::HandDetection d;
  d.box = {300, 200, 340, 260};
  auto run = [&](const std::string& path) {
    return test::error_of([&] { deploy::Reconstructor(path).reconstruct(img, K, {d}); });
  };
  EXPECT_NE(run(dir + "/missing.pt").find("does not exist"), std::string::npos);
  {
    std::ofstream f(dir + "/corrupt.pt", std::ios::binary);
    f << "PK\x03\x04 this is not a TorchScript archive";
  }
  EXPECT_NE(run(dir + "/corrupt.pt").find("corrupt.pt: not a loadable TorchScript module"),
            std::string::npos)
      << run(dir + "/corrupt.pt");
  make_module(dir + "/nosize.pt", "def forward(self, x):\n    return x\n", false);
  EXPECT_NE(run(dir + "/nosize.pt").find("no int attribute 'image_size'"), std::string::npos);
  make_module(dir + "/tensor.pt", "def forward(self, x):\n    return x\n");
  EXPECT_NE(run(dir + "/tensor.pt").find("must return Dict[str, Tensor]"), std::string::npos);
  std::string missing = kGood;
  missing.replace(missing.find("\"betas\": betas, "), 16, "");
  make_module(dir + "/nobetas.pt", missing);
  EXPECT_NE(run(dir + "/nobetas.pt").find("no key 'betas'"), std::string::npos)
      << run(dir + "/nobetas.pt");
  std::string shape = kGood;
  shape.replace(shape.find("eye.repeat(n, 15, 1, 1)"), 23, "eye.repeat(n, 14, 1, 1)");
  make_module(dir + "/shape.pt", shape);
  const auto e = run(dir + "/shape.pt");
  EXPECT_NE(e.find("hand_pose: expected shape [1, 15, 3, 3], got [1, 14, 3, 3]"), std::string::npos)
      << e;
  std::string nan = kGood;
  nan.replace(nan.find("[[4.0, 0.01, -0.02]]"), 20, "[[float('nan'), 0.0, 0.0]]");
  make_module(dir + "/nan.pt", nan);
  EXPECT_NE(run(dir + "/nan.pt").find("pred_cam: holds NaN or Inf"), std::string::npos)
      << run(dir + "/nan.pt");
  std::string notrot = kGood;
  notrot.replace(notrot.find("\"hand_pose\": eye.repeat"), 23, "\"hand_pose\": 2 * eye.repeat");
  make_module(dir + "/notrot.pt", notrot);
  EXPECT_NE(run(dir + "/notrot.pt").find("hand_pose[0]: is not a rotation matrix"),
            std::string::npos)
      << run(dir + "/notrot.pt");
}

// A frame whose hands file lists boxes only, read from disk like the CLI's --boxes: infer_frame
// refuses it naming the file; after reconstruct_hands every box is a hand whose wrist pose is
// the reconstructor's (computed here from its camera, not read from the result), one result
// per box in the file's order, and grasps in the camera frame follow that wrist.
TEST(DeployReconstructor, ABoxesOnlyFrameIsReconstructedThenInferred) {
  const auto dir = test::scratch_dir("deploy", "boxes_only");
  render::Intrinsics K;
  render::write_png(dir + "/rgb.png", half_bright(K.width, K.height));
  std::ofstream(dir + "/intrinsics.json")
      << R"({"fx": 600, "fy": 600, "cx": 320, "cy": 240, "width": 640, "height": 480})";
  std::ofstream(dir + "/boxes.json") << R"({"hands": [
      {"is_right": true, "box": [300, 200, 340, 260], "score": 0.9},
      {"is_right": false, "box": [100, 150, 180, 250], "score": 0.8}]})";
  deploy::FrameFiles files;
  files.rgb = dir + "/rgb.png";
  files.intrinsics = dir + "/intrinsics.json";
  files.boxes = dir + "/boxes.json";
  const auto frame = deploy::load_frame(files);
  ASSERT_TRUE(frame.boxes_only);
  ASSERT_EQ(frame.hands.hands.size(), 2u);

  torch::manual_seed(0);
  model::GraspModel m(test::tiny_config(model::Variant::HandOnly));
  const hand::ProceduralHand hand;
  deploy::InferOptions o;
  o.sampler.grasps = 4;
  o.sampler.ode.steps = 2;
  const auto refused = test::error_of([&] { deploy::infer_frame(m, hand, frame, o); });
  EXPECT_NE(refused.find(dir + "/boxes.json"), std::string::npos) << refused;
  EXPECT_NE(refused.find("a reconstructor is needed"), std::string::npos) << refused;

  const deploy::Reconstructor rec(make_module(dir + "/good.pt", kGood));
  const double rescale = 2.0;
  const auto done = deploy::reconstruct_hands(frame, rec, rescale);
  EXPECT_FALSE(done.boxes_only);
  ASSERT_EQ(done.hands.hands.size(), 2u);
  const auto results = deploy::infer_frame(m, hand, done, o);
  ASSERT_EQ(results.size(), 2u);
  for (size_t k = 0; k < 2; ++k) {
    const auto& d = done.hands.hands[k];
    EXPECT_EQ(d.right, k == 0);
    // The camera by hand (WiLoR's crop-to-full conversion, kGood's pred_cam (4, 0.01, -0.02)):
    // crop side b = rescale · max(box sides), centre c, t = (2 (c - c0) / (s b) ± tx, ..., 2 f /
    // (s b)); a mirrored (left) crop flips tx.
    const auto& bx = frame.hands.hands[k].box;
    const double b = rescale * std::max(bx[2] - bx[0], bx[3] - bx[1]), sb = 4.0 * b;
    const double cu = 0.5 * (bx[0] + bx[2]), cv = 0.5 * (bx[1] + bx[3]);
    EXPECT_NEAR(d.cam_t.z(), 2 * 600 / sb, 1e-9);
    EXPECT_NEAR(d.cam_t.x(), 2 * (cu - 320) / sb + (k == 0 ? 0.01 : -0.01), 1e-9);
    EXPECT_NEAR(d.cam_t.y(), 2 * (cv - 240) / sb - 0.02, 1e-9);
    // A left hand lives in the mirrored camera (deploy/frames.hpp): both its wrist and its
    // grasps come back through the reflection M = diag(-1, 1, 1).
    Eigen::Matrix4d M = Eigen::Matrix4d::Identity();
    if (k == 1) M(0, 0) = -1;
    const auto& r = results[k];
    EXPECT_LT((r.T_cam_wrist_input - M * deploy::wrist_pose(d, hand) * M).cwiseAbs().maxCoeff(),
              1e-9);
    EXPECT_EQ(r.icp_status, "skipped: no depth");
    ASSERT_EQ(r.T_cam_grasp.size(), 4u);
    for (size_t g = 0; g < 4; ++g)
      EXPECT_LT(
          (r.T_cam_grasp[g] - r.T_cam_wrist * M * r.T_wrist_grasp[g] * M).cwiseAbs().maxCoeff(),
          1e-9);
  }
}

}  // namespace
}  // namespace hgf
