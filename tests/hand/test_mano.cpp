// ManoModel on a synthetic, well-formed MANO .npz written by the test: LBS against a
// hand-computed reference, rigid global transforms, gradients, PCA/mean options, the WiLoR and
// HOGraspNet adapters, mirroring, and the errors for malformed files.
#include "hand/mano.hpp"

#include <filesystem>
#include <fstream>

#include "core/error.hpp"
#include "core/npy.hpp"
#include "geometry/so3.hpp"
#include "hand/procedural.hpp"
#include "support/helpers.hpp"

namespace hgf::test {
namespace {

using hand::HandInput;
using hand::ManoModel;

const auto f64 = at::TensorOptions().dtype(at::kDouble);
const std::vector<int64_t> kParents = {-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14};

npy::Array arr(const at::Tensor& t, const std::string& dtype = "f8") {
  const auto c = t.to(at::kDouble).contiguous();
  return {dtype, c.sizes().vec(),
          std::vector<double>(c.data_ptr<double>(), c.data_ptr<double>() + c.numel())};
}

std::map<std::string, npy::Array> synthetic_fields(uint64_t seed) {
  auto gen = at::make_generator<at::CPUGeneratorImpl>(seed);
  std::map<std::string, npy::Array> m;
  m["v_template"] = arr(0.05 * at::randn({778, 3}, gen, f64));
  m["shapedirs"] = arr(0.002 * at::randn({778, 3, 10}, gen, f64));
  m["posedirs"] = arr(0.001 * at::randn({778, 3, 135}, gen, f64));
  auto J = at::rand({16, 778}, gen, f64);
  m["J_regressor"] = arr(J / J.sum(1, true));
  auto W = at::rand({778, 16}, gen, f64).pow(4);
  m["weights"] = arr(W / W.sum(1, true));
  auto kt = at::zeros({2, 16}, f64);
  for (int64_t j = 0; j < 16; ++j) {
    kt[0][j] = j == 0 ? 4294967295.0 : static_cast<double>(kParents[static_cast<size_t>(j)]);
    kt[1][j] = static_cast<double>(j);
  }
  m["kintree_table"] = arr(kt, "i8");
  m["f"] = arr(hand::ProceduralHand().data().faces.to(at::kDouble), "i8");
  m["hands_components"] = arr(std::get<0>(at::linalg_qr(at::randn({45, 45}, gen, f64))));
  m["hands_mean"] = arr(0.1 * at::randn({45}, gen, f64));
  return m;
}

std::string write_mano(const std::map<std::string, npy::Array>& m, const std::string& name) {
  const auto dir =
      std::filesystem::temp_directory_path() / ("hgf_mano_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const auto path = (dir / name).string();
  npy::write_npz(path, m, true);
  return path;
}

const std::string& mano_path() {
  static const std::string p = write_mano(synthetic_fields(1), "MANO_RIGHT.npz");
  return p;
}

TEST(ManoModel, ZeroPoseAndShapeGiveTemplateAndRegressedJoints) {
  ManoModel m(mano_path());
  const auto out = m.forward({at::zeros({2, 45}, f64), at::zeros({2, 10}, f64), {}, {}});
  HGF_EXPECT_CLOSE(out.vertices[0], m.data().v_template, 1e-12);
  HGF_EXPECT_CLOSE(out.joints[1], at::matmul(m.data().J_regressor, m.data().v_template), 1e-12);
  EXPECT_EQ(out.keypoints.sizes(), (std::vector<int64_t>{2, 21, 3}));
  // OpenPose order: keypoint 4 is the thumb tip vertex 744, keypoint 5 the index MCP (joint 1).
  HGF_EXPECT_CLOSE(out.keypoints[0][4], m.data().v_template[744], 1e-12);
  HGF_EXPECT_CLOSE(out.keypoints[0][5], out.joints[0][1], 1e-12);
}

// LBS written out for one rotated joint j, independently of the batched forward pass.
at::Tensor reference_single_joint(const hand::LbsData& d, int64_t j, const at::Tensor& aa,
                                  const at::Tensor& beta) {
  const auto v_shaped = d.v_template + at::einsum("vck,k->vc", {d.shapedirs, beta});
  const auto J = at::matmul(d.J_regressor, v_shaped);
  const auto R = so3::exp(aa);
  auto feat = at::zeros({15, 3, 3}, f64);
  feat[j - 1] = R - at::eye(3, f64);
  const auto v_posed = v_shaped + at::einsum("vcp,p->vc", {d.posedirs, feat.reshape({135})});
  // Joint j and its descendants rotate rigidly about J_j; all others stay.
  std::vector<bool> moved(16, false);
  for (int64_t k = 0; k < 16; ++k)
    for (int64_t a = k; a >= 0; a = kParents[static_cast<size_t>(a)])
      if (a == j) moved[static_cast<size_t>(k)] = true;
  auto out = at::zeros({778, 3}, f64);
  const auto rotated = at::matmul(v_posed - J[j], R.t()) + J[j];
  for (int64_t k = 0; k < 16; ++k) {
    const auto w = d.weights.select(1, k).unsqueeze(1);
    out += w * (moved[static_cast<size_t>(k)] ? rotated : v_posed);
  }
  return out;
}

TEST(ManoModel, SingleJointRotationMatchesHandComputedLbs) {
  ManoModel m(mano_path());
  auto gen = at::make_generator<at::CPUGeneratorImpl>(3);
  const auto beta = at::randn({10}, gen, f64);
  for (int64_t j : {1, 5, 13, 15}) {
    const auto aa = 0.7 * at::randn({3}, gen, f64);
    auto pose = at::zeros({1, 45}, f64);
    pose[0].narrow(0, (j - 1) * 3, 3).copy_(aa);
    const auto out = m.forward({pose, beta.unsqueeze(0), {}, {}});
    HGF_EXPECT_CLOSE(out.vertices[0], reference_single_joint(m.data(), j, aa, beta), 1e-12);
  }
}

TEST(ManoModel, GlobalRotationAndTranslationActRigidlyAboutTheWrist) {
  ManoModel m(mano_path());
  auto gen = at::make_generator<at::CPUGeneratorImpl>(4);
  const auto pose = 0.4 * at::randn({3, 45}, gen, f64), beta = at::randn({3, 10}, gen, f64);
  const auto phi = at::randn({3, 3}, gen, f64), t = at::randn({3, 3}, gen, f64);
  const auto base = m.forward({pose, beta, {}, {}});
  const auto moved = m.forward({pose, beta, phi, t});
  const auto R = so3::exp(phi);
  const auto J0 = base.joints.select(1, 0).unsqueeze(1);
  const auto expect = at::matmul(base.vertices - J0, R.transpose(-1, -2)) + J0 + t.unsqueeze(1);
  HGF_EXPECT_CLOSE(moved.vertices, expect, 1e-12);
  // The wrist frame: origin at the posed root joint, axes of the global rotation.
  HGF_EXPECT_CLOSE(moved.T_out_wrist.narrow(1, 0, 3).narrow(2, 0, 3), R, 1e-12);
  HGF_EXPECT_CLOSE(moved.T_out_wrist.narrow(1, 0, 3).select(2, 3), moved.joints.select(1, 0),
                   1e-12);
  // Matrix input equals axis-angle input.
  const auto mats = m.forward({so3::exp(pose.view({3, 15, 3})), beta, R, t});
  HGF_EXPECT_CLOSE(mats.vertices, moved.vertices, 1e-12);
}

TEST(ManoModel, GradientsMatchFiniteDifferences) {
  ManoModel m(mano_path());
  auto gen = at::make_generator<at::CPUGeneratorImpl>(5);
  const auto x = 0.3 * at::randn({1, 45 + 10 + 3 + 3}, gen, f64);
  auto f = [&](const at::Tensor& v) {
    return m
        .forward({v.narrow(1, 0, 45), v.narrow(1, 45, 10), v.narrow(1, 55, 3), v.narrow(1, 58, 3)})
        .vertices.index_select(1, at::arange(0, 778, 37));
  };
  expect_grad_matches_fd(f, x, 1e-6, 1e-6);
}

TEST(ManoModel, PcaAndMeanOptions) {
  const auto path = mano_path();
  ManoModel flat(path);
  hand::HandOptions mean_opts;
  mean_opts.add_mean = true;
  ManoModel with_mean(path, "", mean_opts);
  const auto beta = at::zeros({1, 10}, f64);
  // add_mean with zero pose equals the flat model posed at hands_mean.
  HGF_EXPECT_CLOSE(with_mean.forward({at::zeros({1, 45}, f64), beta, {}, {}}).vertices,
                   flat.forward({flat.data().hands_mean.unsqueeze(0), beta, {}, {}}).vertices,
                   1e-12);
  hand::HandOptions pca;
  pca.use_pca = true;
  pca.num_pca_comps = 6;
  ManoModel pm(path, "", pca);
  auto gen = at::make_generator<at::CPUGeneratorImpl>(6);
  const auto c = at::randn({1, 6}, gen, f64);
  const auto aa = at::matmul(c, flat.data().hands_components.narrow(0, 0, 6));
  HGF_EXPECT_CLOSE(pm.forward({c, beta, {}, {}}).vertices,
                   flat.forward({aa, beta, {}, {}}).vertices, 1e-12);
  EXPECT_THROW(pm.forward({at::zeros({1, 45}, f64), beta, {}, {}}), Error);
}

TEST(ManoModel, WilorAdapterRoundTrip) {
  ManoModel m(mano_path());
  auto gen = at::make_generator<at::CPUGeneratorImpl>(7);
  const auto pose = 0.5 * at::randn({2, 45}, gen, f64), beta = at::randn({2, 10}, gen, f64);
  const auto phi = at::randn({2, 3}, gen, f64), cam_t = at::randn({2, 3}, gen, f64);
  const auto direct = m.forward({pose, beta, phi, cam_t});
  const auto in =
      hand::from_wilor(so3::exp(phi).unsqueeze(1), so3::exp(pose.view({2, 15, 3})), beta, cam_t);
  HGF_EXPECT_CLOSE(m.forward(in).vertices, direct.vertices, 1e-12);
  EXPECT_THROW(hand::from_wilor(so3::exp(phi), so3::exp(pose.view({2, 15, 3})), beta), Error);
}

TEST(ManoModel, HoGraspNetAdapterRoundTrip) {
  ManoModel m(mano_path());
  auto gen = at::make_generator<at::CPUGeneratorImpl>(8);
  const HandInput in{0.5 * at::randn({1, 45}, gen, f64), at::randn({1, 10}, gen, f64),
                     at::randn({1, 3}, gen, f64), at::randn({1, 3}, gen, f64)};
  const auto direct = m.forward(in);
  const auto ann = hand::to_hograspnet(m, in);
  // The global rotation lives in `mano_trans`; the root is in millimetres.
  HGF_EXPECT_CLOSE(ann.mano_trans, in.global_orient, 0);
  HGF_EXPECT_CLOSE(ann.mano_xyz_root * 1e-3, direct.joints[0][0], 1e-15);
  const auto back = hand::hograspnet_forward(m, ann);
  HGF_EXPECT_CLOSE(back.vertices, direct.vertices, 1e-12);
  HGF_EXPECT_CLOSE(back.T_out_wrist, direct.T_out_wrist, 1e-12);
  // mano_scale shrinks about the root.
  auto scaled = ann;
  scaled.mano_scale = 2.0;
  const auto s = hand::hograspnet_forward(m, scaled);
  const auto root = direct.joints[0][0];
  HGF_EXPECT_CLOSE(s.vertices[0] - root, (direct.vertices[0] - root) / 2, 1e-12);
}

TEST(ManoModel, MirroringIsItsOwnInverseAndMirrorsTheHand) {
  ManoModel m(mano_path());
  auto gen = at::make_generator<at::CPUGeneratorImpl>(9);
  const HandInput in{0.5 * at::randn({2, 45}, gen, f64), at::zeros({2, 10}, f64),
                     at::randn({2, 3}, gen, f64), at::randn({2, 3}, gen, f64)};
  EXPECT_THROW(hand::mirror_input({at::zeros({2, 6}, f64), in.shape, {}, {}}), Error);
  const auto twice = hand::mirror_input(hand::mirror_input(in));
  HGF_EXPECT_CLOSE(twice.pose, in.pose, 0);
  HGF_EXPECT_CLOSE(twice.global_orient, in.global_orient, 0);
  HGF_EXPECT_CLOSE(twice.transl, in.transl, 0);
  const auto T = m.forward(in).T_out_wrist;
  HGF_EXPECT_CLOSE(hand::mirror_transform(hand::mirror_transform(T)), T, 0);
  // Mirrored rotations are rotations: M R M = Exp(mirror_rotvec(φ)).
  const auto phi = in.global_orient;
  HGF_EXPECT_CLOSE(hand::mirror_matrix(so3::exp(phi)), so3::exp(hand::mirror_rotvec(phi)), 1e-12);
  // A model whose template is mirrored, posed with the mirrored input, gives mirrored vertices:
  // the rigid (global) part checked on the model's own output.
  const auto a =
      m.forward({at::zeros({1, 45}, f64), at::zeros({1, 10}, f64), phi.narrow(0, 0, 1), {}});
  const auto J0 = a.joints[0][0];
  const auto Rm = hand::mirror_matrix(so3::exp(phi[0]));
  const auto left =
      at::matmul(hand::mirror_points(m.data().v_template - J0), Rm.t()) + hand::mirror_points(J0);
  HGF_EXPECT_CLOSE(left, hand::mirror_points(a.vertices[0]), 1e-12);
}

TEST(ManoModel, MalformedFilesGiveClearErrors) {
  auto expect_msg = [](const std::string& path, const std::string& fragment) {
    try {
      ManoModel m(path);
      FAIL() << "loaded " << path;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
    }
  };
  auto fields = synthetic_fields(2);
  fields.erase("posedirs");
  expect_msg(write_mano(fields, "missing.npz"), "missing field 'posedirs'");
  fields = synthetic_fields(2);
  fields["shapedirs"].shape = {778, 30};
  expect_msg(write_mano(fields, "shape.npz"), "shapedirs: expected shape (778,3,10,)");
  fields = synthetic_fields(2);
  fields["weights"].data[5] = std::nan("");
  expect_msg(write_mano(fields, "nan.npz"), "weights: contains NaN");
  fields = synthetic_fields(2);
  fields["kintree_table"].data[3] = 9;  // joint 3's parent after itself
  expect_msg(write_mano(fields, "tree.npz"), "parents must precede children");
  fields = synthetic_fields(2);
  fields["hands_mean"].dtype = "b1";
  expect_msg(write_mano(fields, "dtype.npz"), "hands_mean: expected a numeric array, got dtype b1");
  expect_msg("/nonexistent/MANO_RIGHT.npz", "file not found");
  // Truncated archive.
  const auto trunc = write_mano(synthetic_fields(2), "trunc.npz");
  std::filesystem::resize_file(trunc, std::filesystem::file_size(trunc) / 3);
  expect_msg(trunc, "trunc.npz");
}

TEST(ManoModel, RegionFile) {
  const auto dir = std::filesystem::temp_directory_path();
  const auto good = (dir / "hgf_regions_ok.txt").string();
  {
    std::ofstream f(good);
    for (int i = 0; i < 778; ++i) f << (i % 17) << '\n';
  }
  ManoModel m(mano_path(), good);
  EXPECT_EQ(m.data().regions.size(0), 778);
  EXPECT_EQ(m.data().regions[20].item<int64_t>(), 3);
  const auto bad = (dir / "hgf_regions_bad.txt").string();
  std::ofstream(bad) << "1 2 17\n";
  EXPECT_THROW(hand::read_region_file(bad), Error);
  const auto short_file = (dir / "hgf_regions_short.txt").string();
  std::ofstream(short_file) << "1 2 3\n";
  try {
    hand::read_region_file(short_file);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("expected 778 region ids, found 3"), std::string::npos)
        << e.what();
  }
}

TEST(HandInput, BadInputsNameTheField) {
  hand::ProceduralHand h;
  auto msg = [&](const HandInput& in) -> std::string {
    try {
      h.forward(in);
    } catch (const Error& e) {
      return e.what();
    }
    return "";
  };
  auto pose = at::zeros({1, 45}, f64), beta = at::zeros({1, 10}, f64);
  EXPECT_NE(msg({at::zeros({1, 44}, f64), beta, {}, {}}).find("'pose': expected [1, 45]"),
            std::string::npos);
  EXPECT_NE(msg({pose, at::zeros({1, 9}, f64), {}, {}}).find("'shape'"), std::string::npos);
  auto nan_pose = pose.clone();
  nan_pose[0][3] = NAN;
  EXPECT_NE(msg({nan_pose, beta, {}, {}}).find("NaN"), std::string::npos);
  EXPECT_NE(msg({pose, beta, at::zeros({1, 4}, f64), {}}).find("'global_orient'"),
            std::string::npos);
  EXPECT_NE(msg({pose, beta, {}, at::full({1, 3}, INFINITY, f64)}).find("'transl'"),
            std::string::npos);
}

}  // namespace
}  // namespace hgf::test
