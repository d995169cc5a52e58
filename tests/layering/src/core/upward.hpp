// Fixture of the layering.rejects_upward_include test: core must not include model/.
#include "core/error.hpp"
#include "model/grasp_model.hpp"
