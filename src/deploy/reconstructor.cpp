#include "deploy/reconstructor.hpp"

#include <torch/script.h>

#include <filesystem>

#include "core/error.hpp"
#include "core/fs.hpp"
#include "deploy/pipeline.hpp"

namespace hgf::deploy {

struct Reconstructor::State {
  std::string path;
  mutable torch::jit::Module module;
  int image_size = 0;
};

Reconstructor::Reconstructor(const std::string& path) : s_(std::make_unique<State>()) {
  s_->path = path;
  fs::check_regular_file(path, "the reconstructor file");
  try {
    s_->module = torch::jit::load(path, torch::kCPU);
  } catch (const std::exception& e) {
    const std::string what = e.what();
    throw Error(path + ": not a loadable TorchScript module (" + what.substr(0, what.find('\n')) +
                ")");
  }
  s_->module.eval();
  check(s_->module.hasattr("image_size"), path,
        "the module has no int attribute 'image_size' (the crop side it expects; "
        "tools/export_wilor.md)");
  const auto a = s_->module.attr("image_size");
  check(a.isInt(), path, "attribute 'image_size' must be an int");
  const auto S = a.toInt();
  check(S >= 16 && S <= 2048, path,
        "attribute 'image_size' = " + std::to_string(S) + " is outside 16..2048");
  s_->image_size = static_cast<int>(S);
}

Reconstructor::~Reconstructor() = default;
Reconstructor::Reconstructor(Reconstructor&&) noexcept = default;
Reconstructor& Reconstructor::operator=(Reconstructor&&) noexcept = default;

int Reconstructor::image_size() const {
  return s_->image_size;
}

namespace {

torch::Tensor output(const c10::Dict<c10::IValue, c10::IValue>& d, const std::string& key,
                     const std::vector<std::vector<int64_t>>& shapes, const std::string& where) {
  check(d.contains(key), where, "the output dict has no key '" + key + "'");
  const auto v = d.at(key);
  check(v.isTensor(), where + ": " + key, "must be a tensor");
  auto t = v.toTensor().to(torch::kCPU, torch::kDouble).contiguous();
  std::string expected;
  for (const auto& s : shapes) {
    if (t.sizes().vec() == s) {
      check(torch::isfinite(t).all().item<bool>(), where + ": " + key, "holds NaN or Inf");
      return t;
    }
    expected += (expected.empty() ? "" : " or ") + c10::str(c10::IntArrayRef(s));
  }
  throw Error(where + ": " + key + ": expected shape " + expected + ", got " + c10::str(t.sizes()));
}

nlohmann::json matrix(const double* p) {
  nlohmann::json m = nlohmann::json::array();
  for (int r = 0; r < 3; ++r) m.push_back({p[3 * r], p[3 * r + 1], p[3 * r + 2]});
  return m;
}

}  // namespace

std::vector<HandDetection> Reconstructor::reconstruct(const render::Image& rgb,
                                                      const render::Intrinsics& K,
                                                      const std::vector<HandDetection>& boxes,
                                                      double crop_rescale) const {
  if (boxes.empty()) return {};
  const auto N = static_cast<int64_t>(boxes.size());
  const int S = s_->image_size;
  std::vector<render::CropBox> crops;
  std::vector<torch::Tensor> xs;
  for (const auto& b : boxes) {
    crops.push_back(
        render::wilor_crop(Eigen::Vector4d(b.box[0], b.box[1], b.box[2], b.box[3]), crop_rescale));
    xs.push_back(network_crop(rgb, crops.back(), S, !b.right));
  }
  c10::IValue out;
  {
    torch::NoGradGuard no_grad;
    try {
      out = s_->module.forward({torch::cat(xs, 0)});
    } catch (const std::exception& e) {
      const std::string what = e.what();
      throw Error(s_->path + ": forward failed (" + what.substr(0, what.find('\n')) + ")");
    }
  }
  check(out.isGenericDict(), s_->path,
        "forward must return Dict[str, Tensor] (global_orient, hand_pose, betas, pred_cam)");
  const auto d = out.toGenericDict();
  const auto go = output(d, "global_orient", {{N, 1, 3, 3}, {N, 3, 3}}, s_->path);
  const auto hp = output(d, "hand_pose", {{N, 15, 3, 3}}, s_->path);
  const auto be = output(d, "betas", {{N, 10}}, s_->path);
  const auto pc = output(d, "pred_cam", {{N, 3}}, s_->path);
  nlohmann::json hands = nlohmann::json::array();
  for (int64_t n = 0; n < N; ++n) {
    const auto& b = boxes[static_cast<size_t>(n)];
    const double* cam = pc.data_ptr<double>() + 3 * n;
    const double s = cam[0], side = crops[static_cast<size_t>(n)].side;
    check(s > 1e-6, s_->path + ": pred_cam[" + std::to_string(n) + "]",
          "scale s = " + std::to_string(s) + " must be positive");
    const double bs = s * side;
    const double cxb = 0.5 * (b.box[0] + b.box[2]), cyb = 0.5 * (b.box[1] + b.box[3]);
    const double tx = 2 * (cxb - K.cx) / bs + (b.right ? cam[1] : -cam[1]);
    const double ty = 2 * (cyb - K.cy) / bs + cam[2];
    const double tz = 2 * K.fx / bs;
    nlohmann::json pose = nlohmann::json::array();
    for (int k = 0; k < 15; ++k) pose.push_back(matrix(hp.data_ptr<double>() + (n * 15 + k) * 9));
    hands.push_back({{"is_right", b.right},
                     {"box", b.box},
                     {"score", b.score},
                     {"global_orient", matrix(go.data_ptr<double>() + n * 9)},
                     {"hand_pose", pose},
                     {"betas", std::vector<double>(be.data_ptr<double>() + n * 10,
                                                   be.data_ptr<double>() + (n + 1) * 10)},
                     {"cam_t", {tx, ty, tz}}});
  }
  return parse_hands({{"hands", hands}}, s_->path + " output").hands;
}

}  // namespace hgf::deploy
