// Fixture of layering.accepts_downward_include: model may include core/.
#include "core/error.hpp"
#include <vector>
