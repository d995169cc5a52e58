#include "eval/image_probe.hpp"

#include <torch/torch.h>

#include <sstream>

#include "core/error.hpp"
#include "eval/evaluate.hpp"

namespace hgf::eval {

nlohmann::json ImageProbe::to_json() const {
  return {{"samples", samples},
          {"ta_with_image", with_image},
          {"ta_image_alone", image_alone},
          {"ta_blank_image", blank_image},
          {"ta_other_image", other_image},
          {"changed_blank", changed_blank},
          {"changed_other", changed_other},
          {"descriptor_change", descriptor_change},
          {"descriptor_change_other", descriptor_change_other},
          {"image_alone_spread", image_alone_spread}};
}

std::string ImageProbe::to_markdown() const {
  std::ostringstream s;
  s.precision(4);
  s << "Taxonomy accuracy of the perception on " << samples << " samples (top-1, %):\n\n"
    << "| input | TA % | predictions changed % |\n| --- | --- | --- |\n"
    << "| hand + its image | " << with_image << " | – |\n"
    << "| image alone (hand encoding left out) | " << image_alone << " | – |\n"
    << "| hand + blank image | " << blank_image << " | " << changed_blank << " |\n"
    << "| hand + another sample's image | " << other_image << " | " << changed_other << " |\n\n"
    << "The image's share of the descriptor, |y(image) − y(blank)| / |y(image)|: "
    << descriptor_change
    << " (another sample's image in place of the blank one: " << descriptor_change_other
    << "); the spread of y over the samples with the image alone, "
    << "over its norm: " << image_alone_spread << ".\n";
  return s.str();
}

ImageProbe probe_image(model::GraspModel& m, const data::Dataset& ds, int64_t max_samples,
                       int64_t batch) {
  const auto& pc = m->config().perception;
  check(pc.uses_image(), "probe-image",
        "the " + model::variant_name(pc.variant) + " variant has no image branch to probe");
  check(batch >= 1, "probe-image", "the batch must be at least 1");
  torch::NoGradGuard no_grad;
  m->eval();
  const auto idx = eval_indices(ds.size(), max_samples);
  const size_t n_idx = idx.size();
  check(n_idx >= 2, ds.dir(),
        "the probe needs at least 2 samples (one's image is swapped for another's); this split "
        "gives " +
            std::to_string(n_idx));
  ImageProbe r;
  r.samples = static_cast<int64_t>(n_idx);
  int64_t ok[4] = {0, 0, 0, 0}, changed[2] = {0, 0};
  double share = 0, share_other = 0;
  std::vector<torch::Tensor> alone;  // y with the image alone, every sample
  const auto dev = m->device();
  for (size_t i0 = 0; i0 < n_idx; i0 += static_cast<size_t>(batch)) {
    const size_t i1 = std::min(n_idx, i0 + static_cast<size_t>(batch));
    const std::vector<int64_t> part(idx.begin() + static_cast<long>(i0),
                                    idx.begin() + static_cast<long>(i1));
    // Each sample's partner is half the list away, not a neighbour (sorted frames of one
    // sequence look alike).
    std::vector<int64_t> partners;
    for (size_t k = i0; k < i1; ++k) partners.push_back(idx[(k + n_idx / 2) % n_idx]);
    const auto in = hand_inputs(m, ds, part);
    check(in.image.defined(), ds.dir(),
          "this model reads the data set's cached backbone tokens (DATA/features), so there is "
          "no image to replace: probe a copy of the data set without its features folder");
    const auto other = hand_inputs(m, ds, partners).image;
    const int64_t b = static_cast<int64_t>(part.size());
    std::vector<int64_t> cls;
    for (const auto i : part) cls.push_back(ds.class_id(i) - 1);
    const auto on = [&](const torch::Tensor& t) { return t.defined() ? t.to(dev) : t; };
    const auto run = [&](const torch::Tensor& image, bool keep_hand) {
      const auto keep = torch::full({b}, keep_hand, torch::kBool);
      return m->perception->forward(on(in.hand), on(image), on(in.contact), {}, on(keep))
          .to(torch::kCPU);
    };
    const auto full = run(in.image, true), only = run(in.image, false),
               blank = run(torch::zeros_like(in.image), true), swapped = run(other, true);
    const torch::Tensor top[4] = {full.class_logits.argmax(1), only.class_logits.argmax(1),
                                  blank.class_logits.argmax(1), swapped.class_logits.argmax(1)};
    for (int64_t j = 0; j < b; ++j) {
      for (int q = 0; q < 4; ++q) ok[q] += top[q][j].item<int64_t>() == cls[j];
      changed[0] += top[2][j].item<int64_t>() != top[0][j].item<int64_t>();
      changed[1] += top[3][j].item<int64_t>() != top[0][j].item<int64_t>();
    }
    const auto norm = full.y.norm(2, 1).clamp_min(1e-12);
    share += ((full.y - blank.y).norm(2, 1) / norm).sum().item<double>();
    share_other += ((full.y - swapped.y).norm(2, 1) / norm).sum().item<double>();
    alone.push_back(only.y);
  }
  const double n = static_cast<double>(r.samples);
  r.with_image = 100.0 * ok[0] / n;
  r.image_alone = 100.0 * ok[1] / n;
  r.blank_image = 100.0 * ok[2] / n;
  r.other_image = 100.0 * ok[3] / n;
  r.changed_blank = 100.0 * changed[0] / n;
  r.changed_other = 100.0 * changed[1] / n;
  r.descriptor_change = share / n;
  r.descriptor_change_other = share_other / n;
  const auto Y = torch::cat(alone, 0);
  r.image_alone_spread =
      Y.std(0).mean().item<double>() / std::max(Y.norm(2, 1).mean().item<double>(), 1e-12);
  return r;
}

}  // namespace hgf::eval
