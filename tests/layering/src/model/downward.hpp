// Fixture of layering.accepts_downward_include: model may include core/.
#include <vector>
#include "core/error.hpp"
