// MANO_RIGHT.npz -> read_mano_npz (zip, .npy members, field names, shapes, finiteness, tree).
#include "fuzz_util.hpp"
#include "hand/mano_fields.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto path = hgf::fuzz::temp_file(data, size, ".npz");
  hgf::fuzz::expect_clean([&] {
    const auto m = hgf::hand::read_mano_npz(path);
    if (m.parents.size() != 16) std::abort();
  });
  return 0;
}
