// HDF5 dataset shards, structure-aware: a valid two-sample shard is written, then the input
// bytes drive edits through the HDF5 API (delete a dataset, replace it with one of another
// shape or type, overwrite its values with raw bytes (NaN, huge offsets), change the schema /
// version / crop_size attributes), and ShardReader must open-and-read or refuse with hgf::Error.
// (libhdf5's own binary parser is not the target: bit-flipping the file would fuzz it instead of
// our schema checks.)
#include <hdf5.h>

#include <Eigen/Geometry>
#include <cstring>
#include <vector>

#include "data/shard.hpp"
#include "fuzz_util.hpp"

namespace {

hgf::data::Sample sample(int64_t index, int S) {
  hgf::data::Sample s;
  s.index = index;
  s.class_id = 1 + static_cast<int>(index % 33);
  s.hand_vertices.assign(778 * 3, 0.01f);
  s.contact.assign(778, 0.f);
  s.contact[5] = 1.f;
  for (int g = 0; g < 2; ++g) {
    Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
    T(0, 3) = 0.01 * g;
    s.T_wrist_grasp.push_back(T);
    s.grasp_width.push_back(0.04);
    s.grasp_regions.push_back({1, 2});
  }
  s.image_size = {640, 480};
  s.crop_box = {10, 20, 100};
  s.K << 600, 0, 320, 0, 600, 240, 0, 0, 1;
  s.rgb.assign(static_cast<size_t>(S * S * 3), 100);
  s.depth.assign(static_cast<size_t>(S * S), 0.5f);
  s.mask.assign(static_cast<size_t>(S * S), 1);
  return s;
}

// Link names of the root group (portable across the HDF5 1.10 and 1.12+ APIs).
std::vector<std::string> names_of(hid_t f) {
  std::vector<std::string> out;
  H5G_info_t gi;
  if (H5Gget_info(f, &gi) < 0) return out;
  for (hsize_t i = 0; i < gi.nlinks; ++i) {
    char buf[256] = {0};
    if (H5Lget_name_by_idx(f, ".", H5_INDEX_NAME, H5_ITER_INC, i, buf, sizeof buf, H5P_DEFAULT) > 0)
      out.push_back(buf);
  }
  return out;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);  // errors come back as return codes, silently
  const int S = 4;
  const auto path = hgf::fuzz::temp_file(nullptr, 0, ".h5");
  hgf::data::ShardInfo info;
  info.crop_size = S;
  hgf::data::write_shard(path, {sample(0, S), sample(1, S)}, info);
  size_t pos = 0;
  auto byte = [&]() -> uint8_t { return pos < size ? data[pos++] : 0; };
  const hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  if (f < 0) std::abort();  // we just wrote it
  const auto names = names_of(f);
  if (names.empty()) std::abort();
  const char* attrs[] = {"schema", "version", "crop_size", "source"};
  for (int op = 0; op < 6 && pos < size; ++op) {
    const int kind = byte() % 4;
    const std::string& name = names[byte() % names.size()];
    if (kind == 0) {
      H5Ldelete(f, name.c_str(), H5P_DEFAULT);
    } else if (kind == 1 || kind == 2) {
      hid_t ds = H5Dopen2(f, name.c_str(), H5P_DEFAULT);
      if (ds < 0) continue;
      hid_t space = H5Dget_space(ds);
      hsize_t dims[8] = {0};
      const int rank = H5Sget_simple_extent_dims(space, dims, nullptr);
      H5Sclose(space);
      H5Dclose(ds);
      if (kind == 2 && rank >= 0) {
        // Same shape, new type: float64 filled with raw input bytes.
        hsize_t n = 1;
        for (int r = 0; r < rank; ++r) n *= dims[r];
        if (n > (1u << 16)) continue;
        std::vector<double> v(n);
        for (auto& x : v) {
          uint8_t b[8];
          for (auto& c : b) c = byte();
          std::memcpy(&x, b, 8);
        }
        H5Ldelete(f, name.c_str(), H5P_DEFAULT);
        hid_t sp = H5Screate_simple(rank, dims, nullptr);
        hid_t nd = H5Dcreate2(f, name.c_str(), H5T_NATIVE_DOUBLE, sp, H5P_DEFAULT, H5P_DEFAULT,
                              H5P_DEFAULT);
        if (nd >= 0) {
          H5Dwrite(nd, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data());
          H5Dclose(nd);
        }
        H5Sclose(sp);
      } else {
        // Another shape: rank 1..3, sizes 0..5, int32 zeros.
        const int r = 1 + byte() % 3;
        hsize_t d[3];
        hsize_t n = 1;
        for (int k = 0; k < r; ++k) n *= (d[k] = byte() % 6);
        H5Ldelete(f, name.c_str(), H5P_DEFAULT);
        hid_t sp = H5Screate_simple(r, d, nullptr);
        hid_t nd = H5Dcreate2(f, name.c_str(), H5T_NATIVE_INT32, sp, H5P_DEFAULT, H5P_DEFAULT,
                              H5P_DEFAULT);
        if (nd >= 0) {
          std::vector<int32_t> z(n, static_cast<int32_t>(byte()) - 128);
          if (n) H5Dwrite(nd, H5T_NATIVE_INT32, H5S_ALL, H5S_ALL, H5P_DEFAULT, z.data());
          H5Dclose(nd);
        }
        H5Sclose(sp);
      }
    } else {
      const char* a = attrs[byte() % 4];
      H5Adelete(f, a);
      if (byte() % 2) {
        const int64_t v = static_cast<int8_t>(byte());
        hid_t sp = H5Screate(H5S_SCALAR);
        hid_t at = H5Acreate2(f, a, H5T_NATIVE_INT64, sp, H5P_DEFAULT, H5P_DEFAULT);
        if (at >= 0) {
          H5Awrite(at, H5T_NATIVE_INT64, &v);
          H5Aclose(at);
        }
        H5Sclose(sp);
      } else {
        const std::string v(static_cast<size_t>(byte() % 24), static_cast<char>('a' + byte() % 26));
        hid_t t = H5Tcopy(H5T_C_S1);
        H5Tset_size(t, std::max<size_t>(1, v.size()));
        hid_t sp = H5Screate(H5S_SCALAR);
        hid_t at = H5Acreate2(f, a, t, sp, H5P_DEFAULT, H5P_DEFAULT);
        if (at >= 0) {
          H5Awrite(at, t, v.empty() ? "" : v.c_str());
          H5Aclose(at);
        }
        H5Sclose(sp);
        H5Tclose(t);
      }
    }
  }
  H5Fclose(f);
  hgf::fuzz::expect_clean([&] {
    const hgf::data::ShardReader r(path);
    for (int64_t i = 0; i < r.size(); ++i) {
      const auto s = r.read(i);
      (void)r.split(i);
      (void)r.class_id(i);
      s.validate("re-read", r.info().crop_size);
    }
  });
  return 0;
}
