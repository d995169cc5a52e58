// viewer.html in a real browser: headless Chromium (Debian's `chromium`, software WebGL) opens
// the page written for the bundled model on the bundled example frame from disk, with no
// network. The page must report no error, publish a scene whose counts match those computed
// here from the inputs (depth points at the page's stride, 778 hand vertices, the drawn
// grasps), and render a picture that is not blank; the picture is kept for docs/deployment.md.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "core/error.hpp"
#include "deploy/infer.hpp"
#include "deploy/outputs.hpp"
#include "deploy/viewer.hpp"
#include "hand/mano.hpp"
#include "render/image_io.hpp"
#include "render/raster.hpp"
#include "support/scratch.hpp"

namespace hgf {
namespace {

namespace sfs = std::filesystem;

std::string run(const std::string& cmd) {
  FILE* p = ::popen(cmd.c_str(), "r");
  std::string out;
  char buf[65536];
  for (size_t n; (n = std::fread(buf, 1, sizeof buf, p)) > 0;) out.append(buf, n);
  ::pclose(p);
  return out;
}

// Headless Chromium with software WebGL; as root it needs --no-sandbox.
std::string chromium(const std::string& args) {
  return run(
      "chromium --headless --no-sandbox --disable-dev-shm-usage --use-angle=swiftshader "
      "--enable-unsafe-swiftshader --hide-scrollbars --window-size=1280,800 "
      "--virtual-time-budget=8000 " +
      args + " 2>/dev/null");
}

TEST(Viewer, TheBundledExampleOpensInABrowserWithItsWholeSceneAndNoError) {
  ASSERT_EQ(std::system("command -v chromium > /dev/null"), 0)
      << "chromium is not installed: scripts/setup installs it (Debian package chromium)";
  const std::string src = HGF_SOURCE_DIR;
  const auto dir = test::scratch_dir("viewer", "bundled");
  const auto ex = src + "/examples/synthetic-frame/";
  const auto model_dir = src + "/models/hograspflow-small";
  const auto frame = deploy::load_frame({ex + "rgb.png", ex + "depth.png", ex + "intrinsics.json",
                                         ex + "hands.json", "", ex + "extrinsics.json"});
  deploy::InferOptions o;
  o.sampler = deploy::model_sampler_options(model_dir);
  o.rank = deploy::model_rank_options(model_dir);  // as infer runs the bundled model
  auto m = model::load_model(model_dir);
  const auto hand = hand::make_hand_model("procedural");
  const auto results = deploy::infer_frame(m, *hand, frame, o);
  const auto doc = deploy::infer_document(frame, results, o, {model_dir, "procedural", ""});
  const auto assets = deploy::load_viewer_assets(HGF_THREE_DIR);
  const int draw = 10;
  deploy::write_infer_outputs(dir, doc, frame, results, o.gripper, draw, &assets);
  const auto page = dir + "/viewer.html";
  ASSERT_TRUE(sfs::exists(page));
  // Self-contained: nothing is fetched from anywhere.
  std::ifstream f(page);
  const std::string html((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  EXPECT_EQ(html.find("http://"), std::string::npos);
  EXPECT_EQ(html.find("https://"), std::string::npos);

  // The counts the page must show, from the inputs: every measured depth pixel at stride 2.
  int64_t points = 0;
  const auto& d = *frame.depth;
  for (int v = 0; v < d.height; v += 2)
    for (int u = 0; u < d.width; u += 2)
      points +=
          d.metres[static_cast<size_t>(v) * static_cast<size_t>(d.width) + static_cast<size_t>(u)] >
          0;
  const auto kept = doc["hands"][0]["grasps"].size();

  const auto dom = chromium("--dump-dom 'file://" + page + "'");
  const std::string open = "<pre id=\"viewer-state\" hidden=\"\">", close = "</pre>";
  const auto at = dom.find(open);
  ASSERT_NE(at, std::string::npos) << dom.substr(0, 2000);
  const auto end = dom.find(close, at);
  auto text = dom.substr(at + open.size(), end - at - open.size());
  for (const auto& [entity, c] : {std::pair<std::string, std::string>{"&quot;", "\""},
                                  {"&lt;", "<"},
                                  {"&gt;", ">"},
                                  {"&amp;", "&"}})
    for (size_t p = text.find(entity); p != std::string::npos; p = text.find(entity, p))
      text.replace(p, entity.size(), c);
  const auto state = nlohmann::json::parse(text);
  EXPECT_EQ(state["ready"], true) << text;
  EXPECT_TRUE(state["errors"].empty()) << state["errors"].dump();
  EXPECT_EQ(state["hands"], 1);
  EXPECT_EQ(state["handVertices"], 778);
  EXPECT_EQ(state["points"], points);
  EXPECT_EQ(state["grasps"], std::min<size_t>(kept, draw));
  EXPECT_EQ(state["three"], "170");

  // A picture, not a blank canvas: many colours, and most of the 3D view not background.
  const auto shot = dir + "/viewer.png";
  chromium("--screenshot='" + shot + "' 'file://" + page + "'");
  ASSERT_TRUE(sfs::exists(shot)) << "no screenshot";
  const auto img = render::load_rgb(shot);
  std::set<uint32_t> colours;
  int64_t drawn = 0, view = 0;
  const int view_width = img.width - 360;  // the side panel is 360 px wide
  for (int y = 0; y < img.height; ++y)
    for (int x = 0; x < view_width; ++x) {
      const auto* p = &img.rgb[3 * (static_cast<size_t>(y) * img.width + x)];
      colours.insert((uint32_t{p[0]} << 16) | (uint32_t{p[1]} << 8) | p[2]);
      ++view;
      drawn += std::abs(p[0] - 0x1d) + std::abs(p[1] - 0x1f) + std::abs(p[2] - 0x24) > 30;
    }
  EXPECT_GT(colours.size(), 1000u);
  EXPECT_GT(static_cast<double>(drawn) / static_cast<double>(view), 0.05);
  if (const char* keep = std::getenv("HGF_VIEWER_SCREENSHOT"))
    sfs::copy_file(shot, keep, sfs::copy_options::overwrite_existing);
}

// overlay.png's inset: the hand's crop magnified beside the frame. With nothing to annotate, every
// inset pixel below the caption is the bilinear sample of the frame at the point the inset's
// scale maps it to (computed here from the box: a square of 1.5x its longer side); with grasps,
// the best five are drawn in their rank colours.
TEST(Overlay, TheInsetMagnifiesTheHandCropBesideTheFrame) {
  const int W = 200, H = 120;
  render::Image rgb(W, H);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x)
      rgb.set(x, y,
              {static_cast<uint8_t>(x), static_cast<uint8_t>(2 * y),
               static_cast<uint8_t>((x * y) % 256)});
  render::Intrinsics K;
  K.fx = K.fy = 150;
  K.cx = W / 2.0;
  K.cy = H / 2.0;
  K.width = W;
  K.height = H;
  deploy::HandResult r;
  r.detection.box = {90, 40, 130, 70};  // 40 x 30 px: the inset shows a 60 px square
  r.vertices_cam = Eigen::MatrixX3d::Zero(1, 3);
  r.contact = {0.0f};
  const auto out = deploy::draw_overlay(rgb, K, {r}, labels::default_gripper());
  ASSERT_EQ(out.width, W + H);
  ASSERT_EQ(out.height, H);
  const double half = 30, x0 = 110 - half, y0 = 55 - half, s = H / (2 * half);
  int checked = 0;
  for (int y = 40; y < H; y += 7)
    for (int x = 0; x < H; x += 5) {
      const double u = x0 + (x + 0.5) / s - 0.5, v = y0 + (y + 0.5) / s - 0.5;
      const int iu = static_cast<int>(std::floor(u)), iv = static_cast<int>(std::floor(v));
      const double fu = u - iu, fv = v - iv;
      for (int c = 0; c < 3; ++c) {
        const auto at = [&](int uu, int vv) { return rgb.rgb[3 * (vv * W + uu) + c]; };
        const double want = (1 - fv) * ((1 - fu) * at(iu, iv) + fu * at(iu + 1, iv)) +
                            fv * ((1 - fu) * at(iu, iv + 1) + fu * at(iu + 1, iv + 1));
        EXPECT_NEAR(out.rgb[3 * (y * out.width + W + x) + c], want, 0.51) << x << "," << y;
      }
      ++checked;
    }
  EXPECT_GT(checked, 100);
  // The frame itself is on the left, unscaled (outside the box outline).
  EXPECT_EQ(out.rgb[3 * (5 * out.width + 5)], rgb.rgb[3 * (5 * W + 5)]);

  // One grasp 40 cm in front of the camera, at the box centre: drawn in rank 0's colour.
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.block<3, 1>(0, 3) = Eigen::Vector3d((110 - K.cx) / K.fx * 0.4, (55 - K.cy) / K.fy * 0.4, 0.4);
  r.T_cam_grasp = {T};
  r.ranking.order = {0};
  r.ranking.scores.resize(1);
  r.ranking.scores[0].width = 0.05;
  const auto with = deploy::draw_overlay(rgb, K, {r}, labels::default_gripper());
  const auto colour = render::palette(0);
  int drawn = 0;
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < H; ++x) {
      const auto* p = &with.rgb[3 * (y * with.width + W + x)];
      drawn += p[0] == colour[0] && p[1] == colour[1] && p[2] == colour[2];
    }
  EXPECT_GT(drawn, 20);
}

}  // namespace
}  // namespace hgf
