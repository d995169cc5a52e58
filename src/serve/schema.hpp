// docs/schemas/infer.schema.json, compiled into the binary (src/CMakeLists.txt generates the
// definition from the file at configure time), so GET /v1/schema serves the schema of the
// documents this very build writes, with no file to find at run time.
#pragma once

namespace hgf::serve {

extern const char* const kInferSchema;

}  // namespace hgf::serve
