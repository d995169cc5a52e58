// What the image adds to a trained model's taxonomy head (#16): the taxonomy accuracy of its
// perception on dataset samples under four inputs, and how far the image moves the descriptor y.
// The paper's claim is that the image (+ codebook) recovers the grasp type where the hand's
// estimate does not; this measures whether a model's image branch carries any of it at all:
//   - with the image: the hand and its own image (what evaluate() measures);
//   - the image alone: the hand encoding h left out of the fusion, as TrainConfig::hand_drop
//     trains (meaningful for a model trained with it; a model without has never seen that input);
//   - a blank image: every pixel the ImageNet mean (zero after normalisation);
//   - another image: each sample with the image of the probed sample half the list away
//     (sample k with sample (k + n/2) mod n: not a neighbour, which in sorted frames is often
//     the same scene).
// A model whose image matters loses accuracy with the last two and beats chance with the image
// alone. Torch stays in the .cpp.
#pragma once

#include <nlohmann/json.hpp>

#include <cstdint>
#include <string>

#include "data/shard.hpp"
#include "model/grasp_model.hpp"

namespace hgf::eval {

struct ImageProbe {
  int64_t samples = 0;
  // Taxonomy accuracy (%, top-1) per input.
  double with_image = 0, image_alone = 0, blank_image = 0, other_image = 0;
  // Share of the samples whose most likely type changes when the image is replaced by a blank
  // or another one (%).
  double changed_blank = 0, changed_other = 0;
  // Mean over the samples of |y(image) − y(blank)| / |y(image)|: the image's share of y; and
  // the same with another sample's image in place of the blank one.
  double descriptor_change = 0, descriptor_change_other = 0;
  // Image alone: the spread of y over the samples (mean per-dimension standard deviation) over
  // its mean norm; 0 when y does not depend on the image at all.
  double image_alone_spread = 0;
  nlohmann::json to_json() const;
  std::string to_markdown() const;
};

// Probes `max_samples` samples of `ds` evenly spaced (0: all), `batch` at a time. Refused,
// naming the variant, for a model without an image branch; for one that reads cached backbone
// tokens (no image to replace); and for fewer than 2 samples (no other image to swap in).
ImageProbe probe_image(model::GraspModel& m, const data::Dataset& ds, int64_t max_samples,
                       int64_t batch = 16);

}  // namespace hgf::eval
