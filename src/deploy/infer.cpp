#include "deploy/infer.hpp"

#include <filesystem>

#include "core/error.hpp"
#include "core/fs.hpp"
#include "core/json_io.hpp"
#include "deploy/outputs.hpp"
#include "deploy/viewer.hpp"
#include "geometry/pose_io.hpp"
#include "render/image_io.hpp"
#include "render/raster.hpp"

namespace hgf::deploy {

namespace sfs = std::filesystem;

namespace {

std::string size_text(int w, int h) {
  return std::to_string(w) + "x" + std::to_string(h);
}

nlohmann::json path_or_null(const std::string& p) {
  return p.empty() ? nlohmann::json(nullptr) : nlohmann::json(p);
}

}  // namespace

void check_frame(const Frame& f) {
  const auto& K = f.K;
  const auto& in = f.files;
  const auto frame = size_text(K.width, K.height);
  check(f.rgb.width == K.width && f.rgb.height == K.height, in.rgb,
        "the image is " + size_text(f.rgb.width, f.rgb.height) + " but " + in.intrinsics +
            " is for " + frame);
  if (f.depth)
    check(f.depth->width == K.width && f.depth->height == K.height, in.depth,
          "the depth image is " + size_text(f.depth->width, f.depth->height) + " but " +
              in.intrinsics + " is for " + frame);
  const auto& hands_path = f.boxes_only ? in.boxes : in.hands;
  if (f.hands.image_size)
    check((*f.hands.image_size)[0] == K.width && (*f.hands.image_size)[1] == K.height,
          hands_path + ": image_size",
          "is " + size_text((*f.hands.image_size)[0], (*f.hands.image_size)[1]) +
              " but the frame is " + frame);
  check(!f.hands.hands.empty(), hands_path, "lists no hands: nothing to grasp");
  // A box may run past the image's edge (a hand partly outside it), but not by more than the
  // image's own size, and it must overlap the image: [314, 227, 1e30, 334] is no detection.
  for (size_t k = 0; k < f.hands.hands.size(); ++k) {
    const auto& b = f.hands.hands[k].box;
    const double W = K.width, H = K.height;
    check(b[0] >= -W && b[1] >= -H && b[2] <= 2 * W && b[3] <= 2 * H && b[2] > 0 && b[3] > 0 &&
              b[0] < W && b[1] < H,
          hands_path + ": hands[" + std::to_string(k) + "].box",
          "[" + format_number(b[0]) + ", " + format_number(b[1]) + ", " + format_number(b[2]) +
              ", " + format_number(b[3]) + "] must overlap the " + frame +
              " image and extend at most one image size beyond it");
  }
}

Frame load_frame(const FrameFiles& files) {
  check(!files.rgb.empty(), "infer", "--rgb is required when a frame is given");
  check(!files.intrinsics.empty(), "infer", "--intrinsics is required when a frame is given");
  check(files.hands.empty() != files.boxes.empty(), "infer",
        "give either a hands file (reconstructions) or a boxes file (for a reconstructor)");
  Frame f;
  f.files = files;
  f.K = load_intrinsics(files.intrinsics);
  // The image's size from its header first: an image of the wrong size (or a huge one) is
  // refused before its pixels are decoded.
  const auto rgb = render::read_image(files.rgb, "image file");
  check(rgb.width == f.K.width && rgb.height == f.K.height, files.rgb,
        "the image is " + size_text(rgb.width, rgb.height) + " but " + files.intrinsics +
            " is for " + size_text(f.K.width, f.K.height));
  f.rgb = render::decode_rgb(rgb);
  if (!files.depth.empty()) {
    const render::ExpectedSize frame{f.K.width, f.K.height, files.intrinsics};
    f.depth = render::load_depth(files.depth, files.depth_unit, &frame);
  }
  if (!files.extrinsics.empty()) f.T_base_cam = load_extrinsics(files.extrinsics);
  f.boxes_only = files.hands.empty();
  f.hands = load_hands(f.boxes_only ? files.boxes : files.hands, f.boxes_only);
  check_frame(f);
  return f;
}

sampling::SamplerOptions model_sampler_options(const std::string& model_dir) {
  const auto file = (sfs::path(model_dir) / "sampler.json").string();
  if (!sfs::exists(file)) return {};
  return sampling::SamplerOptions::from_json(read_json_file(file, "the model's sampler options"),
                                             file);
}

eval::RankOptions model_rank_options(const std::string& model_dir) {
  const auto file = (sfs::path(model_dir) / "ranking.json").string();
  if (!sfs::exists(file)) return {};
  return eval::RankOptions::from_json(read_json_file(file, "the model's ranking options"), file);
}

Frame reconstruct_hands(Frame frame, const Reconstructor& reconstructor, double crop_rescale) {
  if (!frame.boxes_only) return frame;
  frame.hands.hands =
      reconstructor.reconstruct(frame.rgb, frame.K, frame.hands.hands, crop_rescale);
  frame.boxes_only = false;
  return frame;
}

std::vector<HandResult> infer_frame(model::GraspModel& m, const hand::HandModel& hand,
                                    const Frame& frame, const InferOptions& o) {
  check(!frame.boxes_only, frame.files.boxes,
        "lists hand boxes only: a reconstructor is needed to turn them into hands");
  std::vector<HandResult> results;
  results.reserve(frame.hands.hands.size());
  for (const auto& d : frame.hands.hands)
    results.push_back(
        infer_hand(m, hand, frame.rgb, frame.depth ? &*frame.depth : nullptr, frame.K, d, o));
  return results;
}

nlohmann::json infer_document(const Frame& frame, const std::vector<HandResult>& results,
                              const InferOptions& o, const InferProvenance& provenance) {
  const auto& in = frame.files;
  const auto& K = frame.K;
  nlohmann::json hands = nlohmann::json::array();
  for (const auto& r : results) hands.push_back(hand_json(r, frame.T_base_cam));
  return {
      {"schema", "hograspflow.infer/1"},
      {"frames", frames_json()},
      {"gripper", labels::gripper_json(o.gripper)},
      {"model", provenance.model},
      {"hand_model", provenance.hand_model},
      {"inputs",
       {{"rgb", in.rgb},
        {"depth", path_or_null(in.depth)},
        {"intrinsics", in.intrinsics},
        {"hands", path_or_null(in.hands)},
        {"boxes", path_or_null(in.boxes)},
        {"reconstructor", path_or_null(provenance.reconstructor)},
        {"extrinsics", path_or_null(in.extrinsics)}}},
      {"intrinsics",
       {{"fx", K.fx},
        {"fy", K.fy},
        {"cx", K.cx},
        {"cy", K.cy},
        {"width", K.width},
        {"height", K.height}}},
      {"T_base_cam", frame.T_base_cam ? pose_to_json(*frame.T_base_cam) : nlohmann::json(nullptr)},
      {"sampler", o.sampler.to_json()},
      {"ranking",
       [&] {
         auto j = o.rank.to_json();
         j["collision_check"] = o.rank.collision_check && frame.depth.has_value();
         return j;
       }()},
      {"hands", hands}};
}

void write_infer_outputs(const std::string& dir, const nlohmann::json& document, const Frame& frame,
                         const std::vector<HandResult>& results, const labels::Gripper& gripper,
                         int draw, const ViewerAssets* viewer) {
  const auto* depth = frame.depth ? &*frame.depth : nullptr;
  // All or none, grasps.json (which describes the others) last.
  std::vector<fs::OutputFile> files = {
      {"overlay.png",
       [&](const std::string& p) {
         render::write_png(p, draw_overlay(frame.rgb, frame.K, results, gripper, draw));
       }},
      {"scene.ply", [&](const std::string& p) {
         write_scene_ply(p, frame.rgb, depth, frame.K, results, gripper, draw);
       }}};
  if (viewer)
    files.push_back({"viewer.html", [&](const std::string& p) {
                       fs::write_file_atomic(
                           p, viewer_html(document, frame, results, gripper, draw, *viewer));
                     }});
  files.push_back({"grasps.json", [&](const std::string& p) {
                     fs::write_file_atomic(p, document.dump(1) + "\n");
                   }});
  fs::write_files_together(dir, files);
}

}  // namespace hgf::deploy
