#include "data/hograspnet.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <regex>
#include <sstream>

#include "core/error.hpp"
#include "core/fs.hpp"
#include "core/json_io.hpp"
#include "core/limits.hpp"
#include "geometry/pose_io.hpp"

namespace hgf::data {

namespace {

using json = nlohmann::json;

struct Reader {
  const std::string& where;
  [[noreturn]] void fail(const std::string& field, const std::string& what) const {
    throw Error(where + ": field '" + field + "': " + what);
  }
  const json& at(const json& o, const std::string& key, const std::string& path) const {
    if (!o.is_object() || !o.contains(key)) fail(path + key, "missing");
    return o[key];
  }
  double num(const json& v, const std::string& field) const {
    if (!v.is_number()) fail(field, "expected a number");
    const double x = v.get<double>();
    if (!std::isfinite(x)) fail(field, "not finite");
    return x;
  }
  int integer(const json& v, const std::string& field, int lo, int hi) const {
    const double x = num(v, field);
    if (x != std::floor(x) || x < lo || x > hi)
      fail(field,
           "expected an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
    return static_cast<int>(x);
  }
  std::string str(const json& v, const std::string& field) const {
    if (!v.is_string()) fail(field, "expected a string");
    return v.get<std::string>();
  }
  // Flattens nested arrays of numbers; requires exactly n values.
  std::vector<double> flat(const json& v, const std::string& field, size_t n) const {
    std::vector<double> out;
    std::function<void(const json&)> walk = [&](const json& x) {
      if (x.is_array()) {
        for (const auto& y : x) walk(y);
      } else {
        out.push_back(num(x, field));
      }
    };
    if (!v.is_array()) fail(field, "expected an array");
    walk(v);
    if (out.size() != n)
      fail(field, "expected " + std::to_string(n) + " numbers, got " + std::to_string(out.size()));
    return out;
  }
  // The one entry of an array a frame holds one of (the hand-object mesh, the grasp
  // annotation): a second would be dropped without a word, so it is an error.
  const json& only(const json& o, const std::string& key) const {
    const auto& a = at(o, key, "");
    if (!a.is_array() || a.size() != 1)
      fail(key, "expected an array of one entry (one hand and object per frame), got " +
                    (a.is_array() ? std::to_string(a.size()) + " entries" : a.type_name()));
    return a[0];
  }
};

}  // namespace

HOGraspNetFrame parse_hograspnet_frame(const std::string& text_in, const std::string& where) {
  std::string text = text_in;
  if (text.rfind("\xEF\xBB\xBF", 0) == 0) text.erase(0, 3);  // UTF-8 BOM
  const json j = parse_json(text, where);
  const Reader r{where};
  HOGraspNetFrame f;
  f.source = where;
  const auto& actor = r.at(j, "actor", "");
  f.actor_id = r.integer(r.at(actor, "id", "actor."), "actor.id", 0, 100000);
  const auto& img = r.at(j, "images", "");
  f.image_width = r.integer(r.at(img, "width", "images."), "images.width", 1, 100000);
  f.image_height = r.integer(r.at(img, "height", "images."), "images.height", 1, 100000);
  f.image_file = r.str(r.at(img, "file_name", "images."), "images.file_name");
  f.frame_num = r.integer(r.at(img, "frame_num", "images."), "images.frame_num", 0, 100000000);
  const auto& obj = r.at(j, "object", "");
  f.object_id = r.integer(r.at(obj, "id", "object."), "object.id", 1, 30);
  f.object_name = r.str(r.at(obj, "name", "object."), "object.name");
  const auto& cal = r.at(j, "calibration", "");
  f.calibration_error = r.num(r.at(cal, "error", "calibration."), "calibration.error");
  if (f.calibration_error < 0)
    r.fail("calibration.error",
           "is " + format_number(f.calibration_error) + "; a calibration residual is at least 0");
  const auto K = r.flat(r.at(cal, "intrinsic", "calibration."), "calibration.intrinsic", 9);
  for (int i = 0; i < 9; ++i) f.K(i / 3, i % 3) = K[static_cast<size_t>(i)];
  if (f.K(0, 0) <= 0 || f.K(1, 1) <= 0)
    r.fail("calibration.intrinsic", "focal lengths must be positive");
  // All nine entries are read: a pinhole K has no skew and the last row (0, 0, 1); a transposed
  // K (cx, cy in the last row) fails here instead of moving every projection.
  if (std::abs(f.K(0, 1)) > 1e-6 * f.K(0, 0) || std::abs(f.K(1, 0)) > 1e-9 ||
      std::abs(f.K(2, 0)) > 1e-9 || std::abs(f.K(2, 1)) > 1e-9 || std::abs(f.K(2, 2) - 1) > 1e-9)
    r.fail("calibration.intrinsic",
           "is not a pinhole matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (row-major; "
           "transposed?)");
  if (f.K(0, 2) < 0 || f.K(0, 2) > f.image_width || f.K(1, 2) < 0 || f.K(1, 2) > f.image_height)
    r.fail("calibration.intrinsic", "the principal point (" + format_number(f.K(0, 2)) + ", " +
                                        format_number(f.K(1, 2)) + ") lies outside the " +
                                        std::to_string(f.image_width) + "x" +
                                        std::to_string(f.image_height) + " image");
  const auto E = r.flat(r.at(cal, "extrinsic", "calibration."), "calibration.extrinsic", 12);
  for (int i = 0; i < 12; ++i) f.extrinsic(i / 4, i % 4) = E[static_cast<size_t>(i)];
  // Rotations as every pose file's (geometry/pose_io.hpp): within limits::kRotationTolerance
  // projected onto SO(3), beyond it refused. Translations are checked once their unit is known
  // (label_hograspnet: --length-unit).
  f.extrinsic.leftCols<3>() =
      checked_rotation(f.extrinsic.leftCols<3>(), limits::kRotationTolerance, where,
                       "calibration.extrinsic's rotation block");
  const auto& ann = r.only(j, "annotations");
  f.class_id =
      r.integer(r.at(ann, "class_id", "annotations[0]."), "annotations[0].class_id", 1, 33);
  f.class_name = r.str(r.at(ann, "class_name", "annotations[0]."), "annotations[0].class_name");
  const auto j2 = r.flat(r.at(ann, "data", "annotations[0]."), "annotations[0].data", 42);
  for (size_t k = 0; k < 21; ++k) f.joints_2d.emplace_back(j2[2 * k], j2[2 * k + 1]);
  const auto& mesh = r.only(j, "Mesh");
  f.object_file = r.str(r.at(mesh, "object_file", "Mesh[0]."), "Mesh[0].object_file");
  const auto M = r.flat(r.at(mesh, "object_mat", "Mesh[0]."), "Mesh[0].object_mat", 16);
  for (int i = 0; i < 16; ++i) f.object_mat(i / 4, i % 4) = M[static_cast<size_t>(i)];
  if ((f.object_mat.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() > 1e-9)
    r.fail("Mesh[0].object_mat", "the last row must be (0, 0, 0, 1) (row-major 4x4; transposed?)");
  f.object_mat.topLeftCorner<3, 3>() =
      checked_rotation(f.object_mat.topLeftCorner<3, 3>(), limits::kRotationTolerance, where,
                       "Mesh[0].object_mat's rotation block");
  f.mano_side = r.str(r.at(mesh, "mano_side", "Mesh[0]."), "Mesh[0].mano_side");
  if (f.mano_side != "right" && f.mano_side != "left")
    r.fail("Mesh[0].mano_side", "expected 'right' or 'left'");
  auto copy = [&](const json& v, const std::string& field, auto& dst) {
    const auto x = r.flat(v, field, dst.size());
    std::copy(x.begin(), x.end(), dst.begin());
  };
  copy(r.at(mesh, "mano_trans", "Mesh[0]."), "Mesh[0].mano_trans", f.mano_trans);
  copy(r.at(mesh, "mano_pose", "Mesh[0]."), "Mesh[0].mano_pose", f.mano_pose);
  copy(r.at(mesh, "mano_betas", "Mesh[0]."), "Mesh[0].mano_betas", f.mano_betas);
  // The hand limits of every hand file (core/limits.hpp): axis-angle joint rotations and MANO
  // shape coefficients of a plausible size.
  for (size_t k = 0; k < f.mano_pose.size(); ++k)
    if (std::abs(f.mano_pose[k]) > limits::kMaxJointAngle)
      r.fail("Mesh[0].mano_pose", "entry " + std::to_string(k) + " = " +
                                      format_number(f.mano_pose[k]) +
                                      " rad is beyond 2π (axis-angle radians expected)");
  for (size_t k = 0; k < f.mano_betas.size(); ++k)
    if (std::abs(f.mano_betas[k]) > limits::kMaxShapeCoefficient)
      r.fail("Mesh[0].mano_betas",
             "entry " + std::to_string(k) + " = " + format_number(f.mano_betas[k]) +
                 " is beyond ±10 standard deviations of the MANO shape space");
  const auto& hand = r.at(j, "hand", "");
  f.mano_scale = r.num(r.at(hand, "mano_scale", "hand."), "hand.mano_scale");
  if (f.mano_scale < 1e-3 || f.mano_scale > 1e3)
    r.fail("hand.mano_scale",
           "is " + format_number(f.mano_scale) + "; expected a scale in [0.001, 1000]");
  copy(r.at(hand, "mano_xyz_root", "hand."), "hand.mano_xyz_root", f.mano_xyz_root);
  const auto j3 = r.flat(r.at(hand, "3D_pose_per_cam", "hand."), "hand.3D_pose_per_cam", 63);
  for (size_t k = 0; k < 21; ++k) f.joints_3d.emplace_back(j3[3 * k], j3[3 * k + 1], j3[3 * k + 2]);
  const auto p2 = r.flat(r.at(hand, "projected_2D_pose_per_cam", "hand."),
                         "hand.projected_2D_pose_per_cam", 42);
  for (size_t k = 0; k < 21; ++k) f.projected_2d.emplace_back(p2[2 * k], p2[2 * k + 1]);
  // `mano_trans` is the global rotation (axis-angle, despite its name): at most 2π like every
  // joint. The root in millimetres within 100 m; keypoints within ten image sizes of the image.
  for (const double x : f.mano_trans)
    if (std::abs(x) > limits::kMaxJointAngle)
      r.fail("Mesh[0].mano_trans",
             "value " + format_number(x) + " rad is beyond 2π (the global rotation, axis-angle)");
  for (const double x : f.mano_xyz_root)
    if (std::abs(x) > 1e5)
      r.fail("hand.mano_xyz_root", "value " + format_number(x) + " is beyond 100 m in millimetres");
  const double reach = 10.0 * std::max(f.image_width, f.image_height);
  for (const auto& [name, pts] : {std::pair<const char*, const std::vector<Eigen::Vector2d>*>{
                                      "annotations[0].data", &f.joints_2d},
                                  {"hand.projected_2D_pose_per_cam", &f.projected_2d}})
    for (const auto& q : *pts)
      if (q.cwiseAbs().maxCoeff() > reach)
        r.fail(name, "keypoint (" + format_number(q.x()) + ", " + format_number(q.y()) +
                         ") lies more than ten image sizes outside the image");
  f.contact = r.flat(r.at(j, "contact", ""), "contact", 778);
  for (size_t v = 0; v < f.contact.size(); ++v)
    if (f.contact[v] < 0 || f.contact[v] > 1)
      r.fail("contact", "value " + std::to_string(v) + " outside [0, 1]");
  return f;
}

HOGraspNetFrame read_hograspnet_frame(const std::string& path) {
  return parse_hograspnet_frame(
      fs::read_input_file(path, "the annotation file", limits::kMaxJsonBytes), path);
}

int parse_name_number(const std::string& digits, const std::string& folder,
                      const std::string& field) {
  const bool ok =
      !digits.empty() && digits.size() <= 9 &&
      std::all_of(digits.begin(), digits.end(), [](char c) { return c >= '0' && c <= '9'; });
  check(ok, folder,
        "the " + field + " number '" + digits.substr(0, 20) +
            "' is not a number of at most 9 digits");
  return std::stoi(digits);
}

bool is_sequence_name(const std::string& name) {
  static const std::regex re(R"(^(\d+)_S(\d+)_obj_(\d+)_grasp_(\d+)$)");
  return std::regex_match(name, re);
}

SequenceId parse_sequence_name(const std::string& name) {
  static const std::regex re(R"(^(\d+)_S(\d+)_obj_(\d+)_grasp_(\d+)$)");
  std::smatch m;
  check(std::regex_match(name, m, re), name,
        "not a HOGraspNet sequence name ([date]_S[subject]_obj_[obj]_grasp_[grasp])");
  return {m[1].str(), parse_name_number(m[2].str(), name, "subject"),
          parse_name_number(m[3].str(), name, "object"),
          parse_name_number(m[4].str(), name, "grasp")};
}

double object_scale(int id) {
  check(id >= 1 && id <= 30, "object_scale",
        "object id must be in [1, 30], got " + std::to_string(id));
  switch (id) {
    case 5:
      return 0.8297;
    case 11:
      return 0.1035;
    case 13:
      return 0.6707;
    case 16:
      return 0.43;
    default:
      return 1.0;
  }
}

namespace {
// The official held-out lists (scripts/config.py: _TEST_OBJ_LIST, _TEST_GRASP_LIST).
const std::set<int> s3_objects = {10, 2, 12, 20, 4, 6, 11};
const std::set<int> s4_grasps = {23, 25, 29, 16};
}  // namespace

HOGraspNetCrop hograspnet_crop(const std::vector<Eigen::Vector2d>& kp, int W, int H,
                               const std::string& where) {
  check(!kp.empty(), where, "no 2-D hand keypoints to centre the 640x480 crop on");
  check(W >= kCropWidth && H >= kCropHeight, where,
        "image is " + std::to_string(W) + "x" + std::to_string(H) +
            ", smaller than the cropped release's 640x480 box");
  Eigen::Vector2d lo = kp[0], hi = kp[0];
  for (const auto& p : kp) {
    check(p.allFinite(), where, "2-D hand keypoint is not finite");
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  const Eigen::Vector2d c = 0.5 * (lo + hi);
  // The official rule in floating point, then int() as the loader's slicing does (x >= 0).
  double x0 = std::max(0.0, c.x() - kCropWidth / 2.0);
  double y0 = std::max(0.0, c.y() - kCropHeight / 2.0);
  if (x0 + kCropWidth > W) x0 = W - kCropWidth;
  if (y0 + kCropHeight > H) y0 = H - kCropHeight;
  return {static_cast<int>(x0), static_cast<int>(y0), kCropWidth, kCropHeight};
}

OfficialSplit::OfficialSplit(int setup, const std::vector<std::string>& sequence_names)
    : setup_(setup) {
  check(setup >= 0 && setup <= 4, "official split",
        "setup must be 0..4 (s0-s4), got " + std::to_string(setup));
  std::vector<std::string> names = sequence_names;
  std::sort(names.begin(), names.end());
  std::vector<int> subjects;
  std::vector<std::pair<int, int>> train_pairs;
  for (const auto& n : names) {
    const auto seq = parse_sequence_name(n);
    if (std::find(subjects.begin(), subjects.end(), seq.subject) == subjects.end())
      subjects.push_back(seq.subject);
    const std::pair<int, int> pair{seq.object, seq.grasp};
    const bool test =
        (setup == 3 && s3_objects.count(seq.object)) || (setup == 4 && s4_grasps.count(seq.grasp));
    if (!test && std::find(train_pairs.begin(), train_pairs.end(), pair) == train_pairs.end())
      train_pairs.push_back(pair);
  }
  std::sort(subjects.begin(), subjects.end());
  if (setup == 1) {
    for (size_t i = 0; i < subjects.size(); ++i) {
      if (i < 10) val_subjects_.push_back(subjects[i]);
      if (i >= 73) test_subjects_.push_back(subjects[i]);
    }
    val_subject_set_.insert(val_subjects_.begin(), val_subjects_.end());
    test_subject_set_.insert(test_subjects_.begin(), test_subjects_.end());
  }
  if (setup == 3 || setup == 4)
    val_pairs_.assign(train_pairs.begin(), train_pairs.begin() + train_pairs.size() / 5);
}

SplitTag OfficialSplit::operator()(const SequenceId& seq, int trial,
                                   const std::string& camera) const {
  const std::pair<int, int> pair{seq.object, seq.grasp};
  const bool val_pair = std::find(val_pairs_.begin(), val_pairs_.end(), pair) != val_pairs_.end();
  switch (setup_) {
    case 0:
      return trial == 0 ? SplitTag::Test : SplitTag::Train;
    case 1:
      return test_subject_set_.count(seq.subject)  ? SplitTag::Test
             : val_subject_set_.count(seq.subject) ? SplitTag::Val
                                                   : SplitTag::Train;
    case 2:
      return camera == "sub3" ? SplitTag::Test : camera == "mas" ? SplitTag::Val : SplitTag::Train;
    case 3:
      return s3_objects.count(seq.object) ? SplitTag::Test
             : val_pair                   ? SplitTag::Val
                                          : SplitTag::Train;
    default:
      return s4_grasps.count(seq.grasp) ? SplitTag::Test
             : val_pair                 ? SplitTag::Val
                                        : SplitTag::Train;
  }
}

}  // namespace hgf::data
